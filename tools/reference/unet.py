"""Plain-PyTorch UNet2DConditionModel with diffusers' semantics and state_dict
names (test-time oracle for grasprt; diffusers itself is not installed).

Covers the block types SD 1.x / InstructPix2Pix use: CrossAttnDownBlock2D,
DownBlock2D, UNetMidBlock2DCrossAttn, UpBlock2D, CrossAttnUpBlock2D;
positional time embedding (flip_sin_to_cos, freq_shift), ResnetBlock2D
(time_embedding_norm "default"), Transformer2DModel (GN eps 1e-6, proj_in /
proj_out as 1x1 conv or linear), BasicTransformerBlock (attn1, attn2, GEGLU).
Built from a diffusers config dict (unet_config.json). in_channels > 4 is the
IP2P layout: the caller concatenates [noisy latent, condition] on channels.

Attention probabilities can be recorded: set `unet.attn_store = {}` and every
Attention module writes (name -> probs of shape (B*heads, Nq, Nk)) into it,
keeping the autograd graph (the guidance loss differentiates through them).
Run with /usr/bin/python3.
"""
import math

import torch
import torch.nn.functional as F
from torch import nn

_DEFAULTS = {
    "in_channels": 4, "out_channels": 4, "flip_sin_to_cos": True, "freq_shift": 0,
    "block_out_channels": [320, 640, 1280, 1280], "layers_per_block": 2,
    "down_block_types": ["CrossAttnDownBlock2D"] * 3 + ["DownBlock2D"],
    "up_block_types": ["UpBlock2D"] + ["CrossAttnUpBlock2D"] * 3,
    "mid_block_type": "UNetMidBlock2DCrossAttn", "cross_attention_dim": 1280,
    "attention_head_dim": 8, "num_attention_heads": None, "norm_num_groups": 32, "norm_eps": 1e-5,
    "downsample_padding": 1, "mid_block_scale_factor": 1.0, "use_linear_projection": False,
    "transformer_layers_per_block": 1, "act_fn": "silu", "only_cross_attention": False,
    "upcast_attention": False, "resnet_time_scale_shift": "default", "center_input_sample": False,
    "time_embedding_type": "positional", "conv_in_kernel": 3, "conv_out_kernel": 3,
}


def resolve_config(cfg):
    c = dict(_DEFAULTS)
    c.update({k: v for k, v in cfg.items() if not k.startswith("_")})
    for key, want in (("act_fn", "silu"), ("resnet_time_scale_shift", "default"),
                      ("time_embedding_type", "positional"), ("mid_block_type", "UNetMidBlock2DCrossAttn")):
        if c[key] != want:
            raise ValueError(f"unsupported {key}={c[key]!r}")
    for key in ("class_embed_type", "addition_embed_type", "encoder_hid_dim", "time_cond_proj_dim", "num_class_embeds"):
        if c.get(key) is not None:
            raise ValueError(f"unsupported {key}={c[key]!r}")
    n = len(c["block_out_channels"])
    # diffusers' legacy naming: attention_head_dim means the number of heads
    # unless num_attention_heads is given.
    heads = c["num_attention_heads"] if c["num_attention_heads"] is not None else c["attention_head_dim"]
    c["heads"] = list(heads) if isinstance(heads, (list, tuple)) else [heads] * n
    lpb = c["layers_per_block"]
    c["layers"] = list(lpb) if isinstance(lpb, (list, tuple)) else [lpb] * n
    tl = c["transformer_layers_per_block"]
    c["tlayers"] = list(tl) if isinstance(tl, (list, tuple)) else [tl] * n
    oca = c["only_cross_attention"]
    if (oca if isinstance(oca, bool) else any(oca)):
        raise ValueError("only_cross_attention is not supported")
    return c


def timestep_embedding(t, dim, flip_sin_to_cos, freq_shift, max_period=10000):
    """diffusers get_timestep_embedding; like diffusers, computed in float32."""
    half = dim // 2
    exponent = -math.log(max_period) * torch.arange(half, dtype=torch.float32) / (half - freq_shift)
    emb = t.reshape(-1)[:, None].float() * torch.exp(exponent)[None, :]
    emb = torch.cat([torch.sin(emb), torch.cos(emb)], dim=-1)
    if flip_sin_to_cos:
        emb = torch.cat([emb[:, half:], emb[:, :half]], dim=-1)
    if dim % 2 == 1:
        emb = F.pad(emb, (0, 1))
    return emb


