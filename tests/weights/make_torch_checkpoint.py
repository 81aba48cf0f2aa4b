#!/usr/bin/python3
"""Test oracle for tests/weights/test_safetensors.cpp.

Usage: /usr/bin/python3 tests/weights/make_torch_checkpoint.py OUT_DIR

Builds a state_dict with torch (fixed seed; every dtype torch and .grw share,
0-d and empty tensors), saves it as OUT_DIR/model.ckpt nested under
'state_dict' (as Lightning/LDM do), converts it with tools/convert_torch.py to
OUT_DIR/model.safetensors, and writes the expected raw bytes of every tensor to
OUT_DIR/expected/<name>.bin plus OUT_DIR/manifest.json {name: [dtype, shape]}.
It also writes torch's own f32->bf16 and f32->f16 roundings of 'dense.weight'
(expected/dense.weight.as_bf16.bin, .as_f16.bin) so the C++ converter's
rounding is checked bit-exactly against torch.
"""
import json
import os
import subprocess
import sys

import torch

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "tools"))
import convert_torch  # noqa: E402

out = sys.argv[1]
os.makedirs(os.path.join(out, "expected"), exist_ok=True)
g = torch.Generator().manual_seed(1234)
dense = torch.randn(33, 17, generator=g) * 3.0
dense[0, :4] = torch.tensor([float("inf"), float("-inf"), 1e-40, 65520.0])  # Inf, subnormal, f16 overflow
sd = {
    "dense.weight": dense,
    "dense.bias": torch.randn(33, generator=g),
    "conv.weight": torch.randn(8, 3, 3, 3, generator=g).to(torch.bfloat16),
    "emb.weight": torch.randn(10, 4, generator=g).to(torch.float16),
    "scale": torch.tensor(0.125, dtype=torch.float64),
    "ids": torch.arange(-5, 7, dtype=torch.int64),
    "i32": torch.randint(-2**31, 2**31 - 1, (4, 2), generator=g, dtype=torch.int32),
    "i16": torch.randint(-2**15, 2**15 - 1, (3,), generator=g, dtype=torch.int16),
    "i8": torch.randint(-128, 127, (5,), generator=g, dtype=torch.int8),
    "u8": torch.randint(0, 255, (2, 3), generator=g, dtype=torch.uint8),
    "mask": torch.rand(7, generator=g) > 0.5,
    "empty": torch.zeros(0, 4),
    "transposed": torch.randn(4, 6, generator=g).t(),  # non-contiguous in torch
}
torch.save({"state_dict": sd, "global_step": 42}, os.path.join(out, "model.ckpt"))
rc = subprocess.call([sys.executable, os.path.join(here, "..", "..", "tools", "convert_torch.py"),
                      os.path.join(out, "model.ckpt"), os.path.join(out, "model.safetensors")])
if rc != 0:
    sys.exit(rc)
manifest = {}
for name, t in sd.items():
    manifest[name] = [convert_torch.DTYPES[t.dtype], list(t.shape)]
    with open(os.path.join(out, "expected", name + ".bin"), "wb") as f:
        f.write(convert_torch.tensor_bytes(t))
for target, tag in ((torch.bfloat16, "bf16"), (torch.float16, "f16")):
    with open(os.path.join(out, "expected", "dense.weight.as_" + tag + ".bin"), "wb") as f:
        f.write(convert_torch.tensor_bytes(dense.to(target)))
with open(os.path.join(out, "expected", "conv.weight.as_f32_from_bf16.bin"), "wb") as f:
    f.write(convert_torch.tensor_bytes(sd["conv.weight"].to(torch.float32)))
with open(os.path.join(out, "manifest.json"), "w") as f:
    json.dump(manifest, f)
print("ok", len(sd))
