"""The Python bindings against the command line: the same arrays as `polfuse fuse` writes, errors as
exceptions that name the file and the offset, and images that come back without a copy.

    POLFUSE_BIN=target/debug/polfuse python -m pytest bindings/python/tests

POLFUSE_BIN is the `polfuse` binary to compare with (default: `polfuse` on PATH).
"""
import os
import shutil
import subprocess

import numpy as np
import pytest

import polfuse

BIN = os.environ.get("POLFUSE_BIN") or shutil.which("polfuse")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "slow.aedat4"
    polfuse.simulate("slow-pan", str(path), seconds=0.4, seed=4)
    return path


@pytest.mark.skipif(BIN is None, reason="no polfuse binary (set POLFUSE_BIN)")
@pytest.mark.parametrize("methods,every_ms", [(["frames", "cf"], 20), (["cf", "e2p", "arbiter"], 20),
                                             (["frames", "arbiter"], None)])
def test_fuse_gives_the_arrays_the_command_line_writes(recording, tmp_path, methods, every_ms):
    out = tmp_path / "fused"
    every = "frames" if every_ms is None else f"{every_ms}ms"
    args = [BIN, "fuse", str(recording), "-o", str(out), "--every", every, "--method", ",".join(methods),
            "--thresholds", "auto"]
    subprocess.run(args, check=True, capture_output=True)
    got = polfuse.fuse(str(recording), every_ms=every_ms, methods=methods, options=["--thresholds", "auto"])
    times = np.loadtxt(out / "readouts.csv", delimiter=",", skiprows=1, dtype=np.int64, ndmin=2)[:, 1]
    assert np.array_equal(got["t_us"], times)
    for m in methods:
        for q in ("intensity", "aolp", "dolp"):
            cli = np.load(out / m / f"{q}.npy")
            assert got[m][q].dtype == np.float32 and got[m][q].shape == cli.shape
            assert np.array_equal(got[m][q], cli), f"{m} {q}"
    if "arbiter" in methods:
        for c, w in got["arbiter_weights"].items():
            assert np.array_equal(w, np.load(out / "arbiter" / f"weight_{c}.npy")), c


def test_images_come_back_without_a_copy(recording):
    got = polfuse.fuse(str(recording), methods=["cf"])
    a = got["cf"]["aolp"]
    # A reshaped view of the one buffer the readouts were written into.
    assert a.flags["C_CONTIGUOUS"] and not a.flags["OWNDATA"]
    assert a.base is not None and a.base.ndim == 1 and a.base.size == a.size
    assert np.all((got["cf"]["dolp"] >= 0) & (got["cf"]["dolp"] <= 1))


def test_a_bad_file_raises_an_error_naming_the_file_and_the_offset(recording, tmp_path):
    data = recording.read_bytes()
    cut = tmp_path / "cut.aedat4"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(polfuse.PolfuseError, match=r"cut\.aedat4: at byte offset \d+: file is truncated"):
        polfuse.fuse(str(cut), methods=["frames"])
    with pytest.raises(polfuse.PolfuseError, match="missing.aedat4"):
        polfuse.info(str(tmp_path / "missing.aedat4"))
    with pytest.raises(polfuse.PolfuseError, match="invalid value 'nonsense'"):
        polfuse.fuse(str(recording), methods=["nonsense"])


def test_info_and_simulate_agree(tmp_path):
    path = tmp_path / "truth.h5"
    polfuse.simulate("static", str(path), seconds=0.2, seed=2)
    i = polfuse.info(str(path))
    assert i["format"] == "e2pd-hdf5" and i["frames"] >= 4 and i["truth_samples"] == i["frames"]
    assert polfuse.info()["events"] > 0  # the embedded sample


def test_a_streaming_fuser_fed_from_python_gives_what_fuse_gives(recording):
    """Events and frames read into NumPy and fed in time order, read out on fuse's grid (from the first
    item, every 20 ms; a readout before a frame at its own time): the same images, bit for bit."""
    rec = polfuse.read(str(recording))
    ev, frames = rec["events"], rec["frames"]
    methods = ["frames", "cf", "arbiter"]
    options = ["--thresholds", "0.25"]
    want = polfuse.fuse(str(recording), every_ms=20, methods=methods, options=options)
    fuser = polfuse.Fuser(rec["width"], rec["height"], rec["mosaic"], methods=methods, options=options)
    assert fuser.methods == methods
    t0 = min(ev["t"][0], frames[0]["t_us"])
    e, k, got = 0, 0, []
    for i, r in enumerate(want["t_us"]):
        # Everything before the readout time, in time order (a frame at the readout's own time after
        # it); the last readout, at the last item when it is off the grid, comes after everything.
        on_grid = r == t0 + 20_000 * (i + 1)
        while True:
            next_frame = frames[k]["t_us"] if k < len(frames) else None
            limit = r if on_grid else np.iinfo(np.int64).max
            n = np.searchsorted(ev["t"], limit if next_frame is None else min(limit, next_frame), side="left")
            if n > e:
                fuser.events(ev["t"][e:n], ev["x"][e:n], ev["y"][e:n], ev["p"][e:n])
                e = n
            if next_frame is not None and (next_frame < r or not on_grid):
                f = frames[k]
                fuser.frame(f["pixels"], f["exposure_start_us"], f["exposure_end_us"], f["bit_depth"])
                k += 1
            else:
                break
        got.append(fuser.readout(int(r)))
    assert e == len(ev["t"]) and k == len(frames)
    for m in methods:
        for q in ("intensity", "aolp", "dolp"):
            stacked = np.stack([g[m][q] for g in got])
            assert np.array_equal(stacked, want[m][q]), f"{m} {q}"
    with pytest.raises(polfuse.PolfuseError, match="back"):
        fuser.events([10, 5], [0, 1], [0, 1], [True, False])
    with pytest.raises(polfuse.PolfuseError, match="auto"):
        polfuse.Fuser(options=["--thresholds", "auto"])
