"""DDIM oracle for tests/diffusion/test_ddim.cpp (diffusers DDIMScheduler
formulas from tools/reference/ddim.py, float32 like diffusers).

Usage: /usr/bin/python3 tests/diffusion/ddim_reference.py CASES.json OUT_DIR
CASES.json: {"sample": path.npy, "model_output": path.npy, "noise": path.npy,
             "cases": [{"name": str, "config": {...}, "steps": N, "eta": float,
                        "use_clipped_model_output": bool}, ...]}
Writes OUT_DIR/<name>_timesteps.npy (int64), <name>_alphas.npy (f32) and
<name>_steps.npy (f32, (N, numel)): step(model_output, t_i, sample) for every
selected t_i, all from the same sample/model_output/noise.
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "reference"))
import ddim  # noqa: E402


def main():
    torch.set_num_threads(1)  # tiny tensors: one thread is fastest and immune to a loaded machine
    spec = json.load(open(sys.argv[1]))
    out = sys.argv[2]
    sample = torch.from_numpy(np.load(spec["sample"]))
    model_output = torch.from_numpy(np.load(spec["model_output"]))
    noise = torch.from_numpy(np.load(spec["noise"]))
    for case in spec["cases"]:
        s = ddim.DDIM(**case["config"])
        ts = s.set_timesteps(case["steps"])
        rows = [s.step(model_output, int(t), sample, eta=case["eta"], noise=noise,
                       use_clipped_model_output=case["use_clipped_model_output"]).reshape(-1).numpy()
                for t in ts]
        name = case["name"]
        np.save(os.path.join(out, name + "_timesteps.npy"), ts.astype(np.int64))
        np.save(os.path.join(out, name + "_alphas.npy"), s.alphas_cumprod.numpy().astype(np.float32))
        np.save(os.path.join(out, name + "_steps.npy"), np.stack(rows).astype(np.float32))


if __name__ == "__main__":
    main()
