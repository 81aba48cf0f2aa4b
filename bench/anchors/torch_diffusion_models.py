"""PyTorch anchor for bench/bench_diffusion_models.cpp: one model of
tools/reference (U-Net, guided step, VAE decode or CLIP text encoder) with the
weights the benchmark wrote, float32, 2 threads, no_grad for the plain passes
and autograd for the guided step (taped forward to the last 16x16 attention
layer + attention loss + backward to z), as PyTorch would run them.

Usage: /usr/bin/python3 bench/anchors/torch_diffusion_models.py \
           {unet|guided|vae|text} CONFIG.json WEIGHTS.safetensors DIR REPS
Reads the inputs from DIR (z.npy, cond.npy, ctx.npy | latent.npy | ids.npy),
writes DIR/torch_out.npy (eps, dz, image or hidden states) and prints one JSON
line: median seconds of REPS passes after one warm-up, the whole process's
peak RSS (VmHWM) and the peak RSS of the passes alone (VmHWM reset through
/proc/self/clear_refs after loading), both in MiB. REPS 0: one pass, memory
only. Weights are copied into the model's parameters straight from a memory
map of the file (one tensor at a time), the cheapest load torch 1.13 offers.
"""
import json
import mmap
import os
import struct
import sys
import warnings

import numpy as np
import torch

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, os.path.join(ROOT, "tools", "reference"))
# kernel_table.py loads every anchors/torch_*.py by path, so this folder is
# not on sys.path then.
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import clip_text  # noqa: E402
import guidance  # noqa: E402
import unet as unet_mod  # noqa: E402
import vae as vae_mod  # noqa: E402
from torch_diffusion import GUIDANCE_CASE, median_time  # noqa: E402


def vm_hwm_mib():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return -1.0


def load_into(model, path):
    """Copies every safetensors tensor into the model parameter of its name."""
    params = dict(model.named_parameters())
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        (n,) = struct.unpack("<Q", mm[:8])
        header = json.loads(mm[8:8 + n])
        header.pop("__metadata__", None)
        base = 8 + n
        for name, info in header.items():
            key = name
            if key.endswith("position_ids"):
                continue
            lo, hi = info["data_offsets"]
            arr = np.frombuffer(mm, dtype=np.float32, count=(hi - lo) // 4, offset=base + lo)
            t = torch.from_numpy(arr).view(info["shape"])
            with torch.no_grad():
                params[key].copy_(t)
            del t, arr
            params.pop(key)
    if params:
        raise KeyError(f"tensors missing from {path}: {sorted(params)[:5]}")


def main():
    warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
    torch.set_num_threads(2)
    kind, cfg_path, weights, d, reps = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
    cfg = json.load(open(cfg_path))
    ld = lambda n: torch.from_numpy(np.load(os.path.join(d, n)))  # noqa: E731
    out = {}
    if kind in ("unet", "guided"):
        with torch.no_grad():
            m = unet_mod.UNet2DConditionModel(cfg)
        load_into(m, weights)
        z, cond, ctx = ld("z.npy").float(), ld("cond.npy").float(), ld("ctx.npy").float()
        if kind == "unet":
            t = torch.tensor([333])

            def run():
                with torch.inference_mode():
                    out["y"] = m(torch.cat([z, cond], 1), t, ctx)
        else:
            t = torch.tensor([981])
            layers = guidance.guidance_layers(m, z.shape[-1], 16)

            def run():
                out["y"] = guidance.guidance_grad(m, z, cond, t, ctx, *GUIDANCE_CASE, 16, layers=layers)[1]
    elif kind == "vae":
        with torch.no_grad():
            m = vae_mod.AutoencoderKL(cfg)
        load_into(m, weights)
        latent = ld("latent.npy").float()

        def run():
            with torch.inference_mode():
                out["y"] = m.decode(latent)
    elif kind == "text":
        with torch.no_grad():
            m = clip_text.CLIPTextModel(cfg)
        load_into(m, weights)
        ids = ld("ids.npy").long()

        def run():
            with torch.inference_mode():
                out["y"] = m(ids)
    else:
        raise SystemExit(f"unknown kind {kind}")
    m.eval()
    m.requires_grad_(False)  # the guided step differentiates w.r.t. z only
    load_peak = vm_hwm_mib()
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    res = {"time_s": median_time(run, reps), "pass_peak_mib": vm_hwm_mib()}
    res["peak_mib"] = max(load_peak, res["pass_peak_mib"])
    np.save(os.path.join(d, "torch_out.npy"), out["y"].detach().numpy())
    print(json.dumps(res))


if __name__ == "__main__":
    main()
