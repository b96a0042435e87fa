"""Writes an E2PD file the way upstream E2P's train/my_merge_h5.py makes one, and what upstream's
training loader and V16 make of it, so that polfuse can be checked against both without PyTorch:

- e2pd_upstream.h5: /events u32 N x 4 [t, x, y, p] with y flipped as H - 1 - y (my_merge_h5 flips the
  rows of the recording's text export, 259 - y on a DAVIS346; this sensor is 70 x 52 to keep the
  file small), runs of 40 events stamped exactly at each frame's time, /frame u8 raw mosaic,
  /frame_ts u32, /frame_idx u64 from the classic binary search (an exact match returns at once, so
  the index may land anywhere inside a run), truth /intensity, /aolp, /dolp from the frames with
  upstream's mosaic (90 deg at (0, 0), 45 at (0, 1), 135 at (1, 0), 0 at (1, 1)) and truncation, all
  chunked as h5py's chunks=True does, the root attribute sensor_resolution = (W, H) and no `source`.
- e2pd_upstream_v16_{intensity,aolp,dolp}.npy: V16's raw outputs (F - 1) x h x w with the shipped
  weights (data/e2p_v16_sim.safetensors) on the windows upstream's loader makes: item k holds the
  events [frame_idx[k - 1], frame_idx[k]) (0 before the first), one sequence, state carried; there are
  F - 1 items because the loader's length is the frame count minus one. The voxel grid is upstream's
  events_to_voxel_torch (train/train_e2p.py `voxel`); the network is train/e2p_torch.py, which matches
  upstream's outputs on the parity fixtures to 2e-5 (train/bench_e2p.py checks it).

    python3 tests/data/e2pd_upstream_fixture.py   # from the repository root; needs h5py and torch

tests/e2pd_upstream.rs reads them.
"""
import math
import os
import sys

import h5py
import numpy as np
import torch

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.join(here, "..", "..")
sys.path.insert(0, os.path.join(root, "train"))
from e2p_torch import E2P, load_safetensors  # noqa: E402
from train_e2p import voxel  # noqa: E402


def binary_search(ts, x):
    """The textbook search: returns at the first probe equal to x, else the insertion point."""
    lo, hi = 0, len(ts) - 1
    while lo <= hi:
        mid = lo + (hi - lo) // 2
        if ts[mid] == x:
            return mid
        if ts[mid] < x:
            lo = mid + 1
        else:
            hi = mid - 1
    return lo


rng = np.random.default_rng(23)
W, H = 70, 52
frame_ts = np.array([10_000, 40_000, 70_000, 100_000, 130_000], dtype=np.uint32)
spread = rng.integers(0, 150_000, size=6000)
t = np.sort(np.concatenate([spread, np.repeat(frame_ts, 40)])).astype(np.uint32)
n = len(t)
# A moving edge for structure, plus uniform noise: x from a drifting boundary, y anywhere.
edge = (10 + t.astype(np.float64) / 150_000 * 45).astype(np.int64)
x = np.where(rng.random(n) < 0.7, np.clip(edge + rng.integers(-2, 3, n), 0, W - 1), rng.integers(0, W, n))
y_raw = rng.integers(0, H, n)
p = (rng.random(n) < 0.6).astype(np.int64)
events = np.stack([t, x, H - 1 - y_raw, p], axis=1).astype(np.uint32)
frame_idx = np.array([binary_search(t, ts) for ts in frame_ts], dtype=np.uint64)
left = np.searchsorted(t, frame_ts, side="left")
assert (frame_idx >= left).all() and (frame_idx <= left + 40).all()

frames = np.clip(rng.normal(120, 40, size=(len(frame_ts), H, W)), 0, 255).astype(np.uint8)
i90 = frames[:, 0::2, 0::2].astype(float)
i45 = frames[:, 0::2, 1::2].astype(float)
i135 = frames[:, 1::2, 0::2].astype(float)
i0 = frames[:, 1::2, 1::2].astype(float)
s0, s1, s2 = i0 + i90, i0 - i90, i45 - i135
intensity = (s0 / 2).astype(np.uint8)
aolp = ((0.5 * np.arctan2(s2, s1) + 0.5 * math.pi) * (255 / math.pi)).astype(np.uint8)
dolp = np.divide(np.hypot(s1, s2), s0, out=np.zeros_like(s0), where=s0 != 0)
dolp = (dolp.clip(0.0, 1.0) * 255).astype(np.uint8)

with h5py.File(os.path.join(here, "e2pd_upstream.h5"), "w") as f:
    for name, data in [("events", events), ("frame", frames), ("frame_idx", frame_idx),
                       ("frame_ts", frame_ts), ("intensity", intensity), ("aolp", aolp),
                       ("dolp", dolp)]:
        f.create_dataset(name, data=data, chunks=True)
    f.attrs["sensor_resolution"] = (W, H)

torch.set_num_threads(1)
net = E2P()
net.load_state_dict(load_safetensors(os.path.join(root, "data", "e2p_v16_sim.safetensors")), strict=True)
net.eval()
outs = {b: [] for b in "iad"}
with torch.no_grad():
    start = 0
    for k in range(len(frame_ts) - 1):
        end = int(frame_idx[k])
        o = net(torch.from_numpy(voxel(events[start:end].astype(np.int64), 5, H, W))[None])
        for b in "iad":
            outs[b].append(o[b][0, 0].numpy())
        start = end
for b, name in zip("iad", ["intensity", "aolp", "dolp"]):
    np.save(os.path.join(here, f"e2pd_upstream_v16_{name}.npy"), np.stack(outs[b]).astype("<f4"))
print("frame_idx", frame_idx.tolist(), "left", left.tolist(), "events", n)
