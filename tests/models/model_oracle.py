"""PyTorch oracle for tests/models: builds a tools/reference model (clip, vae,
unet) from a config with seeded random weights (default init + 0.05 N(0,1) on
every parameter, so GroupNorm/LayerNorm are not identity and nothing is
zero), saves them as safetensors, and runs it on npy inputs.

Usage: /usr/bin/python3 tests/models/model_oracle.py KIND CONFIG.json SEED OUTDIR [HOOKS]
  clip: reads OUTDIR/ids.npy (int64 (B, n))            -> OUTDIR/out.npy
  vae:  reads OUTDIR/image.npy, OUTDIR/latent.npy      -> OUTDIR/mean.npy, OUTDIR/decoded.npy
  unet: reads OUTDIR/sample.npy, context.npy, t.npy    -> OUTDIR/eps.npy
Weights: OUTDIR/weights.safetensors (only those when no input file is there). Outputs are computed in float64.
HOOKS: comma-separated module names (tools/reference/hooks.py; for vae the
encoder's names are recorded during encode, the decoder's during decode), each
written to OUTDIR/hook.<name>.npy.
VAE weights from npy files: KIND vae-npy reads OUTDIR/weights/<name>.npy
instead of drawing random ones and writes OUTDIR/mean.npy of OUTDIR/image.npy.
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "reference"))
import clip_text  # noqa: E402
import hooks  # noqa: E402
import safetensors_io  # noqa: E402
import unet  # noqa: E402
import vae  # noqa: E402


def main():
    torch.set_num_threads(1)
    kind, cfg_path, seed, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    names = [n for n in (sys.argv[5] if len(sys.argv) > 5 else "").split(",") if n]
    cfg = json.load(open(cfg_path))
    ld = lambda n: torch.from_numpy(np.load(os.path.join(out, n)))  # noqa: E731
    if kind == "vae-npy":
        m = vae.AutoencoderKL(cfg)
        wdir = os.path.join(out, "weights")
        m.load_state_dict({f[:-4]: torch.from_numpy(np.load(os.path.join(wdir, f))) for f in os.listdir(wdir)})
        with torch.no_grad():
            np.save(os.path.join(out, "mean.npy"), m.double().encode_mean(ld("image.npy").double()).numpy())
        return
    torch.manual_seed(seed)
    m = {"unet": unet.UNet2DConditionModel, "vae": vae.AutoencoderKL, "clip": clip_text.CLIPTextModel}[kind](cfg)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.05 * torch.randn_like(p))
    sd = {k: v.detach().float().contiguous() for k, v in m.state_dict().items() if not k.endswith("position_ids")}
    safetensors_io.save(os.path.join(out, "weights.safetensors"), sd)
    if not any(os.path.exists(os.path.join(out, n)) for n in ("ids.npy", "image.npy", "sample.npy")):
        return  # weights only
    m = m.double()
    rec = hooks.Recorder(m, names)
    if kind == "unet" and any(n.endswith(".probs") for n in names):
        m.attn_store = {}
    with torch.no_grad():
        if kind == "clip":
            y = m(ld("ids.npy").long())
            np.save(os.path.join(out, "out.npy"), y.numpy())
        elif kind == "vae":
            np.save(os.path.join(out, "mean.npy"), m.encode_mean(ld("image.npy").double()).numpy())
            np.save(os.path.join(out, "decoded.npy"), m.decode(ld("latent.npy").double()).numpy())
        else:
            t = ld("t.npy").double()
            y = m(ld("sample.npy").double(), t, ld("context.npy").double())
            np.save(os.path.join(out, "eps.npy"), y.numpy())
    for n, v in rec.values().items():
        np.save(os.path.join(out, f"hook.{n}.npy"), v.double().numpy())


if __name__ == "__main__":
    main()
