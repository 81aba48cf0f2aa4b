"""diffusers DDIMScheduler formulas in plain numpy/torch (test-time oracle).

Betas are built in float32 like diffusers (torch.linspace in float32, then
torch.cumprod); the per-step scalars are 0-d float32 tensors exactly as in
diffusers 0.21, so only the tensor arithmetic runs in the sample's dtype.
Run with /usr/bin/python3.
"""
import math

import numpy as np
import torch

DEFAULTS = {
    "num_train_timesteps": 1000, "beta_start": 0.0001, "beta_end": 0.02, "beta_schedule": "linear",
    "clip_sample": True, "clip_sample_range": 1.0, "set_alpha_to_one": True, "steps_offset": 0,
    "prediction_type": "epsilon", "thresholding": False, "timestep_spacing": "leading",
    "rescale_betas_zero_snr": False,
}


def betas_for(cfg):
    T = cfg["num_train_timesteps"]
    kind = cfg["beta_schedule"]
    if kind == "linear":
        return torch.linspace(cfg["beta_start"], cfg["beta_end"], T, dtype=torch.float32)
    if kind == "scaled_linear":
        return torch.linspace(cfg["beta_start"] ** 0.5, cfg["beta_end"] ** 0.5, T, dtype=torch.float32) ** 2
    if kind == "squaredcos_cap_v2":
        def abar(t):
            return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2
        return torch.tensor([min(1 - abar((i + 1) / T) / abar(i / T), 0.999) for i in range(T)], dtype=torch.float32)
    raise ValueError(f"unknown beta_schedule {kind!r}")


class DDIM:
    def __init__(self, **kw):
        c = dict(DEFAULTS)
        c.update(kw)
        if c["thresholding"] or c["rescale_betas_zero_snr"]:
            raise ValueError("thresholding / rescale_betas_zero_snr are not modelled")
        self.cfg = c
        self.betas = betas_for(c)
        self.alphas_cumprod = torch.cumprod(1.0 - self.betas, dim=0)
        self.final_alpha_cumprod = torch.tensor(1.0) if c["set_alpha_to_one"] else self.alphas_cumprod[0]
        self.timesteps = None
        self.num_inference_steps = None

    def set_timesteps(self, n):
        T = self.cfg["num_train_timesteps"]
        if n > T:
            raise ValueError("num_inference_steps > num_train_timesteps")
        self.num_inference_steps = n
        sp = self.cfg["timestep_spacing"]
        if sp == "linspace":
            ts = np.linspace(0, T - 1, n).round()[::-1].copy().astype(np.int64)
        elif sp == "leading":
            ratio = T // n
            ts = (np.arange(0, n) * ratio).round()[::-1].copy().astype(np.int64)
            ts += self.cfg["steps_offset"]
        elif sp == "trailing":
            ratio = T / n
            ts = np.round(np.arange(T, 0, -ratio)).astype(np.int64)
            ts -= 1
        else:
            raise ValueError(f"unknown timestep_spacing {sp!r}")
        self.timesteps = ts
        return ts

    def step(self, model_output, t, sample, eta=0.0, noise=None, use_clipped_model_output=False):
        T = self.cfg["num_train_timesteps"]
        prev_t = t - T // self.num_inference_steps
        # Like diffusers, the scalars are 0-d float32 tensors: their arithmetic
        # (1 - a, sqrt, the variance) rounds to float32 before meeting the sample.
        a_t = self.alphas_cumprod[t]
        a_prev = self.alphas_cumprod[prev_t] if prev_t >= 0 else self.final_alpha_cumprod
        b_t = 1 - a_t
        pt = self.cfg["prediction_type"]
        if pt == "epsilon":
            x0 = (sample - b_t ** 0.5 * model_output) / a_t ** 0.5
            eps = model_output
        elif pt == "sample":
            x0 = model_output
            eps = (sample - a_t ** 0.5 * x0) / b_t ** 0.5
        elif pt == "v_prediction":
            x0 = a_t ** 0.5 * sample - b_t ** 0.5 * model_output
            eps = a_t ** 0.5 * model_output + b_t ** 0.5 * sample
        else:
            raise ValueError(f"unknown prediction_type {pt!r}")
        if self.cfg["clip_sample"]:
            r = self.cfg["clip_sample_range"]
            x0 = x0.clamp(-r, r)
        b_prev = 1 - a_prev
        var = (b_prev / b_t) * (1 - a_t / a_prev)
        std = eta * var ** 0.5
        if use_clipped_model_output:
            eps = (sample - a_t ** 0.5 * x0) / b_t ** 0.5
        direction = (1 - a_prev - std ** 2) ** 0.5 * eps
        prev = a_prev ** 0.5 * x0 + direction
        if eta > 0:
            if noise is None:
                raise ValueError("eta > 0 needs a noise tensor")
            prev = prev + std * noise
        return prev
