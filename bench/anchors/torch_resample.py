"""PyTorch anchors for average-pool /2, nearest x2 upsample and channel
concat (bench/bench_kernels_resample.cpp). The benchmark's h/w (and d) are
the LARGER of the two resolutions in every op."""
import torch
import torch.nn.functional as F


def _big(p):
    d3 = "d" in p
    spatial = [p["d"], p["h"], p["w"]] if d3 else [p["h"], p["w"]]
    return d3, spatial


def avg_pool(p):
    d3, s = _big(p)
    x = torch.randn(p["n"], p["c"], *s)
    fn = F.avg_pool3d if d3 else F.avg_pool2d
    return lambda: fn(x, 2)


def upsample(p):
    d3, s = _big(p)
    x = torch.randn(p["n"], p["c"], *[v // 2 for v in s])
    return lambda: F.interpolate(x, scale_factor=2.0, mode="nearest")


def concat(p):
    d3, s = _big(p)
    a = torch.randn(p["n"], p["c"] // 2, *s)
    b = torch.randn(p["n"], p["c"] - p["c"] // 2, *s)
    return lambda: torch.cat([a, b], dim=1)


ANCHORS = {
    "avg_pool2d": avg_pool, "avg_pool3d": avg_pool,
    "upsample2d": upsample, "upsample3d": upsample,
    "concat2d": concat, "concat3d": concat,
}
