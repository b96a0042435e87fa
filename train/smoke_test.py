"""Smoke test of the trainer and the engine together, run at every weight update (data/README.md records
its output):

1. trains a few iterations on small crops of a short simulated shard from a fixed seed and checks that
   the loss falls;
2. checks that a run interrupted and resumed from its checkpoint gives the same weights, bit for bit,
   as an uninterrupted one;
3. checks that polfuse's engine (`polfuse reconstruct`) reproduces the PyTorch model on that checkpoint
   within 2e-5 on every output.

    python3 train/smoke_test.py [--polfuse target/release/polfuse]
"""
import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile

import h5py
import numpy as np
import torch

sys.path.insert(0, os.path.dirname(__file__))
from e2p_torch import E2P, load_safetensors  # noqa: E402
from train_e2p import voxel  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


def train(polfuse, run, iters, resume=False):
    cmd = [sys.executable, os.path.join(HERE, "train_e2p.py"), "--run", run, "--polfuse", polfuse,
           "--out", os.path.join(run, "w.safetensors"), "--pool", "1", "--shard-seconds", "0.6",
           "--refresh-every", "1000", "--seq", "4", "--batch", "2", "--max-iters", str(iters), "--lr", "3e-3",
           "--total-iters", "1000", "--seed", "3"]
    if resume:
        cmd.append("--resume")
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--polfuse", default="target/release/polfuse")
    a = ap.parse_args()
    polfuse = os.path.abspath(a.polfuse)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as d:
        # 1. The loss falls.
        full = os.path.join(d, "full")
        train(polfuse, full, 40)
        with open(os.path.join(full, "log.csv")) as f:
            rows = list(csv.DictReader(f))
        first, last = float(rows[0]["loss"]), float(rows[-1]["loss_ema"])
        print(f"loss: iteration {rows[0]['iteration']} {first:.3f}, iteration {rows[-1]['iteration']} "
              f"(moving average) {last:.3f}")
        assert last < 0.8 * first, "the loss must fall"
        # 2. Interrupted at 20 and resumed: the same weights as 40 in one go.
        part = os.path.join(d, "part")
        os.makedirs(part)
        shutil.copytree(os.path.join(full, "shards"), os.path.join(part, "shards"))
        train(polfuse, part, 20)
        train(polfuse, part, 40, resume=True)
        wa, wb = (load_safetensors(os.path.join(r, "w.safetensors")) for r in (full, part))
        diff = max(float((wa[k] - wb[k]).abs().max()) for k in wa)
        print(f"resume: max |difference| of the weights after 20 + 20 against 40 iterations: {diff:.1e}")
        assert diff == 0.0, "a resumed run must equal an uninterrupted one"
        # 3. The engine reproduces PyTorch on this checkpoint, window by window.
        shard = [f for f in os.listdir(os.path.join(full, "shards")) if f.endswith(".h5")][0]
        h5 = os.path.join(full, "shards", shard)
        out = os.path.join(d, "rec")
        weights = os.path.join(full, "w.safetensors")
        subprocess.run([polfuse, "reconstruct", h5, "-o", out, "--weights", weights, "--window", "between-frames"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        ri, ra, rd = (np.load(os.path.join(out, f"{q}.npy")) for q in ("intensity", "aolp", "dolp"))
        net = E2P()
        net.load_state_dict(load_safetensors(weights), strict=True)
        net.eval()
        # The engine's between-frames windows: the events before the first frame, then frame to frame.
        with h5py.File(h5, "r") as f:
            ev, idx = f["events"][:], f["frame_idx"][:]
            w, h = (int(v) for v in f.attrs["sensor_resolution"])
        bounds = [0] + list(idx)
        x = [voxel(ev[a:b], 5, h, w) for a, b in zip(bounds[:-1], bounds[1:])]
        worst = 0.0
        with torch.no_grad():
            for k in range(min(len(x), len(ri))):
                o = net(torch.from_numpy(x[k][None]))
                ti = np.maximum(o["i"][0, 0].numpy(), 0)  # the engine's readout clamps intensity at 0
                td = np.clip(o["d"][0, 0].numpy(), 0, 1)
                ta = np.pi * (o["a"][0, 0].numpy() - 0.5)
                da = np.abs((ra[k] - ta + np.pi / 2) % np.pi - np.pi / 2)
                worst = max(worst, float(np.abs(ri[k] - ti).max()), float(np.abs(rd[k] - td).max()),
                            float(da.max()) / np.pi)
        print(f"engine against PyTorch on the checkpoint, {min(len(x), len(ri))} windows: max |difference| "
              f"{worst:.1e} (AoLP in its [0, 1] encoding; tolerance 2e-5)")
        assert worst <= 2e-5, "the engine must reproduce the trainer's model"
    print("smoke test passed")


if __name__ == "__main__":
    main()
