"""PyTorch references for element-wise activations (kernels/activations.hpp)."""
import math

import torch
import torch.nn.functional as F


def silu(x, a):
    return [F.silu(x[0])]


def gelu(x, a):
    return [F.gelu(x[0])]


def gelu_tanh(x, a):
    # F.gelu(approximate="tanh") exists in torch 1.13; written out so the
    # formula is visible.
    v = x[0]
    return [0.5 * v * (1.0 + torch.tanh(math.sqrt(2.0 / math.pi) * (v + 0.044715 * v ** 3)))]


def quick_gelu(x, a):
    return [x[0] * torch.sigmoid(1.702 * x[0])]


def geglu(x, a):
    # diffusers GEGLU: proj output split in half along the last axis,
    # hidden * gelu(gate).
    h, g = x[0].chunk(2, dim=-1)
    return [h * F.gelu(g)]


REFS = {"silu": silu, "gelu": gelu, "gelu_tanh": gelu_tanh, "quick_gelu": quick_gelu, "geglu": geglu}
