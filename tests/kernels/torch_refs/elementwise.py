"""PyTorch references for kernels/elementwise.hpp, softmax.hpp, reduce.hpp."""
import torch


def add(x, a):
    return [x[0] + x[1]]


def mul(x, a):
    return [x[0] * x[1]]


def scale(x, a):
    return [a["s"] * x[0]]


def softmax(x, a):
    return [torch.softmax(a["scale"] * x[0], dim=-1)]


def reduce_sum(x, a):
    return [x[0].sum(dim=a["axis"]).reshape(a["out_shape"])]


def reduce_max(x, a):
    # torch.max(dim) sends the gradient to the returned index (first max).
    return [x[0].max(dim=a["axis"]).values.reshape(a["out_shape"])]


REFS = {"add": add, "mul": mul, "scale": scale, "softmax": softmax, "reduce_sum": reduce_sum, "reduce_max": reduce_max}
