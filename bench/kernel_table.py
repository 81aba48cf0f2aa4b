#!/usr/bin/python3
"""Kernel benchmark table: grasprt vs PyTorch, measured in the same run.

Usage (scripts/bench_kernels.sh runs this for you):
  /usr/bin/python3 bench/kernel_table.py --machine machine.json \
      [--json out.json] [--no-torch] RESULT.json [RESULT.json ...]

RESULT.json are Google Benchmark JSON outputs of bench/bench_kernels_*;
machine.json is `bench_machine --json`. Benchmark names are
"<op>/<key>=<value>/...": the op selects a PyTorch anchor from
bench/anchors/torch_*.py (each module exports ANCHORS = {op: make(params) ->
run}), which is timed here with the same protocol (untimed call, warm-up,
3 repetitions of >= 50 ms, median). Rates come from each benchmark's declared
per-call "flops" and "bytes" counters and the median time; "% peak" is of the
measured 2-core FMA peak (compute ops) or stream triad bandwidth (ops with
flops = 0). Ratio = torch time / grasprt time (> 1: grasprt is faster).

--threads 1 --cpu-time compares single-core main-thread CPU times (both
sides), which other processes on a shared machine disturb far less than wall
time; % peak then uses the 1-core ceiling.

PyTorch is set up at its best: torch.set_num_threads(2) (or --threads); the caller runs this
process with OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset and MALLOC_TOP_PAD_
large, pinned to the same 2 cores; the configuration is printed with the
table.
"""
import argparse
import glob
import importlib.util
import json
import os
import statistics
import sys
import time


def parse_name(run_name):
    parts = [p for p in run_name.split("/") if ":" not in p and p != "real_time"]
    params = {}
    for p in parts[1:]:
        k, _, v = p.partition("=")
        params[k] = int(v)
    return parts[0], params


def load_results(paths, cpu_time):
    rows = []
    for path in paths:
        try:
            with open(path) as f:
                data = json.load(f)
        except (OSError, ValueError):
            continue  # a binary whose benchmarks the filter did not select
        for b in data.get("benchmarks", []):
            if b.get("run_type") != "aggregate" or b.get("aggregate_name") != "median":
                continue
            op, params = parse_name(b["run_name"])
            unit = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b.get("time_unit", "ns")]
            rows.append({"op": op, "params": params, "name": b["run_name"].split("/min_time")[0],
                         "seconds": b["cpu_time" if cpu_time else "real_time"] * unit, "flops": b.get("flops", 0.0),
                         "bytes": b.get("bytes", 0.0)})
    return rows


