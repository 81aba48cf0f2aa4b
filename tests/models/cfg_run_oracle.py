"""Oracle for the CFG / InstructPix2Pix DDIM runs of tests/models: the
shared diffusers U-Net (float64) through tools/reference/guidance.guided_ddim
with classifier-free guidance.

Usage: /usr/bin/python3 tests/models/cfg_run_oracle.py REF_DIR OUT_DIR GUIDANCE_SCALE IMAGE_SCALE GUIDED(0|1)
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
    ref, out, gs, gi, guided = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), sys.argv[5] == "1"
    p = lambda n: os.path.join(ref, n)  # noqa: E731
    load = lambda path: torch.from_numpy(np.load(path)).double()  # noqa: E731
    meta = json.load(open(p("meta.json")))
    model = unet.UNet2DConditionModel(json.load(open(p("unet_config.json"))))
    model.load_state_dict(safetensors_io.load(p("unet.safetensors"))[0], strict=True)
    model = model.double()
    sched = ddim.DDIM(**meta["ddim"])
    steps = meta["guided_steps"] if guided else []
    z, _, recs = guidance.guided_ddim(model, sched, load(p("ddim_init_latent.npy")), load(p("fwd_cond.npy")),
                                      load(p("fwd_context.npy")), meta["key_tokens"], meta["corner_cells"],
                                      lam=meta["lam"], guided_steps=steps,
                                      uncond_context=load(os.path.join(out, "uncond_context.npy")),
                                      guidance_scale=gs, image_guidance_scale=gi)
    np.save(os.path.join(out, "final.npy"), z.numpy())


if __name__ == "__main__":
    main()