class TimestepEmbedding(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.linear_1 = nn.Linear(cin, cout)
        self.linear_2 = nn.Linear(cout, cout)

    def forward(self, x):
        return self.linear_2(F.silu(self.linear_1(x)))


class ResnetBlock2D(nn.Module):
    def __init__(self, cin, cout, temb, groups, eps, output_scale_factor=1.0):
        super().__init__()
        self.norm1 = nn.GroupNorm(groups, cin, eps=eps)
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1)
        self.time_emb_proj = nn.Linear(temb, cout) if temb is not None else None
        self.norm2 = nn.GroupNorm(groups, cout, eps=eps)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.conv_shortcut = nn.Conv2d(cin, cout, 1) if cin != cout else None
        self.output_scale_factor = output_scale_factor

    def forward(self, x, temb):
        h = self.conv1(F.silu(self.norm1(x)))
        if self.time_emb_proj is not None and temb is not None:
            h = h + self.time_emb_proj(F.silu(temb))[:, :, None, None]
        h = self.conv2(F.silu(self.norm2(h)))
        if self.conv_shortcut is not None:
            x = self.conv_shortcut(x)
        return (x + h) / self.output_scale_factor


class Attention(nn.Module):
    """diffusers Attention (AttnProcessor semantics): no q/k/v bias, to_out.0 with bias."""

    def __init__(self, query_dim, heads, dim_head, context_dim=None, bias=False, out_bias=True):
        super().__init__()
        inner = heads * dim_head
        context_dim = context_dim or query_dim
        self.heads = heads
        self.scale = dim_head ** -0.5
        self.to_q = nn.Linear(query_dim, inner, bias=bias)
        self.to_k = nn.Linear(context_dim, inner, bias=bias)
        self.to_v = nn.Linear(context_dim, inner, bias=bias)
        self.to_out = nn.ModuleList([nn.Linear(inner, query_dim, bias=out_bias), nn.Dropout(0.0)])
        self.store = None  # (dict, name) set by the owner model to record probabilities

    def forward(self, x, context=None):
        b, n, _ = x.shape
        context = x if context is None else context
        q, k, v = self.to_q(x), self.to_k(context), self.to_v(context)

        def heads(t):  # (B, N, H*D) -> (B*H, N, D), b-major like diffusers
            return t.reshape(b, t.shape[1], self.heads, -1).permute(0, 2, 1, 3).reshape(b * self.heads, t.shape[1], -1)

        q, k, v = heads(q), heads(k), heads(v)
        probs = torch.softmax(torch.bmm(q, k.transpose(1, 2)) * self.scale, dim=-1)
        if self.store is not None and self.store[0] is not None:
            self.store[0][self.store[1]] = probs
        o = torch.bmm(probs, v)
        o = o.reshape(b, self.heads, n, -1).permute(0, 2, 1, 3).reshape(b, n, -1)
        return self.to_out[0](o)


class GEGLU(nn.Module):
    def __init__(self, dim, inner):
        super().__init__()
        self.proj = nn.Linear(dim, inner * 2)

    def forward(self, x):
        h, g = self.proj(x).chunk(2, dim=-1)
        return h * F.gelu(g)


class FeedForward(nn.Module):
    def __init__(self, dim, mult=4):
        super().__init__()
        self.net = nn.ModuleList([GEGLU(dim, dim * mult), nn.Dropout(0.0), nn.Linear(dim * mult, dim)])

    def forward(self, x):
        return self.net[2](self.net[0](x))


class BasicTransformerBlock(nn.Module):
    def __init__(self, dim, heads, dim_head, context_dim):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-5)
        self.attn1 = Attention(dim, heads, dim_head)
        self.norm2 = nn.LayerNorm(dim, eps=1e-5)
        self.attn2 = Attention(dim, heads, dim_head, context_dim=context_dim)
        self.norm3 = nn.LayerNorm(dim, eps=1e-5)
        self.ff = FeedForward(dim)

    def forward(self, x, context):
        x = self.attn1(self.norm1(x)) + x
        x = self.attn2(self.norm2(x), context) + x
        return self.ff(self.norm3(x)) + x


