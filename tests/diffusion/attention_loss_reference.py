"""Oracle for tests/diffusion/test_attention_loss.cpp: the GraspControl
attention loss (tools/reference/guidance.py) and its gradients by
torch.autograd in float64.

Usage: /usr/bin/python3 tests/diffusion/attention_loss_reference.py SPEC.json
SPEC.json: a list of {"cross": path (P, n) npy, "self": path (P, P) npy,
  "key_tokens": [...], "corner_cells": [...], "lam": float, "grid": int,
  "worst_token": bool, "out": dir}
Writes <out>/loss.npy ([L, L_T, L_I]), d_cross.npy, d_self.npy (float64).
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "reference"))
import guidance  # noqa: E402


def main():
    torch.set_num_threads(1)  # tiny tensors: one thread is fastest and immune to a loaded machine
    for spec in json.load(open(sys.argv[1])):
        run(spec)


def run(spec):
    out = spec["out"]
    A = torch.from_numpy(np.load(spec["cross"]).astype(np.float64)).requires_grad_(True)
    SA = torch.from_numpy(np.load(spec["self"]).astype(np.float64)).requires_grad_(True)
    L, LT, LI = guidance.attention_loss(A, SA, spec["key_tokens"], spec["corner_cells"], spec["lam"], spec["grid"],
                                        spec["worst_token"])
    gA, gS = torch.autograd.grad(L, [A, SA], allow_unused=True)
    gA = torch.zeros_like(A) if gA is None else gA
    gS = torch.zeros_like(SA) if gS is None else gS
    np.save(os.path.join(out, "loss.npy"), np.array([float(L), float(LT), float(LI)]))
    np.save(os.path.join(out, "d_cross.npy"), gA.detach().numpy())
    np.save(os.path.join(out, "d_self.npy"), gS.detach().numpy())


if __name__ == "__main__":
    main()
