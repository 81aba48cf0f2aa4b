"""GraspControl attention guidance (shared/spec/graspcontrol.md section 3) in
plain PyTorch: the loss on given attention maps, and the guided DDIM loop on
the reference U-Net (test-time oracle). Run with /usr/bin/python3.

Loss on maps (all differentiable with torch.autograd):
  A   (P, n)  cross-attention probs, mean over heads and 16x16 layers (P = 256)
  SA  (P, P)  self-attention probs, same averaging
  A_T = softmax(100 * A[:, 1:n-1], over tokens); key token s -> column s-1
  map -> 16x16, reflect-pad 1, 3x3 Gaussian (A&E weights), m = max
  L_T = sum_s max(0, 1 - m_s)   (or max_s with worst_token=True)
  L_I = sum_h max(0, 1 - m_h)   over rows h of SA
  L   = lam * L_T + (1 - lam) * L_I
"""
import math

import torch
import torch.nn.functional as F


def gaussian_kernel(sigma=0.5, size=3, dtype=torch.float64):
    """Attend-and-Excite's kernel: weights exp(-((x - mu) / (2 sigma))^2), normalised."""
    x = torch.arange(size, dtype=dtype)
    mu = (size - 1) / 2
    g = torch.exp(-(((x - mu) / (2 * sigma)) ** 2))
    k = torch.outer(g, g)
    return k / k.sum()


def smooth_max(maps, grid, kernel):
    """maps (K, grid*grid) -> per-map max of the reflect-padded Gaussian-smoothed map (K,)."""
    x = maps.reshape(-1, 1, grid, grid)
    p = kernel.shape[0] // 2
    x = F.pad(x, (p, p, p, p), mode="reflect")
    y = F.conv2d(x, kernel.to(x.dtype)[None, None])
    return y.reshape(y.shape[0], -1).max(dim=1).values


def attention_loss(A, SA, key_tokens, corner_cells, lam=0.5, grid=16, worst_token=False, softmax_scale=100.0,
                   kernel=None):
    """Returns (L, L_T, L_I) as 0-d tensors."""
    kernel = gaussian_kernel(dtype=A.dtype) if kernel is None else kernel
    n = A.shape[1]
    At = torch.softmax(softmax_scale * A[:, 1:n - 1], dim=-1)
    zero = A.sum() * 0
    if len(key_tokens):
        cols = torch.tensor([s - 1 for s in key_tokens])
        m = smooth_max(At[:, cols].t(), grid, kernel)
        hinge = torch.clamp(1 - m, min=0)
        LT = hinge.max() if worst_token else hinge.sum()
    else:
        LT = zero
    if len(corner_cells):
        rows = SA[torch.tensor(list(corner_cells))]
        mh = smooth_max(rows, grid, kernel)
        LI = torch.clamp(1 - mh, min=0).sum()
    else:
        LI = zero
    return lam * LT + (1 - lam) * LI, LT, LI


def alpha_schedule(num_steps, scale=20.0, lo=1.0, hi=0.5):
    """alpha_i = scale * sqrt(linspace(lo, hi, num_steps)[i])."""
    return [scale * math.sqrt(lo + (hi - lo) * i / (num_steps - 1)) if num_steps > 1 else scale * math.sqrt(lo)
            for i in range(num_steps)]


def grid_layers(unet, latent_hw, grid=16):
    """Names of the attention modules whose query grid is grid x grid, in
    forward order, split into (self = attn1, cross = attn2)."""
    # Resolution of each block's attention: down_blocks.i at hw / 2^i; mid at the
    # coarsest; up_blocks.i at hw / 2^(levels-1-i).
    levels = len(unet.down_blocks)
    h = latent_hw
    res = {}
    for i in range(levels):
        res[f"down_blocks.{i}."] = h // (2 ** i)
    res["mid_block."] = h // (2 ** (levels - 1))
    for i in range(levels):
        res[f"up_blocks.{i}."] = h // (2 ** (levels - 1 - i))
    selfs, crosses = [], []
    for name, _ in unet.named_modules():
        if name.endswith(".attn1") or name.endswith(".attn2"):
            prefix = next(p for p in res if name.startswith(p))
            if res[prefix] == grid:
                (selfs if name.endswith(".attn1") else crosses).append(name)
    return selfs, crosses


