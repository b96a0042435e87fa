"""Writes ssim_reference.txt: fixed images and scikit-image's SSIM of them with the E2P paper's settings
(`structural_similarity(gt, pred, data_range=2)`, otherwise its defaults: 7x7 uniform window, sample
covariance, K1 = 0.01, K2 = 0.03). crates/pipeline/src/eval/metrics.rs checks its SSIM against these values.

    python3 crates/pipeline/tests/data/ssim_reference.py > crates/pipeline/tests/data/ssim_reference.txt

Each case: a line "W H", image a (row-major, one line), image b, then the SSIM; cases apart by a blank line.
"""
import numpy as np
import skimage
from skimage.metrics import structural_similarity

rng = np.random.default_rng(20261220)
cases = []
# Smooth structure against a noisy copy, u8-quantised as the metric's inputs are.
h, w = 10, 12
yy, xx = np.mgrid[0:h, 0:w]
a = 0.5 + 0.4 * np.sin(xx / 3.0) * np.cos(yy / 4.0)
b = np.clip(a + rng.normal(0, 0.05, a.shape), 0, 1)
cases.append((np.floor(a * 255) / 255, np.floor(b * 255) / 255))
# Unrelated uniform noise.
cases.append((rng.random((9, 7)), rng.random((9, 7))))
# A step edge against a shifted, dimmed step.
s = np.zeros((8, 15)); s[:, 7:] = 1.0
t = np.zeros((8, 15)); t[:, 8:] = 0.6
cases.append((s, t))
# Near-constant images (the constants dominate).
cases.append((np.full((7, 7), 0.3) + 1e-3 * rng.random((7, 7)), np.full((7, 7), 0.31)))

print(f"# scikit-image {skimage.__version__}")
print()
for a, b in cases:
    v = structural_similarity(a, b, data_range=2)
    print(a.shape[1], a.shape[0])
    print(" ".join(repr(float(x)) for x in a.ravel()))
    print(" ".join(repr(float(x)) for x in b.ravel()))
    print(repr(float(v)))
    print()
