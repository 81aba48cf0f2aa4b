"""Checks the plain-PyTorch reference (unet.py, ddim.py, guidance.py) against
the real diffusers 0.21.4 outputs in shared/reference/diffusers/: one U-Net
forward, the 50 DDIM timesteps, a 50-step DDIM run and the guided run (losses,
gradients at steps 0/10/20, final latent). All in float64.

Usage: /usr/bin/python3 tools/reference/verify_diffusers.py [REFERENCE_DIR]
Prints one line per check and exits 1 if any relative L2 exceeds 1e-10
(the match is ~1e-15: this is the same arithmetic, not an approximation).
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ddim  # noqa: E402
import guidance  # noqa: E402
import safetensors_io  # noqa: E402
import unet  # noqa: E402

TOL = 1e-10


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


def main():
    torch.set_num_threads(1)  # tiny tensors: one thread is fastest and immune to a loaded machine
    here = os.path.dirname(os.path.abspath(__file__))
    ref = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "..", "..", "..", "shared", "reference", "diffusers")
    p = lambda n: os.path.join(ref, n)  # noqa: E731
    load = lambda n: torch.from_numpy(np.load(p(n + ".npy")))  # noqa: E731
    meta = json.load(open(p("meta.json")))
    model = unet.UNet2DConditionModel(json.load(open(p("unet_config.json"))))
    model.load_state_dict(safetensors_io.load(p("unet.safetensors"))[0], strict=True)
    model = model.double()
    cond, ctx = load("fwd_cond").double(), load("fwd_context").double()
    fails = 0

    def check(name, value, limit=TOL):
        nonlocal fails
        ok = value <= limit
        fails += not ok
        print(f"{'ok  ' if ok else 'FAIL'} {name}: {value:.3e}")

    with torch.no_grad():
        eps = model(torch.cat([load("fwd_latent").double(), cond], 1), load("fwd_timestep"), ctx)
    check("unet forward rel L2 vs fwd_eps_f64", rel(eps.numpy(), np.load(p("fwd_eps_f64.npy"))))

    sched = ddim.DDIM(**meta["ddim"])
    ts = sched.set_timesteps(50)
    check("ddim timesteps mismatches", float((ts != np.load(p("ddim_timesteps.npy"))).sum()), 0)
    z = load("ddim_init_latent").double()
    with torch.no_grad():
        for t in ts:
            z = sched.step(model(torch.cat([z, cond], 1), torch.tensor([int(t)]), ctx), int(t), z)
    check("ddim 50-step rel L2 vs ddim_final_f64", rel(z.numpy(), np.load(p("ddim_final_f64.npy"))))

    zf, grads, recs = guidance.guided_ddim(model, sched, load("ddim_init_latent").double(), cond, ctx,
                                           meta["key_tokens"], meta["corner_cells"], meta["lam"], meta["guided_steps"])
    for r, mr in zip(recs, meta["steps"]):
        for k in ("L", "L_T", "L_I", "alpha"):
            check(f"guided step {r['step']:2d} {k} abs err ({r[k]:.12f})", abs(r[k] - mr[k]), 1e-12)
        check(f"guided step {r['step']:2d} grad rel L2", rel(grads[r["step"]].numpy(),
                                                              np.load(p(f"guided_step{r['step']:02d}_grad_f64.npy"))))
    check("guided 50-step rel L2 vs guided_final_f64", rel(zf.numpy(), np.load(p("guided_final_f64.npy"))))
    gu = rel(zf.numpy(), z.numpy())
    print(f"info guided vs unguided final rel: {gu:.3e} (meta says {meta['rel_guided_vs_unguided']:.3e})")
    sys.exit(1 if fails else 0)


if __name__ == "__main__":
    main()
