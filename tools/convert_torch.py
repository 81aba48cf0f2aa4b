#!/usr/bin/python3
"""Convert a PyTorch checkpoint (.pt/.bin/.ckpt state_dict) to safetensors or .grw.

Usage: /usr/bin/python3 tools/convert_torch.py IN.pt OUT.safetensors
       /usr/bin/python3 tools/convert_torch.py IN.ckpt OUT.grw [--grasprt BIN] [convert flags...]

The checkpoint is read with torch.load(map_location='cpu', weights_only=True),
so no pickled code runs (torch 1.13's restricted unpickler; note
CVE-2025-32434 affects weights_only before torch 2.6: only convert files you
trust enough to load). A nested {'state_dict': {...}} (Lightning / LDM .ckpt)
is unwrapped; non-tensor entries (epoch, global_step) are skipped and listed.

safetensors is written here directly (Debian's torch 1.13 has no safetensors
package): 8-byte little-endian header length, JSON header padded with spaces
to a multiple of 8, then the tensors' bytes in name order, C-contiguous,
little-endian. For OUT.grw a temporary safetensors file is converted with
`grasprt convert` (found via --grasprt, $GRASPRT_BIN, or build/release/bin);
extra arguments (--dtype, --map, --config) are passed on.
"""
import json
import os
import struct
import subprocess
import sys
import tempfile

import torch

DTYPES = {
    torch.float32: "F32", torch.float16: "F16", torch.bfloat16: "BF16", torch.float64: "F64",
    torch.int8: "I8", torch.int16: "I16", torch.int32: "I32", torch.int64: "I64",
    torch.uint8: "U8", torch.bool: "BOOL",
}


def load_state_dict(path):
    obj = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(obj, dict) and isinstance(obj.get("state_dict"), dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict):
        raise SystemExit(f"{path}: expected a dict of tensors, got {type(obj).__name__}")
    tensors, skipped = {}, []
    for k, v in obj.items():
        if isinstance(v, torch.Tensor):
            tensors[str(k)] = v
        else:
            skipped.append(str(k))
    if skipped:
        print(f"skipped non-tensor entries: {', '.join(sorted(skipped))}", file=sys.stderr)
    return tensors


def tensor_bytes(t):
    if t.dtype not in DTYPES:
        raise SystemExit(f"unsupported dtype {t.dtype}")
    t = t.detach().contiguous()
    if t.dtype == torch.bool:
        t = t.to(torch.uint8)
    # Reinterpret as bytes without any value conversion (bit-exact bf16/f16).
    return t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""


def write_safetensors(tensors, path, metadata=None):
    header, blobs, offset = {}, [], 0
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    for name in sorted(tensors):
        t = tensors[name]
        b = tensor_bytes(t)
        header[name] = {"dtype": DTYPES[t.dtype], "shape": list(t.shape),
                        "data_offsets": [offset, offset + len(b)]}
        blobs.append(b)
        offset += len(b)
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * ((8 - len(text) % 8) % 8)
    tmp = path + ".tmp.%d" % os.getpid()
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for b in blobs:
            f.write(b)
    os.replace(tmp, path)


def find_grasprt(args):
    if "--grasprt" in args:
        i = args.index("--grasprt")
        return args[i + 1], args[:i] + args[i + 2:]
    if os.environ.get("GRASPRT_BIN"):
        return os.environ["GRASPRT_BIN"], args
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.join(here, "..", "build", "release", "bin", "grasprt"), args


def main(argv):
    if len(argv) < 3:
        raise SystemExit(__doc__)
    src, dst, rest = argv[1], argv[2], argv[3:]
    tensors = load_state_dict(src)
    meta = {"source": os.path.basename(src)}
    if dst.endswith(".safetensors"):
        write_safetensors(tensors, dst, meta)
        print(f"wrote {dst}: {len(tensors)} tensors")
        return 0
    if not dst.endswith(".grw"):
        raise SystemExit("OUT must end in .safetensors or .grw")
    binary, rest = find_grasprt(rest)
    with tempfile.TemporaryDirectory() as d:
        tmp = os.path.join(d, "in.safetensors")
        write_safetensors(tensors, tmp, meta)
        return subprocess.call([binary, "convert", tmp, "-o", dst] + rest)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
