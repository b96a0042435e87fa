"""Writes e2pd_truth.h5, a small E2PD recording with known ground truth written by h5py in upstream's
layout (my_merge_h5.py: /events u32 N x 4 [t, x, y, p], /frame u8 F x H x W, /frame_ts, /frame_idx, and
/intensity, /aolp, /dolp u8 F x H/2 x W/2), and e2pd_truth_expected.json, the scores that
`polfuse eval e2pd_truth.h5 --protocol truth` must give, computed here by hand with NumPy and
scikit-image.

    python3 tests/data/e2pd_truth_fixture.py   # from the repository root

The scene: 3 frames of a 32 x 24 sensor (E2P mosaic: row even [90, 45], row odd [135, 0]), each
macro-pixel's four channels drawn at random; 3 events before the first frame and none after. Truth
sample k (k = 1, 2) is scored before frame k is taken, so the frame baseline holds frame k - 1 there;
sample 0 has no frame before it and is skipped, as upstream skips the first frame. The expected scores
are the frame baseline's (the filter's depend on its crossover and are not computed here).
"""
import json
import os

import h5py
import numpy as np
from skimage.metrics import structural_similarity

here = os.path.dirname(os.path.abspath(__file__))
rng = np.random.default_rng(7)
W, H, F = 32, 24, 3
mw, mh = W // 2, H // 2
ts = np.array([10_000, 50_000, 90_000], dtype=np.uint32)

# channels[k, v, u] = (I0, I45, I90, I135) in DN.
channels = rng.integers(40, 201, size=(F, mh, mw, 4))
frames = np.zeros((F, H, W), dtype=np.uint8)
frames[:, 0::2, 0::2] = channels[..., 2]  # 90
frames[:, 0::2, 1::2] = channels[..., 1]  # 45
frames[:, 1::2, 0::2] = channels[..., 3]  # 135
frames[:, 1::2, 1::2] = channels[..., 0]  # 0

truth_i = rng.integers(30, 220, size=(F, mh, mw)).astype(np.uint8)
truth_a = rng.integers(0, 256, size=(F, mh, mw)).astype(np.uint8)
truth_d = rng.integers(0, 120, size=(F, mh, mw)).astype(np.uint8)
events = np.array([[1000, 3, 4, 1], [2000, 10, 7, 0], [3000, 20, 13, 1]], dtype=np.uint32)

with h5py.File(os.path.join(here, "e2pd_truth.h5"), "w") as f:
    f.attrs["sensor_resolution"] = np.array([W, H], dtype=np.int64)
    f.create_dataset("events", data=events)
    f.create_dataset("frame", data=frames)
    f.create_dataset("frame_ts", data=ts)
    f.create_dataset("frame_idx", data=np.array([3, 3, 3], dtype=np.uint64))
    f.create_dataset("intensity", data=truth_i)
    f.create_dataset("aolp", data=truth_a)
    f.create_dataset("dolp", data=truth_d)


def polarization(ch):
    """Intensity S0/2 (unit full scale), AoLP, DoLP of DN channels (E2P convention S0 = I0 + I90)."""
    i0, i45, i90, i135 = [ch[..., j].astype(np.float64) / 255.0 for j in range(4)]
    s0, s1, s2 = i0 + i90, i0 - i90, i45 - i135
    a = 0.5 * np.arctan2(s2, s1)
    a = np.where(a <= -np.pi / 2, a + np.pi, a)
    return s0 / 2, a, np.clip(np.hypot(s1, s2) / s0, 0, 1)


def q(v):
    return np.floor(np.clip(v, 0, 1) * 255) / 255


scores = []
for k in (1, 2):
    ei, ea, ed = polarization(channels[k - 1])
    gi, ga, gd = truth_i[k] / 255.0, np.pi * (truth_a[k] / 255.0 - 0.5), truth_d[k] / 255.0
    eps = 1 / 255
    d = np.mod(ea - ga + np.pi / 2, np.pi) - np.pi / 2
    enc = lambda i, a, dd: (q(i), q(a / np.pi + 0.5), q(dd))
    pe, ge = enc(ei, ea, ed), enc(gi, ga, gd)
    scores.append({
        "intensity_log_mae": float(np.mean(np.abs(np.log(ei + eps) - np.log(gi + eps)))),
        "aolp_weighted_mae_deg": float(np.degrees(np.sum(gd * np.abs(d)) / np.sum(gd))),
        "dolp_mae": float(np.mean(np.abs(ed - gd))),
        "mse_i": float(np.mean((pe[0] - ge[0]) ** 2)),
        "mse_a": float(np.mean((pe[1] - ge[1]) ** 2)),
        "mse_d": float(np.mean((pe[2] - ge[2]) ** 2)),
        "ssim_i": float(structural_similarity(ge[0], pe[0], data_range=2)),
        "ssim_a": float(structural_similarity(ge[1], pe[1], data_range=2)),
        "ssim_d": float(structural_similarity(ge[2], pe[2], data_range=2)),
    })
expected = {key: float(np.mean([s[key] for s in scores])) for key in scores[0]}
with open(os.path.join(here, "e2pd_truth_expected.json"), "w") as f:
    json.dump({"samples": 2, "frames": expected}, f, indent=1)
    f.write("\n")
