"""PyTorch reference for kernels/attention.hpp: multi-head attention on
(B, L, H*d) tokens, returning [out, lse] or [out, lse, mean-over-heads probs]."""
import torch


def attention(x, a):
    q, k, v = x
    h = a["heads"]
    b, lq, cq = q.shape
    lk, cv = k.shape[1], v.shape[2]
    dk, dv = cq // h, cv // h
    scale = a["scale"] if a["scale"] != 0 else dk ** -0.5
    qh = q.reshape(b, lq, h, dk).transpose(1, 2)
    kh = k.reshape(b, lk, h, dk).transpose(1, 2)
    vh = v.reshape(b, lk, h, dv).transpose(1, 2)
    s = (qh @ kh.transpose(-1, -2)) * scale
    if a["causal"]:
        mask = torch.ones(lq, lk, dtype=torch.bool).triu(1)
        s = s.masked_fill(mask, float("-inf"))
    p = torch.softmax(s, dim=-1)
    out = (p @ vh).transpose(1, 2).reshape(b, lq, h * dv)
    res = [out, torch.logsumexp(s, dim=-1)]
    if a["probs"]:
        res.append(p.mean(dim=1))
    return res


REFS = {"attention": attention}
