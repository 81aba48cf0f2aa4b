"""PyTorch anchors for bench/bench_kernels_ops.cpp: group/layer norm, SiLU,
GELU, add, GEGLU, softmax, attention (diffusers' CPU math: baddbmm-style
q k^T, softmax, bmm) and A&E's Gaussian smoothing. *_vjp anchors time
torch.autograd.grad of the input only (the graph is built once, outside the
timed closure)."""
import math

import torch
import torch.nn.functional as F


def _vjp(fn, *shapes):
    xs = [torch.randn(*s).requires_grad_(True) for s in shapes]
    with torch.enable_grad():
        y = fn(*xs)
    dy = torch.randn_like(y)

    def run():
        with torch.enable_grad():
            torch.autograd.grad(y, xs, dy, retain_graph=True)
    return run


def _nchw(p):
    return [p["n"], p["c"]] + ([p["d"]] if "d" in p else []) + [p["h"], p["w"]]


def group_norm(p):
    x = torch.randn(*_nchw(p))
    g, b = torch.randn(p["c"]), torch.randn(p["c"])
    if p["silu"]:
        return lambda: F.silu(F.group_norm(x, p["g"], g, b, 1e-5))
    return lambda: F.group_norm(x, p["g"], g, b, 1e-5)


def group_norm_vjp(p):
    g, b = torch.randn(p["c"]), torch.randn(p["c"])
    act = F.silu if p["silu"] else (lambda t: t)
    return _vjp(lambda x: act(F.group_norm(x, p["g"], g, b, 1e-5)), _nchw(p))


def layer_norm(p):
    x = torch.randn(p["n"], p["l"], p["c"])
    g, b = torch.randn(p["c"]), torch.randn(p["c"])
    return lambda: F.layer_norm(x, (p["c"],), g, b, 1e-5)


def layer_norm_vjp(p):
    g, b = torch.randn(p["c"]), torch.randn(p["c"])
    return _vjp(lambda x: F.layer_norm(x, (p["c"],), g, b, 1e-5), [p["n"], p["l"], p["c"]])


def _unary(fn):
    def make(p):
        x = torch.randn(*_nchw(p))
        return lambda: fn(x)
    return make


def _unary_vjp(fn):
    return lambda p: _vjp(fn, _nchw(p))


def add(p):
    a, b = torch.randn(*_nchw(p)), torch.randn(*_nchw(p))
    return lambda: a + b


def add_bcast(p):
    a, b = torch.randn(*_nchw(p)), torch.randn(1, p["c"], 1, 1)
    return lambda: a + b


def add_bcast_vjp(p):
    # autograd returns dout itself as a's gradient (no copy) and sums it for
    # b's: the same work as grasprt's alias=1 row; the row without alias also
    # copies dout into a separate da buffer (2 more passes than torch)
    return _vjp(lambda a, b: a + b, _nchw(p), [1, p["c"], 1, 1])


def _geglu(x):
    h, g = x.chunk(2, dim=-1)
    return h * F.gelu(g)


def geglu(p):
    x = torch.randn(p["n"], p["l"], 2 * p["h"])
    return lambda: _geglu(x)


def geglu_vjp(p):
    return _vjp(_geglu, [p["n"], p["l"], 2 * p["h"]])


def softmax(p):
    x = torch.randn(p["rows"], p["n"])
    return lambda: torch.softmax(x, dim=-1)


def softmax_vjp(p):
    return _vjp(lambda x: torch.softmax(x, dim=-1), [p["rows"], p["n"]])


def _attn(q, k, v, heads, probs):
    b, lq, c = q.shape
    lk, d = k.shape[1], c // heads
    qh = q.reshape(b, lq, heads, d).transpose(1, 2).reshape(b * heads, lq, d)
    kh = k.reshape(b, lk, heads, d).transpose(1, 2).reshape(b * heads, lk, d)
    vh = v.reshape(b, lk, heads, d).transpose(1, 2).reshape(b * heads, lk, d)
    pr = torch.softmax(torch.baddbmm(torch.empty(b * heads, lq, lk), qh, kh.transpose(1, 2), beta=0, alpha=1 / math.sqrt(d)), dim=-1)
    out = torch.bmm(pr, vh).reshape(b, heads, lq, d).transpose(1, 2).reshape(b, lq, c)
    return (out, pr.reshape(b, heads, lq, lk).mean(1)) if probs else (out,)


def attention(p):
    q = torch.randn(p["b"], p["lq"], p["c"])
    k, v = torch.randn(p["b"], p["lk"], p["c"]), torch.randn(p["b"], p["lk"], p["c"])
    return lambda: _attn(q, k, v, p["heads"], p["probs"])


def attention_vjp(p):
    xs = [torch.randn(p["b"], p["lq"], p["c"]), torch.randn(p["b"], p["lk"], p["c"]), torch.randn(p["b"], p["lk"], p["c"])]
    xs = [x.requires_grad_(True) for x in xs]
    with torch.enable_grad():
        ys = _attn(*xs, p["heads"], p["probs"])
    dys = [torch.randn_like(y) for y in ys]

    def run():
        with torch.enable_grad():
            torch.autograd.grad(ys, xs, dys, retain_graph=True)
    return run


def gaussian_smooth(p):
    x = torch.randn(p["maps"], 1, p["h"], p["w"])
    k = torch.randn(1, 1, 3, 3)
    return lambda: F.conv2d(F.pad(x, (1, 1, 1, 1), mode="reflect"), k)


ANCHORS = {
    "group_norm": group_norm, "group_norm_vjp": group_norm_vjp,
    "layer_norm": layer_norm, "layer_norm_vjp": layer_norm_vjp,
    "silu": _unary(F.silu), "silu_vjp": _unary_vjp(F.silu),
    "gelu": _unary(F.gelu), "gelu_vjp": _unary_vjp(F.gelu),
    "add": add, "add_bcast": add_bcast, "add_bcast_vjp": add_bcast_vjp, "geglu": geglu, "geglu_vjp": geglu_vjp,
    "softmax": softmax, "softmax_vjp": softmax_vjp,
    "attention": attention, "attention_vjp": attention_vjp,
    "gaussian_smooth": gaussian_smooth,
}
