#!/usr/bin/python3
"""Roofline plot (SVG, no matplotlib needed) from a kernel_table.py --json file.

Usage: /usr/bin/python3 bench/roofline_svg.py TABLE.json OUT.svg

x: arithmetic intensity = declared FLOPs / declared compulsory bytes per call;
y: achieved GFLOP/s. The roof is min(FMA peak, intensity x stream bandwidth),
both measured on 2 pinned cores by bench_machine. Filled dots: grasprt;
open circles: PyTorch on the same shape. Memory-bound ops without FLOPs are
left out (their GB/s are in the table)."""
import json
import math
import os
import sys


def main():
    table = json.load(open(sys.argv[1]))
    peak = table.get("peak_gflops", table["machine"]["fma_gflops_2core"])
    bw = table.get("stream_gbs", table["machine"]["stream_gbs_2core"])
    cores = 1 if table.get("threads", 2) == 1 else 2
    rows = [r for r in table["rows"] if r.get("flops", 0) > 0 and r.get("bytes", 0) > 0]
    W, H, L, R, T, B = 760, 480, 70, 20, 30, 50
    x0, x1, y0, y1 = -1.0, 3.0, 0.0, math.log10(peak * 2)

    def px(ai):
        return L + (math.log10(ai) - x0) / (x1 - x0) * (W - L - R)

    def py(g):
        return H - B - (math.log10(max(g, 10 ** y0)) - y0) / (y1 - y0) * (H - T - B)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="11">',
           f'<rect width="{W}" height="{H}" fill="white"/>']
    for e in range(int(x0), int(x1) + 1):
        x = px(10 ** e)
        out.append(f'<line x1="{x:.1f}" y1="{T}" x2="{x:.1f}" y2="{H - B}" stroke="#ddd"/>')
        out.append(f'<text x="{x:.1f}" y="{H - B + 15}" text-anchor="middle">{10 ** e:g}</text>')
    for e in range(int(y0), int(math.ceil(y1)) + 1):
        y = py(10 ** e)
        if y < T:
            continue
        out.append(f'<line x1="{L}" y1="{y:.1f}" x2="{W - R}" y2="{y:.1f}" stroke="#ddd"/>')
        out.append(f'<text x="{L - 5}" y="{y + 4:.1f}" text-anchor="end">{10 ** e:g}</text>')
    out.append(f'<text x="{(L + W - R) / 2}" y="{H - 12}" text-anchor="middle">arithmetic intensity (FLOP/byte)</text>')
    out.append(f'<text x="15" y="{(T + H - B) / 2}" transform="rotate(-90 15 {(T + H - B) / 2})" text-anchor="middle">GFLOP/s</text>')
    pts = []
    steps = 200
    for i in range(steps + 1):
        ai = 10 ** (x0 + (x1 - x0) * i / steps)
        pts.append(f"{px(ai):.1f},{py(min(peak, ai * bw)):.1f}")
    out.append(f'<polyline points="{" ".join(pts)}" fill="none" stroke="black" stroke-width="2"/>')
    out.append(f'<text x="{W - R - 5}" y="{py(peak) - 5:.1f}" text-anchor="end">FMA peak {peak:.0f} GFLOP/s, stream {bw:.0f} GB/s ({cores} core{"s" if cores > 1 else ""})</text>')
    colors = {"conv2d": "#1f77b4", "conv3d": "#2ca02c", "linear": "#d62728", "bmm": "#9467bd"}
    for r in rows:
        base = r["op"].replace("_vjp", "")
        c = colors.get(base, "#ff7f0e")
        ai = r["flops"] / r["bytes"]
        if not (10 ** x0 <= ai <= 10 ** x1):
            continue
        out.append(f'<circle cx="{px(ai):.1f}" cy="{py(r["gflops"]):.1f}" r="4" fill="{c}"><title>{r["name"]}: {r["gflops"]:.1f} GFLOP/s</title></circle>')
        if r.get("torch_seconds"):
            tg = r["flops"] / r["torch_seconds"] / 1e9
            out.append(f'<circle cx="{px(ai):.1f}" cy="{py(tg):.1f}" r="4" fill="none" stroke="{c}"><title>torch {r["name"]}: {tg:.1f} GFLOP/s</title></circle>')
    ly = T + 10
    for name, c in colors.items():
        out.append(f'<circle cx="{L + 15}" cy="{ly}" r="4" fill="{c}"/><text x="{L + 25}" y="{ly + 4}">{name} (+_vjp)</text>')
        ly += 15
    out.append(f'<text x="{L + 15}" y="{ly + 4}">filled: grasprt, open: PyTorch</text>')
    out.append("</svg>")
    tmp = sys.argv[2] + ".tmp"
    with open(tmp, "w") as f:
        f.write("\n".join(out) + "\n")
    os.replace(tmp, sys.argv[2])


if __name__ == "__main__":
    main()
