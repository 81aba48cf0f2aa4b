"""PyTorch anchors for the GEMM family (bench/bench_kernels_gemm.cpp).

Each entry of ANCHORS maps an op name to make(params) -> run, where run()
performs one call equivalent to the grasprt benchmark of the same name and
parameters (see bench/kernel_table.py).

PyTorch at its best: a linear layer has several equivalent torch calls whose
speed differs a lot here. F.linear / addmm first copy the bias into the output
with an OpenMP parallel region and then call OpenBLAS's pthread pool; the two
thread pools spin-wait against each other on 2 cores, which made F.linear
take 2x as long as a plain mm of the same size (15.1 vs 7.3 ms at 1024^3)
and 100x at 1024x64x64. So every candidate below is timed briefly (same
protocol as the table) and the fastest one is the anchor; the chosen call is
recorded in CHOSEN for the table's footnote.
"""
import statistics
import time

import torch
import torch.nn.functional as F

CHOSEN = {}


def _quick_median(run, reps=3, min_time=0.02):
    run()
    samples = []
    for _ in range(reps):
        n, t0 = 0, time.perf_counter()
        while True:
            run()
            n += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        samples.append(dt / n)
    return statistics.median(samples)


def _intra_op_1(fn):
    """fn with ATen's OpenMP pool at 1 thread (OpenBLAS keeps its own 2)."""
    def run():
        n = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return fn()
        finally:
            torch.set_num_threads(n)
    return run


def _fastest(key, candidates):
    best = min(candidates, key=lambda c: _quick_median(c[1]))
    CHOSEN[key] = best[0]
    return best[1]


def linear(p):
    x = torch.randn(p["m"], p["k"])
    w = torch.randn(p["n"], p["k"]) * 0.05
    b = torch.randn(p["n"])
    wt = w.t().contiguous()  # [k, n]: a weight pre-transposed once at load
    out = torch.empty(p["m"], p["n"])
    cands = [
        ("F.linear", lambda: F.linear(x, w, b)),
        ("addmm(b, x, w^T contiguous)", lambda: torch.addmm(b, x, wt)),
        ("mm(x, w^T contiguous, out=y).add_(b)", lambda: torch.mm(x, wt, out=out).add_(b)),
    ]
    cands += [(name + " [intra-op 1 thread]", _intra_op_1(fn)) for name, fn in list(cands)]
    return _fastest(("linear", tuple(sorted(p.items()))), cands)


def linear_vjp(p):
    # dx = dy W: what autograd runs for the input gradient of a linear layer.
    dy = torch.randn(p["m"], p["n"])
    w = torch.randn(p["n"], p["k"]) * 0.05
    out = torch.empty(p["m"], p["k"])
    return _fastest(("linear_vjp", tuple(sorted(p.items()))), [
        ("matmul(dy, w)", lambda: torch.matmul(dy, w)),
        ("mm(dy, w, out=dx)", lambda: torch.mm(dy, w, out=out)),
    ])


def bmm(p):
    a = torch.randn(p["b"], p["m"], p["k"])
    b = torch.randn(p["b"], p["k"], p["n"])
    out = torch.empty(p["b"], p["m"], p["n"])
    return _fastest(("bmm", tuple(sorted(p.items()))), [
        ("bmm", lambda: torch.bmm(a, b)),
        ("bmm(out=)", lambda: torch.bmm(a, b, out=out)),
        ("matmul", lambda: torch.matmul(a, b)),
    ])


# bf16-weight linears are compared with PyTorch's f32 linear (OpenBLAS).
ANCHORS = {"linear": linear, "linear_vjp": linear_vjp, "linear_bf16": linear, "bmm": bmm}
