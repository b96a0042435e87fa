"""One dense E2P V16 step at 260x346 on 2 CPU threads: PyTorch (e2p_torch.py, checked against the parity
fixtures first) and polfuse's engine (`cargo bench -p polfuse-e2p --bench e2p_step`), in one run, with
the time ratio. Run from the repository root with ../shared beside it:

    python3 train/bench_e2p.py
"""
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(__file__))
from e2p_torch import E2P, load_safetensors  # noqa: E402

FULL = os.path.join("..", "shared", "fixtures", "parity", "full")
ROUNDS = 5


def main():
    torch.set_num_threads(2)
    with tempfile.TemporaryDirectory() as d:
        st = os.path.join(d, "e2p.safetensors")
        subprocess.run(["cargo", "run", "-q", "--release", "--", "convert-weights", os.path.join(FULL, "e2p_v16_x3_state_dict.pth"), st], check=True)
        net = E2P()
        missing, unexpected = net.load_state_dict(load_safetensors(st), strict=True), None
    net.eval()
    worst = 0.0
    with torch.no_grad():
        for k in range(3):
            x = torch.from_numpy(np.load(os.path.join(FULL, f"e2p_input_step{k}.npy")))
            out = net(x)
            for b in "iad":
                want = np.load(os.path.join(FULL, f"e2p_out_{b}_step{k}.npy"))
                worst = max(worst, float(np.abs(out[b].numpy() - want).max()))
    print(f"PyTorch E2P parity on the full fixtures: max |diff| {worst:.2e} (tolerance 2e-5)")
    assert worst <= 2e-5, "the PyTorch peer must pass parity before its timing counts"
    x = torch.from_numpy(np.load(os.path.join(FULL, "e2p_input_step0.npy")))
    # Rounds alternate the two engines, so that load on a shared machine hits both alike; the median of
    # the per-round ratios is the figure.
    ratios = []
    for k in range(ROUNDS):
        times = []
        with torch.no_grad():
            net(x)
            for _ in range(7):
                t = time.perf_counter()
                net(x)
                times.append(time.perf_counter() - t)
        t_torch = statistics.median(times)
        r = subprocess.run(["cargo", "bench", "-q", "-p", "polfuse-e2p", "--bench", "e2p_step"], check=True, capture_output=True, text=True)
        line = [l for l in r.stdout.splitlines() if "E2P V16" in l][-1]
        t_ours = float(re.search(r"([0-9.]+) ms median", line).group(1)) / 1e3
        ratios.append(t_ours / t_torch)
        print(f"round {k + 1}: PyTorch {torch.__version__} {t_torch * 1e3:.1f} ms, polfuse {t_ours * 1e3:.1f} ms "
              f"per step ({torch.get_num_threads()} threads): ratio {ratios[-1]:.2f}")
    print(f"time ratio polfuse / PyTorch = {statistics.median(ratios):.2f} (median of {ROUNDS} rounds)")

if __name__ == "__main__":
    main()