def averaged_maps(store, selfs, crosses, heads_batch=1):
    """Mean over heads and layers of the recorded probabilities (batch item 0)."""
    def mean_of(names):
        ms = [store[n] for n in names]
        return torch.cat(ms, dim=0).mean(dim=0)  # heads are the leading axis for batch 1
    return mean_of(crosses), mean_of(selfs)


def cfg_eps(unet, z, cond, tt, context, uncond_context, guidance_scale, image_guidance_scale):
    """Noise prediction with diffusers' classifier-free guidance, batched in
    the pipelines' order: text CFG [uncond, text] (StableDiffusionPipeline,
    condition in both branches); InstructPix2Pix [text+image, uncond+image,
    uncond+zeros] with eps = u + g_t (t - i) + g_i (i - u)
    (StableDiffusionInstructPix2PixPipeline). g_i == 1 reduces the three-way
    form to text CFG, which is what runs then."""
    if guidance_scale <= 1.0:
        return unet(torch.cat([z, cond], 1), tt, context)
    if image_guidance_scale == 1.0 or cond is None:
        x = torch.cat([z] * 2)
        if cond is not None:
            x = torch.cat([x, torch.cat([cond] * 2)], 1)
        u, t = unet(x, tt, torch.cat([uncond_context, context])).chunk(2)
        return u + guidance_scale * (t - u)
    x = torch.cat([torch.cat([z] * 3), torch.cat([cond, cond, torch.zeros_like(cond)])], 1)
    t, i, u = unet(x, tt, torch.cat([context, uncond_context, uncond_context])).chunk(3)
    return u + guidance_scale * (t - i) + image_guidance_scale * (i - u)


def guidance_grad(unet, z, cond, tt, context, key_tokens, corner_cells, lam, grid=16,
                  worst_token=False, layers=None):
    """One guided step's taped pass: the text-conditional U-Net pass on z,
    stopped after the last grid x grid attention layer, the attention loss
    and its gradient. `layers` = (selfs, crosses, last) from guidance_layers()
    (computed when None). Returns (zg, grad, L, L_T, L_I)."""
    selfs, crosses, last = layers or guidance_layers(unet, z.shape[-1], grid)
    zg = z.detach().clone().requires_grad_(True)
    unet.attn_store = {}
    unet(torch.cat([zg, cond], 1), tt, context, stop_after=last)
    A, SA = averaged_maps(unet.attn_store, selfs, crosses)
    unet.attn_store = None
    L, LT, LI = attention_loss(A, SA, key_tokens, corner_cells, lam, grid, worst_token)
    (g,) = torch.autograd.grad(L, zg)
    return zg, g, L, LT, LI


def guidance_layers(unet, latent_hw, grid=16):
    """(selfs, crosses, the last of them in forward order) for guidance_grad."""
    selfs, crosses = grid_layers(unet, latent_hw, grid)
    return selfs, crosses, _last_in_order(unet, selfs + crosses)


def guided_ddim(unet, sched, z, cond, context, key_tokens, corner_cells, lam=0.5, guided_steps=(0, 10, 20),
                grid=16, worst_token=False, num_steps=50, alpha_scale=20.0, log=None,
                uncond_context=None, guidance_scale=1.0, image_guidance_scale=1.0):
    """Guided DDIM as the shared reference computes it (conditional branch
    only) or, with guidance_scale > 1, with CFG (cfg_eps); the guided update
    always uses the text-conditional pass. Returns (final latent, {step:
    grad}, [loss records])."""
    ts = sched.set_timesteps(num_steps)
    alphas = alpha_schedule(len(ts), alpha_scale)
    layers = guidance_layers(unet, z.shape[-1], grid)
    grads, records = {}, []
    for i, t in enumerate(ts):
        tt = torch.tensor([int(t)])
        if i in guided_steps:
            zg, g, L, LT, LI = guidance_grad(unet, z, cond, tt, context, key_tokens, corner_cells, lam,
                                             grid, worst_token, layers)
            grads[i] = g.detach()
            records.append({"step": i, "t": int(t), "L": float(L), "L_T": float(LT), "L_I": float(LI),
                            "alpha": alphas[i]})
            z = (zg - alphas[i] * g).detach()
        with torch.no_grad():
            eps = cfg_eps(unet, z, cond, tt, context, uncond_context, guidance_scale, image_guidance_scale)
            z = sched.step(eps, int(t), z)
    return z, grads, records


def _last_in_order(unet, names):
    order = [n for n, _ in unet.named_modules() if n in set(names)]
    return order[-1]
