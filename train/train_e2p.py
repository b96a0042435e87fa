"""Trains E2P V16 (e2p_torch.py) on simulated PDAVIS data and writes the weights as safetensors with the
upstream key names, which polfuse loads directly. A run can last for days: it checkpoints everything
(model, optimiser, schedule, random states, the data pool) and resumes bit for bit with --resume.

Data: a pool of simulated shards (E2PD .h5 with truth at the frame times), made on the fly with
`polfuse simulate` and replaced one at a time, so that the stream of shards never repeats. Shard k is
fully determined by k: three in four are `random` (procedural scene, camera, light and sensor drawn
from the seed, crates/sim/src/random.rs), one in eight `random-image:` over carps or fruits (never
camera or polarizer, which are kept for unseen-content evaluation), one in eight a named preset. Seeds
are 1000 + k: the validation suite uses seeds below 100.

Recipe: the paper's (e2p.md section 8), cut down for a CPU: between-frames windows, random 112x112
crops at even offsets (truth at half offset and size), Gaussian voxel noise of std 0.1 except on the
first step, hot pixels (up to 0.1 % of the pixels, N(0, 0.1^2) in every bin for the sequence), state
reset at each sequence start, Adam (amsgrad) with a linear warm-up and a cosine decay from --lr to
--lr/30 over --total-iters. Loss without LPIPS (its pretrained backbone is not available here):
MSE(i) + 50 MSE(a) + 50 MSE(d) + (1 - SSIM(a)) + (1 - SSIM(d)), averaged over the steps.

    nice -n 19 python3 train/train_e2p.py --run train/run --out data/e2p_v16_sim.safetensors \
        --polfuse target/release/polfuse --fixtures ../shared/fixtures [--resume] [--minutes M]
    python3 train/train_e2p.py --device cuda ...   # mixed precision on a GPU; checkpoints move freely

The run folder holds `checkpoint.pt` (the one current checkpoint, written atomically every
--checkpoint-minutes), `log.csv` (the loss curve) and `shards/` (the current pool, regenerated on resume
if absent).
"""
import argparse
import csv
import io
import json
import math
import os
import struct
import subprocess
import sys
import time

import h5py
import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(__file__))
from e2p_torch import E2P  # noqa: E402

CROP = 112
PRESETS = ["static", "slow-pan", "fast-motion", "hdr", "polarized-objects", "mixed", "low-light"]
IMAGES = ["carps_IMX250MZR.png", "fruits_IMX250MZR.png"]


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
    """Voxel grids between frames and the [0, 1] truth of the frame that closes each window."""
    with h5py.File(path, "r") as f:
        ev = f["events"][:]
        idx = f["frame_idx"][:]
        w, h = (int(v) for v in f.attrs["sensor_resolution"])
        gt = [f[k][:].astype(np.float32) / 255.0 for k in ("intensity", "aolp", "dolp")]
    xs = [voxel(ev[idx[k - 1]:idx[k]], 5, h, w) for k in range(1, len(idx))]
    return np.stack(xs), np.stack([g[1:] for g in gt], 1)


def ssim(a, b):
    """SSIM with an 11-tap Gaussian window (sigma 1.5), data range 1, on N x 1 x H x W."""
    g = torch.exp(-((torch.arange(11, device=a.device) - 5.0) ** 2) / (2 * 1.5**2))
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


