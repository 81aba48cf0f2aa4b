"""PyTorch anchors for the GEMM family (bench/bench_kernels_gemm.cpp).

Each entry of ANCHORS maps an op name to make(params) -> run, where run()
performs one call equivalent to the grasprt benchmark of the same name and
parameters (see bench/kernel_table.py)."""
import torch
import torch.nn.functional as F


def linear(p):
    x = torch.randn(p["m"], p["k"])
    w = torch.randn(p["n"], p["k"]) * 0.05
    b = torch.randn(p["n"])
    return lambda: F.linear(x, w, b)


def linear_vjp(p):
    # dx = dy W: what autograd runs for the input gradient of a linear layer.
    dy = torch.randn(p["m"], p["n"])
    w = torch.randn(p["n"], p["k"]) * 0.05
    return lambda: torch.matmul(dy, w)


def bmm(p):
    a = torch.randn(p["b"], p["m"], p["k"])
    b = torch.randn(p["b"], p["k"], p["n"])
    return lambda: torch.bmm(a, b)


# bf16-weight linears are compared with PyTorch's f32 linear (OpenBLAS).
ANCHORS = {"linear": linear, "linear_vjp": linear_vjp, "linear_bf16": linear, "bmm": bmm}
