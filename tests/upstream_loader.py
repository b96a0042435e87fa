"""Opens E2PD files the way upstream E2P's training loader (DynamicH5Dataset_v2e_p in
train/data_loader/dataset.py) does, and fails where it would fail:

- the root attribute `source`, when present, goes through `str.index` with only ValueError caught,
  so a bytes attribute (numpy.bytes_) is a TypeError there;
- `sensor_resolution` is read as (W, H) and reversed; `/events` N x 4 with t, x, y, p in columns 0..3
  (p in {0, 1}, x < W, y < H, t rising); `/frame` F x H x W; `/frame_ts` F; truth `/intensity`,
  `/aolp`, `/dolp` F x H/2 x W/2 as uint8 divided by 255;
- items are the frames minus one; item k holds the events [frame_idx[k - 1], frame_idx[k]) (0 before
  the first), which must lie within the events (the loader raises otherwise), and its truth is frame
  k's;
- with PyTorch: each item's voxel grid (5 bins, bilinear in time), a 112 x 112 crop at an even offset
  with the truth's matching 56 x 56 crop (upstream's RandomCrop), and one V16 step
  (train/e2p_torch.py, random weights) on it, whose outputs must be finite and 56 x 56.

    python3 tests/upstream_loader.py FILE.h5 [...]   # needs h5py and numpy; PyTorch is optional

Prints one line per file; exits 1 with the reason at the first failure. tests/e2pd_upstream.rs runs
it on files polfuse writes.
"""
import os
import sys

import h5py
import numpy as np

# The loader's table of data sources (utils/data.py) is `('rain')`, which Python reads as the str
# "rain": its `index` wants a str and raises TypeError for bytes, and ValueError (caught, giving -1)
# for a str that is not in it.
DATA_SOURCES = "rain"


def fail(path, why):
    print(f"{path}: {why}")
    sys.exit(1)


def data_source_index(source):
    try:
        return DATA_SOURCES.index(source)
    except ValueError:
        return -1


def check(path, torch_step):
    with h5py.File(path, "r") as f:
        source = f.attrs.get("source", "rain")
        try:
            data_source_index(source)
        except TypeError as e:
            fail(path, f"the source attribute ({type(source).__name__}) breaks the loader: {e}")
        if "sensor_resolution" not in f.attrs:
            fail(path, "no sensor_resolution attribute")
        h, w = (int(v) for v in tuple(f.attrs["sensor_resolution"])[::-1])
        for name in ["events", "frame", "frame_ts", "frame_idx"]:
            if name not in f:
                fail(path, f"no /{name}")
        ev = f["events"][:]
        if ev.ndim != 2 or ev.shape[1] != 4 or ev.shape[0] == 0:
            fail(path, f"/events has shape {ev.shape}, not N x 4")
        if not np.issubdtype(ev.dtype, np.integer):
            fail(path, f"/events is {ev.dtype}")
        t, x, y, p = (ev[:, c].astype(np.int64) for c in range(4))
        if (np.diff(t) < 0).any() or x.max() >= w or y.max() >= h or not np.isin(p, [0, 1]).all():
            fail(path, "/events are not rising t, x < W, y < H, p in {0, 1}")
        frames = f["frame"]
        nf = frames.shape[0]
        if frames.shape[1:] != (h, w) or frames.dtype != np.uint8:
            fail(path, f"/frame is {frames.dtype} {frames.shape}, not uint8 F x {h} x {w}")
        if f["frame_ts"].shape != (nf,) or f["frame_idx"].shape != (nf,):
            fail(path, "/frame_ts or /frame_idx is not one per frame")
        truth = {}
        for name in ["intensity", "aolp", "dolp"]:
            if name in f and len(f[name]) > 0:
                d = f[name]
                if d.dtype != np.uint8 or d.shape != (nf, h // 2, w // 2):
                    fail(path, f"/{name} is {d.dtype} {d.shape}, not uint8 {nf} x {h // 2} x {w // 2}")
                truth[name] = d[:].astype(np.float32) / 255
        ts = f["frame_ts"][:].astype(np.int64)
        start, windows = 0, []
        for k, idx in enumerate(f["frame_idx"][:].astype(np.int64)):
            if not (start >= 0 and idx <= len(ev)):
                fail(path, f"item {k}: event indices {start},{idx} out of bounds 0,{len(ev)}")
            if idx < start:
                fail(path, f"item {k}: frame_idx falls from {start} to {idx}")
            # Where the index sits, the frame's time must separate the events (a run at that time
            # may be split anywhere).
            if (idx > 0 and t[idx - 1] > ts[k]) or (idx < len(ev) and t[idx] < ts[k]):
                fail(path, f"frame {k} at {ts[k]} us: frame_idx {idx} is not at that time")
            windows.append((start, idx))
            start = idx
        items = nf - 1
        if items < 1:
            fail(path, "sequence length of zero (fewer than two frames)")
        outputs = torch_step(ev, windows[:items], h, w, truth) if torch_step else "no PyTorch: no V16 step"
    print(f"{path}: {items} items, {h}x{w}, truth {sorted(truth)}, source {source!r}; {outputs}")


def make_torch_step():
    try:
        import torch
    except ImportError:
        return None
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "train"))
    from e2p_torch import E2P
    from train_e2p import voxel

    torch.manual_seed(0)
    torch.set_num_threads(1)

    def step(ev, windows, h, w, truth):
        crop = 112
        if h < crop or w < crop:
            return f"no V16 step: {h}x{w} is smaller than the {crop} crop"
        net = E2P().eval()
        rng = np.random.default_rng(0)
        y0 = 2 * int(rng.integers(0, (h - crop) // 2 + 1))
        x0 = 2 * int(rng.integers(0, (w - crop) // 2 + 1))
        with torch.no_grad():
            for k, (a, b) in enumerate(windows):
                v = voxel(ev[a:b].astype(np.int64), 5, h, w)[:, y0:y0 + crop, x0:x0 + crop]
                o = net(torch.from_numpy(np.ascontiguousarray(v))[None])
                for name, g in truth.items():
                    if g[k, y0 // 2:y0 // 2 + crop // 2, x0 // 2:x0 // 2 + crop // 2].shape != (56, 56):
                        raise SystemExit(f"item {k}: the {name} crop is not 56 x 56")
                for out in o.values():
                    if out.shape != (1, 1, crop // 2, crop // 2) or not torch.isfinite(out).all():
                        raise SystemExit(f"item {k}: V16 output {tuple(out.shape)} or not finite")
        return f"V16 stepped through {len(windows)} items on a {crop} crop"

    return step


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    step = make_torch_step()
    for path in sys.argv[1:]:
        check(path, step)
