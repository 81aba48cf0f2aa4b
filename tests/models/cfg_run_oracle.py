"""Oracle for the CFG / InstructPix2Pix DDIM runs of tests/models: the
shared diffusers U-Net (float64) through tools/reference/guidance.guided_ddim
with classifier-free guidance.

Usage: /usr/bin/python3 tests/models/cfg_run_oracle.py REF_DIR OUT_DIR GUIDANCE_SCALE IMAGE_SCALE STEPS GUIDED_STEPS (e.g. 0,5, or none)
Reads REF_DIR/{unet_config.json, unet.safetensors, meta.json, ddim_init_latent.npy,
fwd_cond.npy, fwd_context.npy} and OUT_DIR/uncond_context.npy; writes OUT_DIR/final.npy.
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "reference"))
import ddim  # noqa: E402
import guidance  # noqa: E402
import safetensors_io  # noqa: E402
import unet  # noqa: E402


def main():
    torch.set_num_threads(1)
    ref, out, gs, gi, n = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
    steps = [int(s) for s in sys.argv[6].split(",")] if len(sys.argv) > 6 and sys.argv[6] != "none" else []
    p = lambda n: os.path.join(ref, n)  # noqa: E731
    load = lambda path: torch.from_numpy(np.load(path)).double()  # noqa: E731
    meta = json.load(open(p("meta.json")))
    model = unet.UNet2DConditionModel(json.load(open(p("unet_config.json"))))
    model.load_state_dict(safetensors_io.load(p("unet.safetensors"))[0], strict=True)
    model = model.double()
    sched = ddim.DDIM(**meta["ddim"])
    z, _, recs = guidance.guided_ddim(model, sched, load(p("ddim_init_latent.npy")), load(p("fwd_cond.npy")),
                                      load(p("fwd_context.npy")), meta["key_tokens"], meta["corner_cells"],
                                      lam=meta["lam"], guided_steps=steps, num_steps=n,
                                      uncond_context=load(os.path.join(out, "uncond_context.npy")),
                                      guidance_scale=gs, image_guidance_scale=gi)
    np.save(os.path.join(out, "final.npy"), z.numpy())


if __name__ == "__main__":
    main()
