#!/usr/bin/python3
"""Test oracle for the `ldm_unet` name map (tests/weights/test_ldm_unet.cpp).

Usage: /usr/bin/python3 tests/weights/make_ldm_unet.py REFERENCE_UNET.safetensors OUT_DIR

Renames diffusers U-Net names to original Stable Diffusion (LDM) names with an
independent implementation of diffusers' reverse conversion
(scripts/convert_diffusers_to_original_stable_diffusion.py: block prefix tables
built from layers_per_block and the number of levels), and writes
- OUT_DIR/ref_ldm.safetensors: the reference U-Net's tensors, bytes unchanged,
  under LDM names (3 levels, 2 layers per block);
- OUT_DIR/l1_ldm.safetensors + OUT_DIR/l1_expected.json: a synthetic config
  with layers_per_block=1 and 2 levels (attention on the first level only),
  one f32 scalar-sized tensor per name, and the diffusers names expected.
Needs only the standard library (no torch).
"""
import json
import os
import struct
import sys


def diffusers_to_ldm_prefixes(layers, levels):
    """(diffusers prefix, LDM prefix) pairs, the layout diffusers' script uses."""
    pairs = []
    for i in range(levels):
        for j in range(layers):
            k = (layers + 1) * i + j + 1
            pairs.append((f"down_blocks.{i}.resnets.{j}.", f"input_blocks.{k}.0."))
            pairs.append((f"down_blocks.{i}.attentions.{j}.", f"input_blocks.{k}.1."))
        for j in range(layers + 1):
            k = (layers + 1) * i + j
            pairs.append((f"up_blocks.{i}.resnets.{j}.", f"output_blocks.{k}.0."))
            pairs.append((f"up_blocks.{i}.attentions.{j}.", f"output_blocks.{k}.1."))
        if i + 1 < levels:
            pairs.append((f"down_blocks.{i}.downsamplers.0.conv.",
                          f"input_blocks.{(layers + 1) * (i + 1)}.0.op."))
    pairs += [("mid_block.attentions.0.", "middle_block.1."),
              ("mid_block.resnets.0.", "middle_block.0."),
              ("mid_block.resnets.1.", "middle_block.2."),
              ("time_embedding.linear_1.", "time_embed.0."),
              ("time_embedding.linear_2.", "time_embed.2."),
              ("conv_in.", "input_blocks.0.0."),
              ("conv_norm_out.", "out.0."),
              ("conv_out.", "out.2.")]
    return pairs


RESNET = [("norm1", "in_layers.0"), ("conv1", "in_layers.2"), ("time_emb_proj", "emb_layers.1"),
          ("norm2", "out_layers.0"), ("conv2", "out_layers.3"), ("conv_shortcut", "skip_connection")]


def to_ldm(name, layers, levels, names):
    if ".upsamplers.0.conv." in name:
        i = int(name.split(".")[1])
        k = (layers + 1) * i + layers
        # The upsampler follows the block's attention when the level has one.
        has_attn = any(n.startswith(f"up_blocks.{i}.attentions.") for n in names)
        rest = name[len(f"up_blocks.{i}.upsamplers.0.conv."):]
        return f"model.diffusion_model.output_blocks.{k}.{2 if has_attn else 1}.conv." + rest
    if ".resnets." in name:
        for hf, sd in RESNET:
            name = name.replace(f".{hf}.", f".{sd}.")
    for hf, sd in diffusers_to_ldm_prefixes(layers, levels):
        if name.startswith(hf):
            return "model.diffusion_model." + sd + name[len(hf):]
    raise SystemExit(f"no LDM name for {name}")


def read_safetensors(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    header.pop("__metadata__", None)
    return {k: (v["dtype"], v["shape"], data[v["data_offsets"][0]:v["data_offsets"][1]])
            for k, v in header.items()}


def write_safetensors(path, tensors):
    header, blobs, off = {}, [], 0
    for name, (dtype, shape, raw) in tensors.items():
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [off, off + len(raw)]}
        blobs.append(raw)
        off += len(raw)
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + b"".join(blobs))


def synthetic_names(layers, levels, attn_levels):
    names = ["conv_in.weight", "conv_out.weight", "conv_norm_out.weight",
             "time_embedding.linear_1.weight", "time_embedding.linear_2.bias",
             "mid_block.resnets.0.norm1.weight", "mid_block.resnets.1.conv2.bias",
             "mid_block.attentions.0.proj_in.weight"]
    for i in range(levels):
        for j in range(layers):
            names += [f"down_blocks.{i}.resnets.{j}.{p}.weight" for p, _ in RESNET]
            if i in attn_levels:
                names.append(f"down_blocks.{i}.attentions.{j}.transformer_blocks.0.attn1.to_q.weight")
        if i + 1 < levels:
            names.append(f"down_blocks.{i}.downsamplers.0.conv.weight")
        up_attn = levels - 1 - i in attn_levels
        for j in range(layers + 1):
            names += [f"up_blocks.{i}.resnets.{j}.{p}.bias" for p, _ in RESNET]
            if up_attn:
                names.append(f"up_blocks.{i}.attentions.{j}.norm.bias")
        if i + 1 < levels:
            names.append(f"up_blocks.{i}.upsamplers.0.conv.weight")
    return names


def main():
    ref, out = sys.argv[1], sys.argv[2]
    os.makedirs(out, exist_ok=True)
    tensors = read_safetensors(ref)
    ldm = {to_ldm(k, 2, 3, tensors): v for k, v in sorted(tensors.items())}
    assert len(ldm) == len(tensors)
    write_safetensors(os.path.join(out, "ref_ldm.safetensors"), ldm)

    names = synthetic_names(1, 2, attn_levels={0})
    l1 = {to_ldm(n, 1, 2, names): ("F32", [1], struct.pack("<f", float(i)))
          for i, n in enumerate(names)}
    assert len(l1) == len(names)
    write_safetensors(os.path.join(out, "l1_ldm.safetensors"), l1)
    with open(os.path.join(out, "l1_expected.json"), "w") as f:
        json.dump({ldm_name: names[i] for i, ldm_name in enumerate(l1)}, f, indent=1)


main()
