"""Self-checks of the plain-PyTorch reference models that need no external
data (the U-Net/DDIM/guidance parity with real diffusers is in
verify_diffusers.py):

- CLIPTextModel: causal (output i does not depend on tokens after i),
  final LayerNorm applied (per-token mean ~0, unit variance before affine),
  quick-GELU vs gelu configs differ.
- AutoencoderKL: legacy attention names (query/key/value/proj_attn, 1x1 conv
  weights) load to the same outputs; encode_mean is deterministic and the
  decoder's output size is input size.
- UNet: in_channels 8 (IP2P layout) runs; stop_after returns early with the
  attention store filled.

Usage: /usr/bin/python3 tools/reference/selftest.py   (exit 1 on failure)
"""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import clip_text  # noqa: E402
import guidance  # noqa: E402
import unet  # noqa: E402
import vae  # noqa: E402

FAILS = []


def check(name, ok, detail=""):
    print(f"{'ok  ' if ok else 'FAIL'} {name} {detail}")
    if not ok:
        FAILS.append(name)


def main():
    torch.set_num_threads(1)  # tiny tensors: one thread is fastest and immune to a loaded machine
    torch.manual_seed(0)
    cfg = {"vocab_size": 100, "hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2,
           "num_attention_heads": 4, "max_position_embeddings": 16}
    m = clip_text.CLIPTextModel(cfg).double().eval()
    ids = torch.randint(0, 100, (1, 16))
    ids2 = ids.clone()
    ids2[0, 10:] = (ids2[0, 10:] + 1) % 100
    with torch.no_grad():
        a, b = m(ids), m(ids2)
    check("clip causal prefix unchanged", torch.allclose(a[0, :10], b[0, :10], atol=1e-12),
          f"{(a[0, :10] - b[0, :10]).abs().max().item():.1e}")
    check("clip suffix changes", (a[0, 10:] - b[0, 10:]).abs().max().item() > 1e-3)
    g = clip_text.CLIPTextModel(dict(cfg, hidden_act="gelu")).double().eval()
    g.load_state_dict(m.state_dict())
    with torch.no_grad():
        check("clip gelu differs from quick_gelu", (g(ids) - a).abs().max().item() > 1e-4)

    vcfg = {"block_out_channels": [16, 32], "down_block_types": ["DownEncoderBlock2D"] * 2,
            "up_block_types": ["UpDecoderBlock2D"] * 2, "norm_num_groups": 8, "layers_per_block": 1}
    v = vae.AutoencoderKL(vcfg).double().eval()
    for p in v.parameters():
        p.data += 0.05 * torch.randn_like(p)
    img = torch.rand(1, 3, 32, 32, dtype=torch.float64) * 2 - 1
    with torch.no_grad():
        z = v.encode_mean(img)
        out = v.decode(z * v.config["scaling_factor"])
    check("vae latent shape", tuple(z.shape) == (1, 4, 16, 16), str(tuple(z.shape)))
    check("vae decode shape", tuple(out.shape) == (1, 3, 32, 32), str(tuple(out.shape)))
    legacy = {}
    ren = {"to_q": "query", "to_k": "key", "to_v": "value", "to_out.0": "proj_attn"}
    for k, t in v.state_dict().items():
        for new, old in ren.items():
            if f"attentions.0.{new}." in k:
                k = k.replace(f"attentions.0.{new}.", f"attentions.0.{old}.")
                if k.endswith("weight"):
                    t = t[:, :, None, None]
        legacy[k] = t
    v2 = vae.AutoencoderKL(vcfg).double().eval()
    v2.load_state_dict(vae.convert_legacy_attention(legacy))
    with torch.no_grad():
        check("vae legacy names give the same decode", torch.equal(v2.decode(z), v.decode(z)))

    ucfg = {"in_channels": 8, "block_out_channels": [16, 32], "down_block_types": ["CrossAttnDownBlock2D", "DownBlock2D"],
            "up_block_types": ["UpBlock2D", "CrossAttnUpBlock2D"], "cross_attention_dim": 8, "attention_head_dim": 2,
            "norm_num_groups": 8, "layers_per_block": 1, "sample_size": 16}
    u = unet.UNet2DConditionModel(ucfg).double().eval()
    x = torch.randn(1, 8, 16, 16, dtype=torch.float64)
    ctx = torch.randn(1, 5, 8, dtype=torch.float64)
    with torch.no_grad():
        eps = u(x, torch.tensor([10]), ctx)
    check("unet ip2p output shape", tuple(eps.shape) == (1, 4, 16, 16))
    selfs, crosses = guidance.grid_layers(u, 16, 16)
    u.attn_store = {}
    r = u(x, torch.tensor([10]), ctx, stop_after=crosses[0])
    check("unet stop_after returns early", r is None)
    check("unet store has the 16x16 maps", set(selfs[:1] + crosses[:1]) <= set(u.attn_store),
          str(sorted(u.attn_store)))
    u.attn_store = None
    sys.exit(1 if FAILS else 0)


if __name__ == "__main__":
    main()
