"""Dumps the state_dict (name -> shape) of the plain-PyTorch reference models
(tools/reference) for given configs, for tests/diffusion/test_model_configs.cpp.

Usage: /usr/bin/python3 tests/diffusion/model_specs_reference.py SPEC.json OUT.json
SPEC.json: [{"kind": "unet"|"vae"|"clip", "config": {...}}, ...]
OUT.json: a list of {name: shape} objects, plus for unet the 16x16 attention
layers {"__grid__": {"self": [...], "cross": [...]}} at latent sample_size.
"""
import json
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "reference"))
import clip_text  # noqa: E402
import guidance  # noqa: E402
import unet  # noqa: E402
import vae  # noqa: E402


def main():
    torch.set_num_threads(1)  # tiny tensors: one thread is fastest and immune to a loaded machine
    spec = json.load(open(sys.argv[1]))
    out = []
    for item in spec:
        kind, cfg = item["kind"], item["config"]
        m = {"unet": unet.UNet2DConditionModel, "vae": vae.AutoencoderKL, "clip": clip_text.CLIPTextModel}[kind](cfg)
        d = {k: list(v.shape) for k, v in m.state_dict().items()}
        if kind == "unet":
            s, c = guidance.grid_layers(m, item.get("latent", cfg.get("sample_size", 64)), 16)
            d["__grid__"] = {"self": s, "cross": c}
        out.append(d)
    json.dump(out, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