class Transformer2DModel(nn.Module):
    def __init__(self, heads, dim_head, channels, context_dim, groups, layers, linear_proj):
        super().__init__()
        inner = heads * dim_head
        self.linear_proj = linear_proj
        self.norm = nn.GroupNorm(groups, channels, eps=1e-6)
        self.proj_in = nn.Linear(channels, inner) if linear_proj else nn.Conv2d(channels, inner, 1)
        self.transformer_blocks = nn.ModuleList(
            [BasicTransformerBlock(inner, heads, dim_head, context_dim) for _ in range(layers)])
        self.proj_out = nn.Linear(inner, channels) if linear_proj else nn.Conv2d(inner, channels, 1)

    def forward(self, x, context):
        b, c, h, w = x.shape
        res = x
        x = self.norm(x)
        if self.linear_proj:
            x = self.proj_in(x.permute(0, 2, 3, 1).reshape(b, h * w, c))
        else:
            x = self.proj_in(x)
            x = x.permute(0, 2, 3, 1).reshape(b, h * w, -1)
        for blk in self.transformer_blocks:
            x = blk(x, context)
        if self.linear_proj:
            x = self.proj_out(x).reshape(b, h, w, c).permute(0, 3, 1, 2)
        else:
            x = self.proj_out(x.reshape(b, h, w, -1).permute(0, 3, 1, 2))
        return x + res


class Downsample2D(nn.Module):
    def __init__(self, c, padding):
        super().__init__()
        self.padding = padding
        self.conv = nn.Conv2d(c, c, 3, stride=2, padding=padding)

    def forward(self, x):
        if self.padding == 0:
            x = F.pad(x, (0, 1, 0, 1))
        return self.conv(x)


