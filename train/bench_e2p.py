"""One dense E2P V16 step at 260x346 on 2 CPU threads: PyTorch (e2p_torch.py), ONNX Runtime (the same
model exported with its recurrent state as explicit inputs and outputs) and polfuse's engine (`cargo
bench -p polfuse-e2p --bench e2p_step`), in one run, with the time ratios. Both peers are checked
against the parity fixtures before their timings count. Run from the repository root with ../shared
beside it:

    python3 train/bench_e2p.py               # the kernels each engine picks on this CPU
    python3 train/bench_e2p.py --isa avx2    # all three restricted to AVX2 (on an AVX-512 CPU)

With --isa avx2, polfuse runs POLFUSE_KERNEL=avx2 and PyTorch ATEN_CPU_CAPABILITY=avx2 with
ONEDNN_MAX_CPU_ISA=AVX2. ONNX Runtime has no switch for its MLAS kernels (they follow CPUID), so on an
AVX-512 CPU it keeps AVX-512 there: against it the AVX2 ratios are conservative.

Needs torch, numpy, onnx and onnxruntime (pip).
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

FULL = os.path.join("..", "shared", "fixtures", "parity", "full")
ROUNDS = 5
STEPS = 7
THREADS = 2


def cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def median_time(fn):
    fn()
    times = []
    for _ in range(STEPS):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--isa", choices=["auto", "avx2"], default="auto")
    args = ap.parse_args()
    if args.isa == "avx2" and os.environ.get("ATEN_CPU_CAPABILITY") != "avx2":
        # The PyTorch switches are read at import: start again with them set.
        env = dict(os.environ, ATEN_CPU_CAPABILITY="avx2", ONEDNN_MAX_CPU_ISA="AVX2", POLFUSE_KERNEL="avx2")
        os.execve(sys.executable, [sys.executable] + sys.argv, env)

    import numpy as np
    import onnxruntime as ort
    import torch
    import torch.nn as nn

    sys.path.insert(0, os.path.dirname(__file__))
    from e2p_torch import E2P, load_safetensors  # noqa: E402

    torch.set_num_threads(THREADS)
    with tempfile.TemporaryDirectory() as d:
        st = os.path.join(d, "e2p.safetensors")
        subprocess.run(["cargo", "run", "-q", "--release", "--", "convert-weights",
                        os.path.join(FULL, "e2p_v16_x3_state_dict.pth"), st], check=True)
        net = E2P()
        net.load_state_dict(load_safetensors(st), strict=True)
        net.eval()

        class Step(nn.Module):
            """One step with the six ConvGRU states in and out, for the export."""

            def __init__(self, net):
                super().__init__()
                self.net = net

            def forward(self, x, h1i, h1a, h1d, h2i, h2a, h2d):
                self.net.state = {"i": [h1i, h2i], "a": [h1a, h2a], "d": [h1d, h2d]}
                o = self.net(x)
                s = self.net.state
                return (o["i"], o["a"], o["d"], s["i"][0], s["a"][0], s["d"][0], s["i"][1], s["a"][1], s["d"][1])

        onnx_path = os.path.join(d, "e2p.onnx")
        x0 = torch.zeros(1, 5, 260, 346)
        h0 = torch.zeros(1, 32, 130, 173)
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(Step(net), (x0,) + (h0,) * 6, onnx_path, dynamo=False, opset_version=17)
        so = ort.SessionOptions()
        so.intra_op_num_threads = THREADS
        so.inter_op_num_threads = 1
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        sess = ort.InferenceSession(onnx_path, so, providers=["CPUExecutionProvider"])
    net.reset()

    inputs = [np.load(os.path.join(FULL, f"e2p_input_step{k}.npy")) for k in range(3)]
    worst_t = worst_o = 0.0
    states = [np.zeros((1, 32, 130, 173), np.float32)] * 6
    names = [i.name for i in sess.get_inputs()]
    with torch.no_grad():
        for k, x in enumerate(inputs):
            out = net(torch.from_numpy(x))
            res = sess.run(None, dict(zip(names, [x] + states)))
            states = res[3:]
            for j, b in enumerate("iad"):
                want = np.load(os.path.join(FULL, f"e2p_out_{b}_step{k}.npy"))
                worst_t = max(worst_t, float(np.abs(out[b].numpy() - want).max()))
                worst_o = max(worst_o, float(np.abs(res[j] - want).max()))
    print(f"{cpu_name()}, {THREADS} threads, ISA {args.isa}")
    print(f"PyTorch {torch.__version__} (ATen capability {torch.backends.cpu.get_cpu_capability()}) parity on the "
          f"full fixtures: max |diff| {worst_t:.2e}; ONNX Runtime {ort.__version__} (MLAS, CPUExecutionProvider): "
          f"{worst_o:.2e} (tolerance 2e-5)")
    assert worst_t <= 2e-5 and worst_o <= 2e-5, "the peers must pass parity before their timings count"

    x = inputs[0]
    xt = torch.from_numpy(x)
    feed = dict(zip(names, [x] + states))
    rt, ro = [], []
    for k in range(ROUNDS):
        with torch.no_grad():
            t_torch = median_time(lambda: net(xt))
        t_ort = median_time(lambda: sess.run(None, feed))
        r = subprocess.run(["cargo", "bench", "-q", "-p", "polfuse-e2p", "--bench", "e2p_step"],
                           check=True, capture_output=True, text=True)
        line = [ln for ln in r.stdout.splitlines() if "E2P V16" in ln][-1]
        t_ours = float(re.search(r"([0-9.]+) ms median", line).group(1)) / 1e3
        kernel = re.search(r"kernel (\w+)", line)
        rt.append(t_ours / t_torch)
        ro.append(t_ours / t_ort)
        print(f"round {k + 1}: PyTorch {t_torch * 1e3:.1f} ms, ONNX Runtime {t_ort * 1e3:.1f} ms, polfuse "
              f"{t_ours * 1e3:.1f} ms ({kernel.group(1) if kernel else '?'} kernel): polfuse / PyTorch "
              f"{rt[-1]:.2f}, polfuse / ONNX Runtime {ro[-1]:.2f}")
    print(f"time ratio polfuse / PyTorch = {statistics.median(rt):.2f}, polfuse / ONNX Runtime = "
          f"{statistics.median(ro):.2f} (medians of {ROUNDS} rounds)")


if __name__ == "__main__":
    main()
