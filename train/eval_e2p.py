"""Scores E2P weights on simulated E2PD recordings with ground truth, in the paper's protocol
(between-frames windows, one sequence per file, frame 0 skipped; MSE of i, a and d against the [0, 1]
truth encodings, as e2p.md section 9), next to a constant predictor (each truth map's mean over the
file), which any useful model must beat.

    python3 train/eval_e2p.py WEIGHTS.safetensors DATA.h5 [DATA.h5 ...]
"""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(__file__))
from e2p_torch import E2P, load_safetensors  # noqa: E402
from train_e2p import load  # noqa: E402


def main():
    torch.set_num_threads(2)
    net = E2P()
    net.load_state_dict(load_safetensors(sys.argv[1]), strict=True)
    net.eval()
    for path in sys.argv[2:]:
        x, y = load(path)
        net.reset()
        err = np.zeros(3)
        const = np.zeros(3)
        means = y.mean(axis=(0, 2, 3))
        with torch.no_grad():
            for k in range(len(x)):
                out = net(torch.from_numpy(x[k][None]))
                for j, b in enumerate("iad"):
                    err[j] += float(((out[b][0, 0].numpy() - y[k, j]) ** 2).mean())
                    const[j] += float(((means[j] - y[k, j]) ** 2).mean())
        err /= len(x)
        const /= len(x)
        print(f"{path}: {len(x)} windows; MSE i {err[0]:.4f} a {err[1]:.4f} d {err[2]:.4f}"
              f"  (constant predictor: i {const[0]:.4f} a {const[1]:.4f} d {const[2]:.4f})")


if __name__ == "__main__":
    main()
