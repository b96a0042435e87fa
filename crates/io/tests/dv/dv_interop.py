#!/usr/bin/env python3
"""dv-processing side of polfuse's AEDAT 4 interoperability tests (crates/io/tests/dv_processing.rs).

  write OUT.aedat4 --compression LZ4|ZSTD|NONE --order interleaved|streams --seed N --dump DIR
      dv-processing writes a DAVIS346 recording (events, 8- or 16-bit frames, IMU, triggers) and DIR gets
      what was written, in the dump layout below.
  read FILE --dump DIR
      dv-processing reads FILE's events and frames into DIR.
  copy IN OUT --compression C --order streams|interleaved
      dv-processing reads IN and writes OUT (events, frames), stream by stream or interleaved in time.

Dump layout (little-endian): events.bin = per event i64 t, i16 x, i16 y, u8 polarity;
frames.bin = per frame i64 timestamp, i64 exposure (µs), i32 width, i32 height, i32 bytes per pixel,
then the pixels row-major.
"""
import argparse
import struct
import sys

import numpy as np
import dv_processing as dv

W, H = 346, 260
T0 = 1_700_000_000_000_000  # absolute Unix µs, as DV writes


def dump(path_dir, events, frames):
    ev = np.zeros(len(events["t"]), dtype=[("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "u1")])
    ev["t"], ev["x"], ev["y"], ev["p"] = events["t"], events["x"], events["y"], events["p"]
    with open(f"{path_dir}/events.bin", "wb") as f:
        f.write(ev.tobytes())
    with open(f"{path_dir}/frames.bin", "wb") as f:
        for ts, exposure, img in frames:
            img = np.ascontiguousarray(img)
            f.write(struct.pack("<qqiii", ts, exposure, img.shape[1], img.shape[0], img.dtype.itemsize))
            f.write(img.astype(img.dtype.newbyteorder("<")).tobytes())


def store(t, x, y, p):
    s = dv.EventStore()
    for i in range(len(t)):
        s.push_back(int(t[i]), int(x[i]), int(y[i]), bool(p[i]))
    return s


def synth(seed):
    """Event packets, frames, IMU samples and triggers over about one second."""
    rng = np.random.default_rng(seed)
    packets, t = [], T0 + 17
    for k in range(60):
        n = int(rng.integers(0, 2500)) if k % 7 else 0
        dt = rng.integers(0, 40, n).cumsum()
        ts = t + dt
        packets.append((ts, rng.integers(0, W, n), rng.integers(0, H, n), rng.integers(0, 2, n)))
        t = (ts[-1] if n else t) + int(rng.integers(1, 3000))
    bits16 = seed % 2 == 1
    frames = []
    for k in range(12):
        ts = T0 + 1000 + k * 33_333 + int(rng.integers(0, 500))
        exposure = int(rng.integers(100, 20_000))
        if bits16:
            img = (rng.integers(0, 1024, (H, W)) << 6).astype(np.uint16)
        else:
            img = rng.integers(0, 256, (H, W)).astype(np.uint8)
        frames.append((ts, exposure, img))
    imu = [T0 + 500 * k for k in range(1, 400)]
    triggers = [T0 + 7919 * k for k in range(1, 60)]
    return packets, frames, imu, triggers


def write(args):
    packets, frames, imu, triggers = synth(args.seed)
    cfg = dv.io.MonoCameraWriter.Config("DAVIS346_polfuse")
    cfg.compression = getattr(dv.CompressionType, args.compression)
    cfg.addEventStream((W, H))
    cfg.addFrameStream((W, H))
    cfg.addImuStream()
    cfg.addTriggerStream()
    w = dv.io.MonoCameraWriter(args.out, cfg)

    def put_frame(fr):
        ts, exposure, img = fr
        w.writeFrame(dv.Frame(ts, exposure, 0, 0, img, dv.FrameSource.SENSOR))

    def put_imu(t):
        w.writeImu(dv.IMU(t, 25.0, 0.0, -1.0, 0.0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))

    def put_trigger(t):
        w.writeTrigger(dv.Trigger(t, dv.TriggerType.EXTERNAL_SIGNAL_RISING_EDGE))

    if args.order == "streams":
        for p in packets:
            if len(p[0]):
                w.writeEvents(store(*p))
        for fr in frames:
            put_frame(fr)
        for t in imu:
            put_imu(t)
        for t in triggers:
            put_trigger(t)
    else:
        items = [(p[0][0], 0, p) for p in packets if len(p[0])]
        items += [(fr[0], 1, fr) for fr in frames]
        items += [(t, 2, t) for t in imu] + [(t, 3, t) for t in triggers]
        for _, kind, x in sorted(items, key=lambda i: (i[0], i[1])):
            [lambda: w.writeEvents(store(*x)), lambda: put_frame(x), lambda: put_imu(x), lambda: put_trigger(x)][kind]()
    del w
    cat = lambda i: np.concatenate([p[i] for p in packets])
    dump(args.dump, {"t": cat(0), "x": cat(1), "y": cat(2), "p": cat(3)}, frames)


def read_all(path):
    r = dv.io.MonoCameraRecording(path)
    parts = []
    while True:
        e = r.getNextEventBatch()
        if e is None:
            break
        parts.append(e.numpy())
    frames = []
    while True:
        f = r.getNextFrame()
        if f is None:
            break
        frames.append((f.timestamp, int(f.exposure.total_seconds() * 1e6 + 0.5)
                       if hasattr(f.exposure, "total_seconds") else int(f.exposure), f.image))
    ev = np.concatenate(parts) if parts else np.zeros(0, dtype=[("timestamp", "<i8"), ("x", "<i2"), ("y", "<i2"), ("polarity", "u1")])
    return r, ev, frames


def read(args):
    _, ev, frames = read_all(args.file)
    dump(args.dump, {"t": ev["timestamp"], "x": ev["x"], "y": ev["y"], "p": ev["polarity"]}, frames)


def copy(args):
    r, ev, frames = read_all(args.input)
    res = r.getEventResolution()
    cfg = dv.io.MonoCameraWriter.Config(r.getCameraName())
    cfg.compression = getattr(dv.CompressionType, args.compression)
    cfg.addEventStream(res)
    cfg.addFrameStream(r.getFrameResolution() or res)
    w = dv.io.MonoCameraWriter(args.out, cfg)
    step = 5000
    chunks = [ev[i:i + step] for i in range(0, len(ev), step)]
    put_ev = lambda c: w.writeEvents(store(c["timestamp"], c["x"], c["y"], c["polarity"]))
    put_fr = lambda f: w.writeFrame(dv.Frame(f[0], f[1], 0, 0, f[2], dv.FrameSource.SENSOR))
    if args.order == "streams":
        for c in chunks:
            put_ev(c)
        for f in frames:
            put_fr(f)
    else:
        items = [(int(c["timestamp"][0]), 0, c) for c in chunks] + [(f[0], 1, f) for f in frames]
        for _, kind, x in sorted(items, key=lambda i: (i[0], i[1])):
            put_ev(x) if kind == 0 else put_fr(x)
    del w


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("write")
    a.add_argument("out")
    a.add_argument("--compression", default="LZ4")
    a.add_argument("--order", default="interleaved")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--dump", required=True)
    a = sub.add_parser("read")
    a.add_argument("file")
    a.add_argument("--dump", required=True)
    a = sub.add_parser("copy")
    a.add_argument("input")
    a.add_argument("out")
    a.add_argument("--compression", default="LZ4")
    a.add_argument("--order", default="streams")
    args = ap.parse_args()
    {"write": write, "read": read, "copy": copy}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
