#!/usr/bin/python3
"""torch.autograd reference for the tape example network (tests/kernels/test_tape.cpp).

Usage: /usr/bin/python3 tests/kernels/tape_ref.py DIR
Reads DIR/{x,g1,b1,gg,gb,w,ctx_k,ctx_v,c1}.npy, runs the network below in
float64 and writes DIR/loss.npy and DIR/grad_x.npy (d loss / d x).
"""
import math
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F


def attention(q, k, v, heads):
    b, lq, c = q.shape
    lk, d = k.shape[1], c // heads
    qh = q.reshape(b, lq, heads, d).transpose(1, 2)
    kh = k.reshape(b, lk, heads, d).transpose(1, 2)
    vh = v.reshape(b, lk, heads, d).transpose(1, 2)
    p = torch.softmax(qh @ kh.transpose(-1, -2) / math.sqrt(d), dim=-1)
    return (p @ vh).transpose(1, 2).reshape(b, lq, c), p.mean(dim=1)


def smooth(m):  # Attend-and-Excite's 3x3 Gaussian, sigma 0.5, reflect pad 1
    g = torch.exp(-(((torch.arange(3, dtype=torch.float64) - 1) / (2 * 0.5)) ** 2))
    k = torch.outer(g, g)
    k = k / k.sum()
    return F.conv2d(F.pad(m[:, None], (1, 1, 1, 1), mode="reflect"), k[None, None])[:, 0]


def main():
    d = sys.argv[1]
    t = {n: torch.from_numpy(np.load(os.path.join(d, n + ".npy")).astype(np.float64))
         for n in ["x", "g1", "b1", "gg", "gb", "w", "ctx_k", "ctx_v", "c1"]}
    x = t["x"].requires_grad_(True)
    h1 = F.layer_norm(x, (x.shape[-1],), t["g1"], t["b1"], 1e-5)
    a1, p1 = attention(h1, h1, h1, 2)
    r1 = x + a1
    gn = F.silu(F.group_norm(r1, 4, t["gg"], t["gb"], 1e-5))
    m = gn * t["w"]
    a2, p2 = attention(m, t["ctx_k"], t["ctx_v"], 2)
    r2 = m + a2
    s1 = (r2 * t["c1"]).reshape(-1).sum()
    s2 = smooth(torch.softmax(100 * p2, dim=-1)).max(dim=2).values.sum()
    s3 = smooth(p1).max(dim=2).values.sum()
    loss = s1 + s2 + s3
    (g,) = torch.autograd.grad(loss, [x])
    np.save(os.path.join(d, "loss.npy"), loss.detach().reshape(1).numpy())
    np.save(os.path.join(d, "grad_x.npy"), g.numpy())


if __name__ == "__main__":
    main()
