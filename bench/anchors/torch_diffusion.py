"""PyTorch anchor for bench/bench_diffusion.cpp: the tools/reference U-Net
with the shared diffusers weights, 2 threads, float32: median seconds of a
forward and of a guided step (taped forward to the last 16x16 attention layer
+ attention loss + backward to z), and peak RSS. Prints one JSON line.
Usage: /usr/bin/python3 bench/anchors/torch_diffusion.py REPS
"""
import json
import os
import resource
import sys
import time

import numpy as np
import torch

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, os.path.join(ROOT, "tools", "reference"))
import guidance  # noqa: E402
import safetensors_io  # noqa: E402
import unet as unet_mod  # noqa: E402

REF = os.path.join(ROOT, "..", "shared", "reference", "diffusers", "")
# The guidance case of both diffusion benches (bench/common/guidance_case.hpp):
# key tokens, corner cells, lambda.
GUIDANCE_CASE = ([1, 3, 4, 9], [0, 37, 128, 255], 0.6)


def median_time(fn, reps):
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return sorted(ts)[len(ts) // 2] if ts else 0.0


def main():
    torch.set_num_threads(2)
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    cfg = json.load(open(REF + "meta.json"))["unet_config"]
    m = unet_mod.UNet2DConditionModel(cfg)
    m.load_state_dict({k: v.float() for k, v in safetensors_io.load(REF + "unet.safetensors")[0].items()})
    m.eval()
    ld = lambda n: torch.from_numpy(np.load(REF + n)).float()  # noqa: E731
    z, cond, ctx = ld("fwd_latent.npy"), ld("fwd_cond.npy"), ld("fwd_context.npy")
    t = torch.tensor([333])

    def fwd():
        with torch.no_grad():
            m(torch.cat([z, cond], 1), t, ctx)

    layers = guidance.guidance_layers(m, 16, 16)

    def guided():
        guidance.guidance_grad(m, z, cond, t, ctx, *GUIDANCE_CASE, 16, layers=layers)

    out = {"unet_forward_s": median_time(fwd, reps), "guided_step_s": median_time(guided, reps),
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
