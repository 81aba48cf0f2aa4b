"""PyTorch anchors for conv2d / conv3d and their input VJPs
(bench/bench_kernels_conv.cpp). Forward runs F.conv2d/F.conv3d (oneDNN on
this build); the VJP runs torch.nn.grad.conv*_input, the input-gradient
kernel autograd uses (no weight gradient)."""
import torch
import torch.nn.functional as F


def _tensors(p):
    d3 = "d" in p
    spatial = [p["d"], p["h"], p["w"]] if d3 else [p["h"], p["w"]]
    x = torch.randn(p["n"], p["cin"], *spatial)
    w = torch.randn(p["cout"], p["cin"], *([p["k"]] * len(spatial))) * 0.05
    b = torch.randn(p["cout"])
    return d3, x, w, b


def conv(p):
    d3, x, w, b = _tensors(p)
    fn = F.conv3d if d3 else F.conv2d
    return lambda: fn(x, w, b, stride=p["s"], padding=p["p"])


def conv_vjp(p):
    d3, x, w, b = _tensors(p)
    fn = F.conv3d if d3 else F.conv2d
    dy = torch.randn_like(fn(x, w, b, stride=p["s"], padding=p["p"]))
    grad = torch.nn.grad.conv3d_input if d3 else torch.nn.grad.conv2d_input
    return lambda: grad(x.shape, w, dy, stride=p["s"], padding=p["p"])


# grasprt's bf16-weight convs are compared with PyTorch's f32 conv (torch
# 1.13's CPU bf16 conv is not a faster anchor on this build).
ANCHORS = {"conv2d": conv, "conv3d": conv, "conv2d_vjp": conv_vjp, "conv3d_vjp": conv_vjp,
           "conv2d_bf16": conv, "conv3d_bf16": conv}
