"""E2P V16 in PyTorch, written from the architecture description (shared docs, e2p.md section 2), with
the upstream state_dict key names, so that the same weights load into it and into polfuse's engine.
It serves as the CPU peer of the Rust engine in bench_e2p.py and later for training the shipped weights.
Weights are read from a safetensors file written by `polfuse convert-weights` (no extra dependency)."""
import json
import struct

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


def load_safetensors(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        body = f.read()
    out = {}
    for name, v in header.items():
        if name == "__metadata__":
            continue
        a, b = v["data_offsets"]
        out[name] = torch.from_numpy(np.frombuffer(body[a:b], dtype="<f4").reshape(v["shape"]).copy())
    return out


class RPPP(nn.Module):
    """Five macro-pixel receptive-field patterns, concatenated [p0, p1, p2, p3, p4], then 1x1."""

    PADS = [(1, 0, 1, 0), (0, 1, 1, 0), (1, 0, 0, 1), (0, 1, 0, 1)]

    def __init__(self, bins=5, c=32):
        super().__init__()
        self.pattern0 = nn.Sequential(nn.Conv2d(bins, 8, 2, 2, 0))
        for i, p in enumerate(self.PADS, start=1):
            setattr(self, f"pattern{i}", nn.Sequential(nn.Conv2d(bins, 8, 3, 2, 0)))
        self.conv = nn.Sequential(nn.Conv2d(40, c, 1))

    def forward(self, x):
        ps = [F.relu(self.pattern0[0](x))]
        for i, p in enumerate(self.PADS, start=1):
            ps.append(F.relu(getattr(self, f"pattern{i}")[0](F.pad(x, p))))
        return F.relu(self.conv[0](torch.cat(ps, 1)))


class ConvGRU(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.update_gate = nn.Conv2d(2 * c, c, 3, padding=1)
        self.reset_gate = nn.Conv2d(2 * c, c, 3, padding=1)
        self.out_gate = nn.Conv2d(2 * c, c, 3, padding=1)

    def forward(self, x, h):
        if h is None:
            h = torch.zeros_like(x)
        s = torch.cat([x, h], 1)
        z = torch.sigmoid(self.update_gate(s))
        r = torch.sigmoid(self.reset_gate(s))
        n = torch.tanh(self.out_gate(torch.cat([x, h * r], 1)))
        return h * (1 - z) + n * z


class ResidualBlock(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.conv1 = nn.Conv2d(c, c, 3, padding=1)
        self.conv2 = nn.Conv2d(c, c, 3, padding=1)

    def forward(self, x):
        return F.relu(self.conv2(F.relu(self.conv1(x))) + x)


class FusionWeight(nn.Module):
    def __init__(self, c=32):
        super().__init__()
        self.conv1 = nn.Sequential(nn.Conv2d(3 * c, c, 1))
        self.conv2 = nn.Sequential(nn.Conv2d(c, c, 4, 2, 1))
        self.conv3 = nn.Sequential(nn.Conv2d(c, c, 3, padding=1))
        self.conv4 = nn.Conv2d(c, 3 * c, 1)

    def forward(self, x):
        c1 = F.relu(self.conv1[0](x))
        c2 = F.relu(self.conv2[0](c1))
        c3 = F.relu(self.conv3[0](F.max_pool2d(c2, 4, 4)))
        up = F.interpolate(c3, size=c1.shape[-2:], mode="bilinear", align_corners=True)
        return torch.sigmoid(self.conv4(c1 + up))


class E2P(nn.Module):
    def __init__(self, c=32, bins=5):
        super().__init__()
        for b in "iad":
            setattr(self, f"head_{b}", RPPP(bins, c))
            setattr(self, f"G1_{b}", ConvGRU(c))
            setattr(self, f"G2_{b}", ConvGRU(c))
            setattr(self, f"R1_{b}", ResidualBlock(c))
            setattr(self, f"R2_{b}", ResidualBlock(c))
            setattr(self, f"pred_{b}", nn.Conv2d(c, 1, 3, padding=1))
        self.fusion_weight1 = FusionWeight(c)
        self.fusion_weight2 = FusionWeight(c)
        self.c = c
        self.reset()

    def reset(self):
        self.state = {b: [None, None] for b in "iad"}

    def forward(self, x):
        f = []
        for b in "iad":
            g1 = getattr(self, f"G1_{b}")(getattr(self, f"head_{b}")(x), self.state[b][0])
            self.state[b][0] = g1
            f.append(getattr(self, f"R1_{b}")(g1))
        X = torch.cat(f, 1)
        X = X * self.fusion_weight1(X)
        f = []
        for k, b in enumerate("iad"):
            g2 = getattr(self, f"G2_{b}")(X[:, k * self.c:(k + 1) * self.c], self.state[b][1])
            self.state[b][1] = g2
            f.append(getattr(self, f"R2_{b}")(g2))
        X = torch.cat(f, 1)
        X = X * self.fusion_weight2(X)
        return {b: getattr(self, f"pred_{b}")(X[:, k * self.c:(k + 1) * self.c]) for k, b in enumerate("iad")}
