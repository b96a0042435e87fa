"""Writes two small E2PD files as upstream's my_merge_h5.py lays them out (/events u32 N x 4, /frame u8,
/frame_ts, /frame_idx u64 from a binary search, chunked datasets), with a run of 40 events stamped
exactly at each frame's time, as DAVIS recordings have:

- e2pd_frame_idx.h5: /frame_idx lands inside those runs (13, 27, 0 and 40 events into them), as a
  binary search over equal timestamps may; upstream's windows are these indices, and polfuse's must be.
- e2pd_frame_idx_bad.h5: the same with frame 2's index moved 300 events past its time, which no
  reader can follow; polfuse falls back to the timestamps there.

    python3 tests/data/e2pd_frame_idx_fixture.py   # from the repository root

crates/io/tests/hdf5_fixtures.rs reads them.
"""
import os

import h5py
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
rng = np.random.default_rng(11)
W, H = 32, 24
ts = np.array([10_000, 40_000, 70_000, 100_000], dtype=np.uint64)
spread = np.sort(rng.integers(0, 120_000, size=4000))
runs = np.repeat(ts, 40)
t = np.sort(np.concatenate([spread, runs])).astype(np.uint32)
n = len(t)
events = np.stack([t, rng.integers(0, W, n), rng.integers(0, H, n), rng.integers(0, 2, n)], axis=1).astype(np.uint32)
left = np.searchsorted(t, ts, side="left").astype(np.uint64)
idx = left + np.array([13, 27, 0, 40], dtype=np.uint64)
frames = rng.integers(0, 256, size=(len(ts), H, W)).astype(np.uint8)


def write(name, frame_idx):
    with h5py.File(os.path.join(here, name), "w") as f:
        f.attrs["sensor_resolution"] = np.array([W, H], dtype=np.int64)
        f.create_dataset("events", data=events, chunks=(1024, 4))
        f.create_dataset("frame", data=frames, chunks=(1, H, W))
        f.create_dataset("frame_ts", data=ts.astype(np.uint32))
        f.create_dataset("frame_idx", data=frame_idx)


write("e2pd_frame_idx.h5", idx)
bad = idx.copy()
bad[2] += 300
write("e2pd_frame_idx_bad.h5", bad)
print("frame_idx", idx.tolist(), "bad", bad.tolist(), "events", n)
