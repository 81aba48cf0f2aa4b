"""PyTorch references for kernels/gaussian_smooth.hpp (Attend-and-Excite's
GaussianSmoothing with reflect padding) and kernels/timestep_embedding.hpp
(diffusers get_timestep_embedding, computed in float32 like diffusers)."""
import math

import torch
import torch.nn.functional as F


def gaussian_smooth(x, a):
    k, sigma = a["kernel_size"], a["sigma"]
    # utils/gaussian_smoothing.py: weight ∝ exp(-((x - mean) / (2 std))^2)
    grid = torch.arange(k, dtype=torch.float64)
    mean = (k - 1) / 2
    g = 1 / (sigma * math.sqrt(2 * math.pi)) * torch.exp(-(((grid - mean) / (2 * sigma)) ** 2))
    kern = torch.outer(g, g)
    kern = kern / kern.sum()
    m = x[0][:, None]  # (B, 1, H, W)
    m = F.pad(m, (k // 2,) * 4, mode="reflect")
    return [F.conv2d(m, kern[None, None].to(m.dtype))[:, 0]]


def timestep_embedding(x, a):
    # diffusers.models.embeddings.get_timestep_embedding, float32 throughout
    t = x[0].float()
    dim, shift, scale, max_period = a["dim"], a["shift"], a["scale"], a["max_period"]
    half = dim // 2
    exponent = -math.log(max_period) * torch.arange(start=0, end=half, dtype=torch.float32)
    exponent = exponent / (half - shift)
    emb = torch.exp(exponent)
    emb = t[:, None].float() * emb[None, :]
    emb = scale * emb
    emb = torch.cat([torch.sin(emb), torch.cos(emb)], dim=-1)
    if a["flip"]:
        emb = torch.cat([emb[:, half:], emb[:, :half]], dim=-1)
    if dim % 2 == 1:
        emb = F.pad(emb, (0, 1, 0, 0))
    return [emb.double()]


REFS = {"gaussian_smooth": gaussian_smooth, "timestep_embedding": timestep_embedding}
