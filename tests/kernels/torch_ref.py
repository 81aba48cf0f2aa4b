#!/usr/bin/python3
"""PyTorch oracle for the op harness (tests/kernels/op_harness.hpp).

Usage: /usr/bin/python3 tests/kernels/torch_ref.py MANIFEST.json

The manifest lists cases: {"id", "op", "attrs", "prefix", "inputs": [npy],
"requires_grad": [bool], "cotangents": [npy], "nonfinite_input0": npy?,
"n_outputs"}. For each case this script runs the reference function of "op"
in float64 on the (float32) inputs and writes, next to them:
  <prefix>out<k>.npy    forward outputs
  <prefix>grad<j>.npy   d<cot, f(x)>/dx_j via torch.autograd (inputs with requires_grad)
  <prefix>nf<k>.npy     outputs with input 0 replaced by nonfinite_input0
and a results.json next to the manifest: [{"id", "error"?}].

Reference functions live in tests/kernels/torch_refs/*.py; each module
defines REFS = {"op": fn(inputs: list[torch.Tensor], attrs: dict) -> list[torch.Tensor]}.
Add ops by adding a module; this file never changes for a new op.
"""
import glob
import importlib.util
import json
import os
import sys
import traceback

import numpy as np
import torch


def load_refs():
    refs = {}
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "torch_refs")
    for path in sorted(glob.glob(os.path.join(here, "*.py"))):
        name = "torch_refs_" + os.path.splitext(os.path.basename(path))[0]
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        for op, fn in getattr(mod, "REFS", {}).items():
            if op in refs:
                raise RuntimeError(f"op '{op}' defined twice (second in {path})")
            refs[op] = fn
    return refs


def load(path):
    return torch.from_numpy(np.load(path).astype(np.float64))


def run_case(case, refs):
    fn = refs.get(case["op"])
    if fn is None:
        raise RuntimeError(f"no PyTorch reference for op '{case['op']}' in tests/kernels/torch_refs/")
    prefix = case["prefix"]
    xs = [load(p) for p in case["inputs"]]
    for x, rg in zip(xs, case["requires_grad"]):
        x.requires_grad_(bool(rg))
    outs = fn(xs, case["attrs"])
    if len(outs) != case["n_outputs"]:
        raise RuntimeError(f"reference returned {len(outs)} outputs, expected {case['n_outputs']}")
    for k, o in enumerate(outs):
        np.save(prefix + f"out{k}.npy", o.detach().double().contiguous().numpy())
    if case["cotangents"]:
        wrt = [x for x in xs if x.requires_grad]
        cots = [load(p) for p in case["cotangents"]]
        grads = torch.autograd.grad(outs, wrt, grad_outputs=cots, allow_unused=True)
        gi = iter(grads)
        for j, x in enumerate(xs):
            if x.requires_grad:
                g = next(gi)
                if g is None:
                    g = torch.zeros_like(x)
                np.save(prefix + f"grad{j}.npy", g.detach().double().contiguous().numpy())
    if "nonfinite_input0" in case:
        with torch.no_grad():
            ys = [load(case["nonfinite_input0"])] + [x.detach() for x in xs[1:]]
            for k, o in enumerate(fn(ys, case["attrs"])):
                np.save(prefix + f"nf{k}.npy", o.double().contiguous().numpy())


def main():
    torch.set_num_threads(2)
    manifest_path = sys.argv[1]
    with open(manifest_path) as f:
        manifest = json.load(f)
    refs = load_refs()
    results = []
    for case in manifest:
        r = {"id": case["id"]}
        try:
            run_case(case, refs)
        except Exception:  # reported per case, so one bad reference does not hide the rest
            r["error"] = traceback.format_exc(limit=3)
        results.append(r)
    out = os.path.join(os.path.dirname(manifest_path), "results.json")
    with open(out + ".tmp", "w") as f:
        json.dump(results, f)
    os.replace(out + ".tmp", out)


if __name__ == "__main__":
    main()
