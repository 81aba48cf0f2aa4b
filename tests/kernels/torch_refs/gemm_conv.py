"""PyTorch references for the GEMM family, convolutions and resampling ops
(kernels/linear.hpp, matmul.hpp, conv.hpp, resample.hpp, concat.hpp)."""
import torch
import torch.nn.functional as F


def linear(x, a):
    return [F.linear(x[0], x[1], x[2] if len(x) > 2 else None)]


def batched_matmul(x, a):
    p = x[0].transpose(-1, -2) if a.get("trans_a") else x[0]
    q = x[1].transpose(-1, -2) if a.get("trans_b") else x[1]
    return [torch.matmul(p, q)]


def conv(x, a):
    fn = F.conv3d if x[1].dim() == 5 else F.conv2d
    return [fn(x[0], x[1], x[2] if len(x) > 2 else None, stride=a["stride"], padding=a["padding"])]


def avg_pool_down(x, a):
    fn = F.avg_pool3d if x[0].dim() == 5 else F.avg_pool2d
    return [fn(x[0], a["factor"])]


def upsample_nearest2x(x, a):
    return [F.interpolate(x[0], scale_factor=2.0, mode="nearest")]


def concat_channels(x, a):
    return [torch.cat(x, dim=1)]


REFS = {
    "linear": linear,
    "batched_matmul": batched_matmul,
    "conv": conv,
    "avg_pool_down": avg_pool_down,
    "upsample_nearest2x": upsample_nearest2x,
    "concat_channels": concat_channels,
}