def shard_spec(k, fixtures):
    """The scene and seed of shard k (a pure function of k)."""
    seed = 1000 + k
    if k % 8 == 3 and fixtures:
        return f"random-image:{os.path.join(fixtures, 'polarization', IMAGES[(k // 8) % 2])}", seed
    if k % 8 == 7:
        return PRESETS[(k // 8) % len(PRESETS)], seed
    return "random", seed


def make_shard(a, k):
    path = os.path.join(a.run, "shards", f"shard-{k:06d}.h5")
    if not os.path.exists(path):
        scene, seed = shard_spec(k, a.fixtures)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = path + ".part.h5"
        cmd = [a.polfuse, "simulate", "--scene", scene, "--seed", str(seed), "--seconds", str(a.shard_seconds),
               "--out", tmp]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       env={**os.environ, "RAYON_NUM_THREADS": str(a.threads)})
        os.replace(tmp, path)
    return load(path)


def lr_at(a, it):
    warm = min(1.0, (it + 1) / 200)
    p = min(1.0, it / a.total_iters)
    return a.lr * warm * (1 / 30 + (1 - 1 / 30) * 0.5 * (1 + math.cos(math.pi * p)))


def batch(a, pool, rng):
    xb, yb, hot = [], [], []
    for _ in range(a.batch):
        x, y = pool[rng.integers(len(pool))][1]
        s = rng.integers(0, len(x) - a.seq + 1)
        oy = 2 * rng.integers(0, (x.shape[2] - CROP) // 2 + 1)
        ox = 2 * rng.integers(0, (x.shape[3] - CROP) // 2 + 1)
        xb.append(x[s:s + a.seq, :, oy:oy + CROP, ox:ox + CROP])
        yb.append(y[s:s + a.seq, :, oy // 2:oy // 2 + CROP // 2, ox // 2:ox // 2 + CROP // 2])
        # Hot pixels: up to 0.1 % of the crop, a constant value in every bin for the whole sequence.
        m = np.zeros((1, CROP, CROP), np.float32)
        n = rng.integers(0, int(0.001 * CROP * CROP) + 1)
        m[0, rng.integers(0, CROP, n), rng.integers(0, CROP, n)] = rng.normal(0, 0.1, n)
        hot.append(m)
    return (torch.from_numpy(np.stack(xb, 1)), torch.from_numpy(np.stack(yb, 1)),
            torch.from_numpy(np.stack(hot, 0)))


def state(a, net, opt, it, k_next, pool, rng, log):
    return {"model": net.state_dict(), "opt": opt.state_dict(), "it": it, "next_shard": k_next,
            "pool": [k for k, _ in pool], "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "args": {k: getattr(a, k) for k in ("seq", "batch", "lr", "total_iters", "pool", "refresh_every",
                                                  "shard_seconds")},
            "log": log}


def save_checkpoint(path, st):
    buf = io.BytesIO()
    torch.save(st, buf)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(buf.getvalue())
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", required=True, help="run folder: checkpoint.pt, log.csv, shards/")
    ap.add_argument("--out", help="also write the weights here (safetensors) at each checkpoint")
    ap.add_argument("--polfuse", default="target/release/polfuse")
    ap.add_argument("--fixtures", default="../shared/fixtures")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--init", help="start from these weights (safetensors) instead of PyTorch's initialisation")
    ap.add_argument("--minutes", type=float, default=1e9, help="stop after this long (a checkpoint is written)")
    ap.add_argument("--checkpoint-minutes", type=float, default=5.0)
    ap.add_argument("--seq", type=int, default=8)
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--total-iters", type=int, default=None,
                    help="length of the cosine schedule (default 100000); given with --resume, it replaces the "
                         "run's own, so that a long run's learning rate can be brought down within reach")
    ap.add_argument("--pool", type=int, default=12, help="shards held in memory")
    ap.add_argument("--refresh-every", type=int, default=100, help="iterations between shard replacements")
    ap.add_argument("--shard-seconds", type=float, default=2.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--max-iters", type=int, default=None, help="stop after this many iterations (smoke tests)")
    a = ap.parse_args()
    if a.total_iters is None and not (a.resume and os.path.exists(os.path.join(a.run, "checkpoint.pt"))):
        a.total_iters = 100_000
    torch.set_num_threads(a.threads)
    torch.use_deterministic_algorithms(a.device == "cpu")
    dev = torch.device(a.device)
    os.makedirs(a.run, exist_ok=True)
    ck = os.path.join(a.run, "checkpoint.pt")
    torch.manual_seed(a.seed)  # before the network is built: its initialisation draws from it
    net = E2P().to(dev)
    opt = torch.optim.Adam(net.parameters(), lr=a.lr, amsgrad=True)
    if a.resume and os.path.exists(ck):
        st = torch.load(ck, map_location="cpu", weights_only=False)
        override = a.total_iters
        for k, v in st["args"].items():
            setattr(a, k, v)  # a run keeps the recipe it started with, but for an explicit new schedule length
        if override is not None and override != a.total_iters:
            print(f"schedule length {a.total_iters} -> {override} at iteration {st['it']}", flush=True)
            a.total_iters = override
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        for s in opt.state.values():
            for k, v in s.items():
                if torch.is_tensor(v) and k != "step":
                    s[k] = v.to(dev)
        it, k_next, log = st["it"], st["next_shard"], st["log"]
        rng = np.random.default_rng()
        rng.bit_generator.state = st["rng"]
        torch.set_rng_state(st["torch_rng"])
        pool = [(k, make_shard(a, k)) for k in st["pool"]]
        print(f"resumed at iteration {it} from {ck}", flush=True)
    else:
        rng = np.random.default_rng(a.seed)
        if a.init:
            from e2p_torch import load_safetensors
            net.load_state_dict(load_safetensors(a.init), strict=True)
        it, k_next, log = 0, a.pool, []
        pool = [(k, make_shard(a, k)) for k in range(a.pool)]
    amp = dev.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=amp)
    t0 = last_ck = time.time()
    avg = None
    while time.time() - t0 < a.minutes * 60 and it < a.total_iters and (a.max_iters is None or it < a.max_iters):
        for g in opt.param_groups:
            g["lr"] = lr_at(a, it)
        xb, yb, hot = batch(a, pool, rng)
        xb, yb, hot = xb.to(dev), yb.to(dev), hot.to(dev)
        net.reset()
        loss = 0.0
        with torch.autocast(dev.type, enabled=amp):
            for k in range(a.seq):
                x = xb[k] + hot
                if k > 0:
                    x = x + 0.1 * torch.randn(x.shape, generator=None).to(dev)
                out = net(x)
                gi, ga, gd = yb[k][:, 0:1], yb[k][:, 1:2], yb[k][:, 2:3]
                oi, oa, od = (out[c].float() for c in "iad")
                loss = loss + F.mse_loss(oi, gi) + 50 * F.mse_loss(oa, ga) + 50 * F.mse_loss(od, gd)
                loss = loss + (1 - ssim(oa, ga)) + (1 - ssim(od, gd))
        loss = loss / a.seq
        opt.zero_grad()
        scaler.scale(loss).backward()
        scaler.step(opt)
        scaler.update()
        it += 1
        avg = loss.item() if avg is None else 0.95 * avg + 0.05 * loss.item()
        if it % 20 == 0:
            log.append([it, round(loss.item(), 5), round(avg, 5), lr_at(a, it)])
            print(f"iter {it}: loss {avg:.4f} lr {lr_at(a, it):.2e} ({time.time() - t0:.0f} s)", flush=True)
        if it % a.refresh_every == 0:
            pool = pool[1:] + [(k_next, make_shard(a, k_next))]
            old = os.path.join(a.run, "shards")
            keep = {f"shard-{k:06d}.h5" for k, _ in pool}
            for f in os.listdir(old):
                if f not in keep:
                    os.remove(os.path.join(old, f))
            k_next += 1
        if time.time() - last_ck > a.checkpoint_minutes * 60:
            save_checkpoint(ck, state(a, net, opt, it, k_next, pool, rng, log))
            write_log(a, log, net)
            last_ck = time.time()
    save_checkpoint(ck, state(a, net, opt, it, k_next, pool, rng, log))
    write_log(a, log, net)
    print(f"stopped at iteration {it}; loss {avg}; checkpoint {ck}", flush=True)


def write_log(a, log, net):
    tmp = os.path.join(a.run, "log.csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "loss", "loss_ema", "lr"])
        w.writerows(log)
    os.replace(tmp, os.path.join(a.run, "log.csv"))
    if a.out:
        save_safetensors(a.out, net.state_dict())


if __name__ == "__main__":
    main()
