"""Writes the checkpoint loaders' fuzz seed corpus (fuzz/corpus/checkpoint/): small state dicts in
the three formats polfuse reads, made by PyTorch itself (a torch zip and a legacy pickle checkpoint)
and by hand (safetensors, as the format's spec lays it out).

    python3 fuzz/make_checkpoint_corpus.py
"""
import json
import os
import struct
from collections import OrderedDict

import torch

out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus", "checkpoint")
os.makedirs(out, exist_ok=True)
g = torch.Generator().manual_seed(0)
sd = OrderedDict(
    [
        ("conv.weight", torch.randn(4, 2, 3, 3, generator=g)),
        ("conv.bias", torch.randn(4, generator=g)),
        ("head.weight", torch.randn(3, 4, generator=g).half()),
    ]
)
torch.save(sd, os.path.join(out, "zip.pth"))
torch.save({"state_dict": sd, "epoch": 3}, os.path.join(out, "legacy.pth"), _use_new_zipfile_serialization=False)

header, blobs, offset = {}, [], 0
for name, t in sd.items():
    t = t.float().contiguous()
    data = t.numpy().tobytes()
    header[name] = {"dtype": "F32", "shape": list(t.shape), "data_offsets": [offset, offset + len(data)]}
    blobs.append(data)
    offset += len(data)
h = json.dumps(header, separators=(",", ":")).encode()
h += b" " * (-len(h) % 8)
with open(os.path.join(out, "seed.safetensors"), "wb") as f:
    f.write(struct.pack("<Q", len(h)) + h + b"".join(blobs))
for name in sorted(os.listdir(out)):
    print(name, os.path.getsize(os.path.join(out, name)))