def load_anchors():
    """{op: make} from every anchors/torch_*.py, plus the modules (whose
    optional CHOSEN dict names the torch call picked per shape)."""
    anchors, modules = {}, []
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "anchors")
    if here not in sys.path:  # anchors import their siblings (torch_diffusion_models)
        sys.path.insert(0, here)
    for path in sorted(glob.glob(os.path.join(here, "torch_*.py"))):
        spec = importlib.util.spec_from_file_location("anchor_" + os.path.basename(path)[:-3], path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        modules.append(mod)
        for op, fn in getattr(mod, "ANCHORS", {}).items():
            if op in anchors:
                raise RuntimeError(f"anchor '{op}' defined twice ({path})")
            anchors[op] = fn
    return anchors, modules


def time_median(run, clock, min_time=0.05, reps=3, warmup=0.02):
    run()
    t0 = clock()
    while clock() - t0 < warmup:
        run()
    samples = []
    for _ in range(reps):
        n, t0 = 0, clock()
        while True:
            run()
            n += 1
            dt = clock() - t0
            if dt >= min_time:
                break
        samples.append(dt / n)
    return statistics.median(samples)


def torch_config(torch):
    blas = "?"
    for field in torch.__config__.show().replace("\n", ",").split(","):
        if "BLAS_INFO=" in field:
            blas = field.split("BLAS_INFO=")[1].strip()
    lib = os.path.realpath("/usr/lib/x86_64-linux-gnu/libblas.so.3")
    return {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "blas": f"BLAS_INFO={blas}, libblas.so.3 -> {lib}",
        "mkldnn": torch.backends.mkldnn.is_available(),
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", "(unset)"),
        "OPENBLAS_L2_SIZE": os.environ.get("OPENBLAS_L2_SIZE", "(unset)"),
        "MALLOC_TOP_PAD_": os.environ.get("MALLOC_TOP_PAD_", "(unset)"),
        "affinity": sorted(os.sched_getaffinity(0)),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", nargs="+")
    ap.add_argument("--machine", required=True)
    ap.add_argument("--json")
    ap.add_argument("--no-torch", action="store_true")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cpu-time", action="store_true",
                    help="compare main-thread CPU time (use with --threads 1 on a shared machine)")
    args = ap.parse_args()

    with open(args.machine) as f:
        machine = json.load(f)
    rows = load_results(args.results, args.cpu_time)
    clock = time.thread_time if args.cpu_time else time.perf_counter
    config = None
    if not args.no_torch:
        import torch
        torch.set_num_threads(args.threads)
        torch.manual_seed(0)
        config = torch_config(torch)
        anchors, modules = load_anchors()
        with torch.no_grad():
            for r in rows:
                make = anchors.get(r["op"])
                r["torch_seconds"] = time_median(make(r["params"]), clock) if make else None

    cores = "1core" if args.threads == 1 else "2core"
    peak, stream = machine[f"fma_gflops_{cores}"], machine[f"stream_gbs_{cores}"]
    print(f"machine: f32 FMA peak {peak:.1f} GFLOP/s, stream triad {stream:.1f} GB/s "
          f"({cores[0]} core(s), {machine['isa']}); {args.threads} thread(s), "
          f"{'main-thread CPU' if args.cpu_time else 'wall'} time")
    if config:
        chosen = {}
        for mod in modules:
            for (op, params), call in getattr(mod, "CHOSEN", {}).items():
                chosen.setdefault(call, []).append(op + "/" + "/".join(f"{k}={v}" for k, v in params))
        if chosen:
            config["fastest_call"] = {call: names for call, names in chosen.items()}
        print("pytorch anchor: " + ", ".join(f"{k}={v}" for k, v in config.items() if k != "fastest_call"))
        for call, names in chosen.items():
            print(f"  anchor call '{call}' (fastest of the equivalent torch calls) for: {', '.join(names)}")
    hdr = f"{'benchmark':<58} {'grasprt ms':>10} {'rate':>14} {'% peak':>7} {'torch ms':>9} {'ratio':>6}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        s = r["seconds"]
        if r["flops"] > 0:
            rate = r["flops"] / s / 1e9
            r.update(gflops=rate, percent_peak=100 * rate / peak)
            rate_s = f"{rate:8.1f} GFLOP/s"
        else:
            rate = r["bytes"] / s / 1e9
            r.update(gbs=rate, percent_peak=100 * rate / stream)
            rate_s = f"{rate:9.1f} GB/s"
        ts = r.get("torch_seconds")
        r["ratio"] = ts / s if ts else None
        t_s = f"{ts * 1e3:9.3f}" if ts else f"{'-':>9}"
        ratio_s = f"{r['ratio']:6.2f}" if ts else f"{'-':>6}"
        print(f"{r['name']:<58} {s * 1e3:10.3f} {rate_s:>14} {r['percent_peak']:6.1f}% {t_s} {ratio_s}")
    if args.json:
        with open(args.json + ".tmp", "w") as f:
            json.dump({"machine": machine, "pytorch": config, "threads": args.threads,
                       "cpu_time": args.cpu_time, "peak_gflops": peak, "stream_gbs": stream,
                       "rows": rows}, f, indent=1)
        os.replace(args.json + ".tmp", args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
