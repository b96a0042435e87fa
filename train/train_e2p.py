"""Trains E2P V16 (e2p_torch.py) on simulated E2PD recordings (`polfuse simulate --out x.h5`) and writes
the weights as safetensors with the upstream key names, which polfuse loads directly.

Recipe: the paper's (e2p.md section 8) cut down for a CPU: between-frames windows, random 112x112 crops
at even offsets (ground truth at half offset and size), Gaussian voxel noise of std 0.1 except on the
first step, state reset at each sequence start, Adam (lr 1e-3, amsgrad). The loss has no LPIPS (its
pretrained backbone is not available): MSE(i) + 50 MSE(a) + 50 MSE(d) + (1 - SSIM(a)) + (1 - SSIM(d)),
averaged over the steps of a sequence.

    python3 train/train_e2p.py OUT.safetensors DATA.h5 [DATA.h5 ...] [--minutes M] [--seq L] [--batch B]
        [--init WEIGHTS.safetensors] [--seed N]
"""
import argparse
import json
import math
import os
import struct
import sys
import time

import h5py
import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(__file__))
from e2p_torch import E2P  # noqa: E402

CROP = 112


def voxel(ev, bins, h, w):
    """The upstream voxel grid of one window (e2p.md section 5): f32 times, bilinear in time, p = +-1."""
    g = np.zeros((bins, h, w), np.float32)
    if len(ev) < 3:
        return g
    ts = (ev[:, 0] - ev[0, 0]).astype(np.float32)
    dt = ts[-1] - ts[0]
    if dt == 0:
        return g
    tn = (ts - ts[0]) / dt * np.float32(bins - 1)
    p = ev[:, 3].astype(np.float32) * 2 - 1
    x, y = ev[:, 1].astype(np.int64), ev[:, 2].astype(np.int64)
    for b in range(bins):
        wgt = np.maximum(0.0, 1.0 - np.abs(tn - b)).astype(np.float32)
        np.add.at(g[b], (y, x), p * wgt)
    return g


def load(path):
    """Voxel grids between frames and the uint8 truth of the frame that closes each window."""
    with h5py.File(path, "r") as f:
        ev = f["events"][:]
        idx = f["frame_idx"][:]
        w, h = (int(v) for v in f.attrs["sensor_resolution"])
        gt = [f[k][:].astype(np.float32) / 255.0 for k in ("intensity", "aolp", "dolp")]
    xs = [voxel(ev[idx[k - 1]:idx[k]], 5, h, w) for k in range(1, len(idx))]
    return np.stack(xs), np.stack([g[1:] for g in gt], 1)


def ssim(a, b):
    """SSIM with an 11-tap Gaussian window (sigma 1.5), data range 1, on N x 1 x H x W."""
    g = torch.exp(-((torch.arange(11) - 5.0) ** 2) / (2 * 1.5**2))
    g = (g / g.sum()).to(a)
    win = (g[:, None] * g[None, :])[None, None]
    mu_a, mu_b = F.conv2d(a, win), F.conv2d(b, win)
    saa = F.conv2d(a * a, win) - mu_a**2
    sbb = F.conv2d(b * b, win) - mu_b**2
    sab = F.conv2d(a * b, win) - mu_a * mu_b
    c1, c2 = 0.01**2, 0.03**2
    return (((2 * mu_a * mu_b + c1) * (2 * sab + c2)) / ((mu_a**2 + mu_b**2 + c1) * (saa + sbb + c2))).mean()


def save_safetensors(path, sd):
    header, blobs, off = {}, [], 0
    for k, v in sd.items():
        b = v.detach().cpu().float().contiguous().numpy().astype("<f4").tobytes()
        header[k] = {"dtype": "F32", "shape": list(v.shape), "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    header["__metadata__"] = {"format": "pt", "source": "polfuse train/train_e2p.py"}
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("data", nargs="+")
    ap.add_argument("--minutes", type=float, default=15.0)
    ap.add_argument("--seq", type=int, default=8)
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init", help="start from these weights (safetensors) instead of PyTorch's initialisation")
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    rng = np.random.default_rng(a.seed)
    sets = [load(p) for p in a.data]
    for p, (x, y) in zip(a.data, sets):
        print(f"{p}: {len(x)} windows, {x.shape[2]}x{x.shape[3]}", flush=True)
    net = E2P()
    if a.init:
        from e2p_torch import load_safetensors
        net.load_state_dict(load_safetensors(a.init), strict=True)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, amsgrad=True)
    t0, it, avg = time.time(), 0, None
    while time.time() - t0 < a.minutes * 60:
        xb, yb = [], []
        for _ in range(a.batch):
            x, y = sets[rng.integers(len(sets))]
            s = rng.integers(0, len(x) - a.seq + 1)
            oy = 2 * rng.integers(0, (x.shape[2] - CROP) // 2 + 1)
            ox = 2 * rng.integers(0, (x.shape[3] - CROP) // 2 + 1)
            xb.append(x[s:s + a.seq, :, oy:oy + CROP, ox:ox + CROP])
            yb.append(y[s:s + a.seq, :, oy // 2:oy // 2 + CROP // 2, ox // 2:ox // 2 + CROP // 2])
        xb = torch.from_numpy(np.stack(xb, 1))  # L x B x 5 x H x W
        yb = torch.from_numpy(np.stack(yb, 1))  # L x B x 3 x H/2 x W/2
        net.reset()
        loss = 0.0
        for k in range(a.seq):
            x = xb[k]
            if k > 0:
                x = x + 0.1 * torch.randn_like(x)
            out = net(x)
            gi, ga, gd = yb[k][:, 0:1], yb[k][:, 1:2], yb[k][:, 2:3]
            loss = loss + F.mse_loss(out["i"], gi) + 50 * F.mse_loss(out["a"], ga) + 50 * F.mse_loss(out["d"], gd)
            loss = loss + (1 - ssim(out["a"], ga)) + (1 - ssim(out["d"], gd))
        loss = loss / a.seq
        opt.zero_grad()
        loss.backward()
        opt.step()
        it += 1
        avg = loss.item() if avg is None else 0.95 * avg + 0.05 * loss.item()
        if it % 20 == 0:
            print(f"iter {it} ({time.time() - t0:.0f} s): loss {avg:.4f}", flush=True)
            save_safetensors(a.out, net.state_dict())
    save_safetensors(a.out, net.state_dict())
    print(f"done: {it} iterations in {time.time() - t0:.0f} s, loss {avg:.4f}; wrote {a.out}")


if __name__ == "__main__":
    main()