class Upsample2D(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.conv = nn.Conv2d(c, c, 3, padding=1)

    def forward(self, x, size=None):
        x = F.interpolate(x, size=size, mode="nearest") if size is not None else F.interpolate(x, scale_factor=2.0, mode="nearest")
        return self.conv(x)


class DownBlock(nn.Module):
    """CrossAttnDownBlock2D (with_attn) or DownBlock2D."""

    def __init__(self, cin, cout, temb, n, groups, eps, add_down, pad, attn=None):
        super().__init__()
        self.resnets = nn.ModuleList([ResnetBlock2D(cin if i == 0 else cout, cout, temb, groups, eps) for i in range(n)])
        if attn is not None:
            heads, ctx, tl, lin = attn
            self.attentions = nn.ModuleList(
                [Transformer2DModel(heads, cout // heads, cout, ctx, groups, tl, lin) for _ in range(n)])
        else:
            self.attentions = None
        self.downsamplers = nn.ModuleList([Downsample2D(cout, pad)]) if add_down else None

    def forward(self, x, temb, context):
        outs = []
        for i, r in enumerate(self.resnets):
            x = r(x, temb)
            if self.attentions is not None:
                x = self.attentions[i](x, context)
            outs.append(x)
        if self.downsamplers is not None:
            x = self.downsamplers[0](x)
            outs.append(x)
        return x, outs


class UpBlock(nn.Module):
    """CrossAttnUpBlock2D (with attn) or UpBlock2D."""

    def __init__(self, cin, cout, prev, temb, n, groups, eps, add_up, attn=None):
        super().__init__()
        rs = []
        for i in range(n):
            skip = cin if i == n - 1 else cout
            rin = prev if i == 0 else cout
            rs.append(ResnetBlock2D(rin + skip, cout, temb, groups, eps))
        self.resnets = nn.ModuleList(rs)
        if attn is not None:
            heads, ctx, tl, lin = attn
            self.attentions = nn.ModuleList(
                [Transformer2DModel(heads, cout // heads, cout, ctx, groups, tl, lin) for _ in range(n)])
        else:
            self.attentions = None
        self.upsamplers = nn.ModuleList([Upsample2D(cout)]) if add_up else None

    def forward(self, x, skips, temb, context, size=None):
        for i, r in enumerate(self.resnets):
            x = torch.cat([x, skips[-1]], dim=1)
            skips = skips[:-1]
            x = r(x, temb)
            if self.attentions is not None:
                x = self.attentions[i](x, context)
        if self.upsamplers is not None:
            x = self.upsamplers[0](x, size)
        return x


class MidBlock(nn.Module):
    def __init__(self, c, temb, groups, eps, heads, ctx, tl, lin, scale):
        super().__init__()
        self.resnets = nn.ModuleList([ResnetBlock2D(c, c, temb, groups, eps, scale), ResnetBlock2D(c, c, temb, groups, eps, scale)])
        self.attentions = nn.ModuleList([Transformer2DModel(heads, c // heads, c, ctx, groups, tl, lin)])

    def forward(self, x, temb, context):
        x = self.resnets[0](x, temb)
        x = self.attentions[0](x, context)
        return self.resnets[1](x, temb)


class UNet2DConditionModel(nn.Module):
    def __init__(self, config):
        super().__init__()
        c = resolve_config(config)
        self.config = c
        boc = c["block_out_channels"]
        g, eps, ctx, lin = c["norm_num_groups"], c["norm_eps"], c["cross_attention_dim"], c["use_linear_projection"]
        temb = boc[0] * 4
        self.conv_in = nn.Conv2d(c["in_channels"], boc[0], c["conv_in_kernel"], padding=(c["conv_in_kernel"] - 1) // 2)
        self.time_embedding = TimestepEmbedding(boc[0], temb)
        self.down_blocks = nn.ModuleList()
        out = boc[0]
        for i, kind in enumerate(c["down_block_types"]):
            cin, out = out, boc[i]
            final = i == len(boc) - 1
            if kind == "CrossAttnDownBlock2D":
                attn = (c["heads"][i], ctx, c["tlayers"][i], lin)
            elif kind == "DownBlock2D":
                attn = None
            else:
                raise ValueError(f"unsupported down block {kind}")
            self.down_blocks.append(DownBlock(cin, out, temb, c["layers"][i], g, eps, not final, c["downsample_padding"], attn))
        self.mid_block = MidBlock(boc[-1], temb, g, eps, c["heads"][-1], ctx, c["tlayers"][-1], lin, c["mid_block_scale_factor"])
        rboc = list(reversed(boc))
        rheads = list(reversed(c["heads"]))
        rlayers = list(reversed(c["layers"]))
        rtl = list(reversed(c["tlayers"]))
        self.up_blocks = nn.ModuleList()
        out = rboc[0]
        for i, kind in enumerate(c["up_block_types"]):
            prev, out = out, rboc[i]
            cin = rboc[min(i + 1, len(boc) - 1)]
            final = i == len(boc) - 1
            if kind == "CrossAttnUpBlock2D":
                attn = (rheads[i], ctx, rtl[i], lin)
            elif kind == "UpBlock2D":
                attn = None
            else:
                raise ValueError(f"unsupported up block {kind}")
            self.up_blocks.append(UpBlock(cin, out, prev, temb, rlayers[i] + 1, g, eps, not final, attn))
        self.conv_norm_out = nn.GroupNorm(g, boc[0], eps=eps)
        self.conv_out = nn.Conv2d(boc[0], c["out_channels"], c["conv_out_kernel"], padding=(c["conv_out_kernel"] - 1) // 2)
        self._store = [None, None]
        for name, m in self.named_modules():
            if isinstance(m, Attention):
                m.store = _StoreRef(self._store, name)

    @property
    def attn_store(self):
        return self._store[0]

    @attn_store.setter
    def attn_store(self, d):
        self._store[0] = d

    def forward(self, sample, timestep, context, stop_after=None):
        """sample (B, in_channels, H, W), timestep scalar/(B,), context (B, L, cross_dim).
        stop_after: name of an Attention module; if given, the forward returns
        None right after it ran (the taped guidance pass needs nothing later)."""
        c = self.config
        if c["center_input_sample"]:
            sample = 2 * sample - 1.0
        t = torch.as_tensor(timestep).reshape(-1)
        if t.numel() == 1:
            t = t.expand(sample.shape[0])
        temb = self.time_embedding(timestep_embedding(t, c["block_out_channels"][0], c["flip_sin_to_cos"], c["freq_shift"]).to(sample.dtype))
        x = self.conv_in(sample)
        skips = [x]
        for blk in self.down_blocks:
            x, outs = blk(x, temb, context)
            skips.extend(outs)
            if stop_after is not None and stop_after in self.attn_store:
                return None
        x = self.mid_block(x, temb, context)
        if stop_after is not None and stop_after in self.attn_store:
            return None
        ups = 2 ** (len(self.up_blocks) - 1)
        forward_size = any(s % ups != 0 for s in sample.shape[-2:])
        for i, blk in enumerate(self.up_blocks):
            n = len(blk.resnets)
            res, skips = skips[-n:], skips[:-n]
            size = skips[-1].shape[2:] if (forward_size and i < len(self.up_blocks) - 1) else None
            x = blk(x, res, temb, context, size)
            if stop_after is not None and stop_after in self.attn_store:
                return None
        return self.conv_out(F.silu(self.conv_norm_out(x)))


class _StoreRef:
    """Lets every Attention write into the model's current store dict."""

    def __init__(self, holder, name):
        self.holder, self.name = holder, name

    def __getitem__(self, i):
        return self.holder[0] if i == 0 else self.name
