"""PyTorch references for kernels/norm.hpp (group norm [+SiLU], layer norm)."""
import torch.nn.functional as F


def group_norm(x, a):
    y = F.group_norm(x[0], a["groups"], x[1], x[2], a["eps"])
    return [F.silu(y) if a["silu"] else y]


def layer_norm(x, a):
    return [F.layer_norm(x[0], (x[0].shape[-1],), x[1], x[2], a["eps"])]


REFS = {"group_norm": group_norm, "layer_norm": layer_norm}
