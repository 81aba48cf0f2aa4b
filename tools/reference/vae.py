"""Plain-PyTorch AutoencoderKL (diffusers semantics and state_dict names):
encoder -> quant_conv -> mean of the latent distribution; decoder with
post_quant_conv, single-head mid attention, ResnetBlock2D without time
embedding. `convert_legacy_attention` maps the old query/key/value/proj_attn
names to to_q/to_k/to_v/to_out.0 (1x1-conv weights are squeezed to linear).
Test-time oracle; run with /usr/bin/python3.
"""
import torch
import torch.nn.functional as F
from torch import nn

from unet import Downsample2D, ResnetBlock2D, Upsample2D

DEFAULTS = {"in_channels": 3, "out_channels": 3, "down_block_types": ["DownEncoderBlock2D"],
            "up_block_types": ["UpDecoderBlock2D"], "block_out_channels": [64], "layers_per_block": 1,
            "act_fn": "silu", "latent_channels": 4, "norm_num_groups": 32, "sample_size": 32,
            "scaling_factor": 0.18215, "mid_block_add_attention": True}

EPS = 1e-6


class VaeAttention(nn.Module):
    """UNetMidBlock2D attention: GN, one head of dim C, q/k/v/out with bias, residual."""

    def __init__(self, c, groups):
        super().__init__()
        self.group_norm = nn.GroupNorm(groups, c, eps=EPS)
        self.to_q, self.to_k, self.to_v = nn.Linear(c, c), nn.Linear(c, c), nn.Linear(c, c)
        self.to_out = nn.ModuleList([nn.Linear(c, c), nn.Dropout(0.0)])

    def forward(self, x):
        b, c, h, w = x.shape
        t = self.group_norm(x).reshape(b, c, h * w).transpose(1, 2)
        q, k, v = self.to_q(t), self.to_k(t), self.to_v(t)
        p = torch.softmax(q @ k.transpose(1, 2) * c ** -0.5, dim=-1)
        o = self.to_out[0](p @ v)
        return o.transpose(1, 2).reshape(b, c, h, w) + x


class MidBlock(nn.Module):
    def __init__(self, c, groups, attn):
        super().__init__()
        self.resnets = nn.ModuleList([ResnetBlock2D(c, c, None, groups, EPS), ResnetBlock2D(c, c, None, groups, EPS)])
        self.attentions = nn.ModuleList([VaeAttention(c, groups)]) if attn else None

    def forward(self, x):
        x = self.resnets[0](x, None)
        if self.attentions is not None:
            x = self.attentions[0](x)
        return self.resnets[1](x, None)


class DownEncoderBlock(nn.Module):
    def __init__(self, cin, cout, n, groups, add_down):
        super().__init__()
        self.resnets = nn.ModuleList([ResnetBlock2D(cin if i == 0 else cout, cout, None, groups, EPS) for i in range(n)])
        self.downsamplers = nn.ModuleList([Downsample2D(cout, 0)]) if add_down else None

    def forward(self, x):
        for r in self.resnets:
            x = r(x, None)
        return self.downsamplers[0](x) if self.downsamplers is not None else x


class UpDecoderBlock(nn.Module):
    def __init__(self, cin, cout, n, groups, add_up):
        super().__init__()
        self.resnets = nn.ModuleList([ResnetBlock2D(cin if i == 0 else cout, cout, None, groups, EPS) for i in range(n)])
        self.upsamplers = nn.ModuleList([Upsample2D(cout)]) if add_up else None

    def forward(self, x):
        for r in self.resnets:
            x = r(x, None)
        return self.upsamplers[0](x) if self.upsamplers is not None else x


class Encoder(nn.Module):
    def __init__(self, c):
        super().__init__()
        boc, g = c["block_out_channels"], c["norm_num_groups"]
        self.conv_in = nn.Conv2d(c["in_channels"], boc[0], 3, padding=1)
        self.down_blocks = nn.ModuleList()
        out = boc[0]
        for i, _ in enumerate(c["down_block_types"]):
            cin, out = out, boc[i]
            self.down_blocks.append(DownEncoderBlock(cin, out, c["layers_per_block"], g, i != len(boc) - 1))
        self.mid_block = MidBlock(boc[-1], g, c["mid_block_add_attention"])
        self.conv_norm_out = nn.GroupNorm(g, boc[-1], eps=EPS)
        self.conv_out = nn.Conv2d(boc[-1], 2 * c["latent_channels"], 3, padding=1)

    def forward(self, x):
        x = self.conv_in(x)
        for b in self.down_blocks:
            x = b(x)
        x = self.mid_block(x)
        return self.conv_out(F.silu(self.conv_norm_out(x)))


class Decoder(nn.Module):
    def __init__(self, c):
        super().__init__()
        boc, g = c["block_out_channels"], c["norm_num_groups"]
        self.conv_in = nn.Conv2d(c["latent_channels"], boc[-1], 3, padding=1)
        self.mid_block = MidBlock(boc[-1], g, c["mid_block_add_attention"])
        rboc = list(reversed(boc))
        self.up_blocks = nn.ModuleList()
        out = rboc[0]
        for i, _ in enumerate(c["up_block_types"]):
            cin, out = out, rboc[i]
            self.up_blocks.append(UpDecoderBlock(cin, out, c["layers_per_block"] + 1, g, i != len(boc) - 1))
        self.conv_norm_out = nn.GroupNorm(g, boc[0], eps=EPS)
        self.conv_out = nn.Conv2d(boc[0], c["out_channels"], 3, padding=1)

    def forward(self, z):
        x = self.mid_block(self.conv_in(z))
        for b in self.up_blocks:
            x = b(x)
        return self.conv_out(F.silu(self.conv_norm_out(x)))


class AutoencoderKL(nn.Module):
    def __init__(self, config):
        super().__init__()
        c = dict(DEFAULTS)
        c.update({k: v for k, v in config.items() if not k.startswith("_")})
        for t in c["down_block_types"]:
            if t != "DownEncoderBlock2D":
                raise ValueError(f"unsupported down block {t}")
        for t in c["up_block_types"]:
            if t != "UpDecoderBlock2D":
                raise ValueError(f"unsupported up block {t}")
        self.config = c
        lc = c["latent_channels"]
        self.encoder = Encoder(c)
        self.decoder = Decoder(c)
        self.quant_conv = nn.Conv2d(2 * lc, 2 * lc, 1)
        self.post_quant_conv = nn.Conv2d(lc, lc, 1)

    def encode_mean(self, image):
        """image in [-1, 1], (B, 3, H, W) -> latent mean (B, lc, H/f, W/f), NOT scaled."""
        moments = self.quant_conv(self.encoder(image))
        return moments[:, : self.config["latent_channels"]]

    def decode(self, latent_scaled):
        """latent * scaling_factor in, decoder output (B, 3, H, W) out (not clamped)."""
        return self.decoder(self.post_quant_conv(latent_scaled / self.config["scaling_factor"]))


def convert_legacy_attention(sd):
    """Old VAE checkpoints: mid_block.attentions.0.{query,key,value,proj_attn}
    (and group_norm); weights may be 1x1 convs (C, C, 1, 1)."""
    out = {}
    ren = {"query": "to_q", "key": "to_k", "value": "to_v", "proj_attn": "to_out.0"}
    for k, v in sd.items():
        parts = k.split(".")
        if "attentions" in parts and len(parts) >= 2 and parts[-2] in ren:
            k = ".".join(parts[:-2] + [ren[parts[-2]], parts[-1]])
            if v.dim() == 4:
                v = v[:, :, 0, 0]
        out[k] = v
    return out
