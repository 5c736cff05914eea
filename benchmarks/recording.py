"""Benchmark of the recorder and the reader.

Records 60 s of bench traffic — 8,000 CAN frames/s (status and force frames received,
commands sent), 2,000 decoded samples/s, 30 fps 1280x720 JPEG (a few pre-encoded
frames, their bytes reused) — with `bench.record.Recorder`, and reports

* recorder CPU time / 60 s of traffic (target <= 50 % of one core),
* the read-back rate of `open_log(...).messages()` (target >= 150,000 messages/s),
  raw and with every message decoded,
* the ratio of the recorder's CPU time to the mcap library's bare write of the same
  message bytes (same chunking, compression and flush cadence) in the same run.

Traffic is generated before the clock starts; only recorder calls are timed. Every
rate is per CPU second (`time.process_time`, which counts the flush thread too), so
other processes on a shared machine do not skew it; the read-back wall rate is
printed alongside.

    python benchmarks/recording.py [--seconds 60] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/can.py would shadow python-can: keep this directory off sys.path
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

import can  # noqa: E402
import cv2  # noqa: E402
import numpy as np  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

from bench.record import Recorder, open_log  # noqa: E402
from drivers.clock import VIRTUAL_EPOCH_S  # noqa: E402

CAN_HZ = 8000
SAMPLES_HZ = 2000
FPS = 30


def make_jpegs(n=4, seed=1) -> list[bytes]:
    rng = np.random.default_rng(seed)
    out = []
    yy, xx = np.mgrid[0:720, 0:1280]
    for i in range(n):
        img = np.zeros((720, 1280, 3), np.uint8)
        img[..., 0] = (xx * 255 // 1280).astype(np.uint8)
        img[..., 1] = (yy * 255 // 720).astype(np.uint8)
        img[..., 2] = 128
        for k in range(12):  # marker dots
            cv2.circle(img, (200 + 70 * k + 5 * i, 360 - 8 * k), 9, (255, 255, 255), -1)
        img = np.clip(img.astype(np.int16) + rng.normal(0, 6, img.shape), 0, 255).astype(np.uint8)
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
        out.append(buf.tobytes())
    return out


def make_traffic(seconds: float, jpegs: list[bytes]) -> list[tuple]:
    """(t_s, kind, args) in time order."""
    t0 = VIRTUAL_EPOCH_S
    ev = []
    n_can = int(seconds * CAN_HZ)
    for i in range(n_can):
        t = t0 + i / CAN_HZ
        k = i % 16
        if k < 6:      # actuator status, 6 nodes
            msg = can.Message(timestamp=t, arbitration_id=0x281 + k, is_extended_id=False,
                              data=bytes(((i * 7 + j) & 0xFF) for j in range(8)))
            ev.append((t, 0, (msg, "can0", "rx")))
        elif k < 14:   # force samples, 4 sensors on can1
            msg = can.Message(timestamp=t, arbitration_id=0x301 + (k - 6) % 4, is_extended_id=False,
                              data=bytes(((i * 3 + j) & 0xFF) for j in range(6)))
            ev.append((t, 0, (msg, "can1", "rx")))
        else:          # commands sent
            msg = can.Message(timestamp=t, arbitration_id=0x201 + (k - 14), is_extended_id=False,
                              data=bytes(8))
            ev.append((t, 0, (msg, "can0", "tx")))
    n_s = int(seconds * SAMPLES_HZ)
    for i in range(n_s):
        t = t0 + (i + 0.5) / SAMPLES_HZ
        k = i % 10
        if k < 4:
            ev.append((t, 1, (f"/actuators/a{k}/state", {
                "t_s": t, "position_mm": 12.345 + i * 1e-3, "velocity_mm_s": 1.5, "current_a": 0.32,
                "enabled": True, "homed": True, "moving": True, "limit_low": False, "limit_high": False,
                "fault": "NONE"})))
        elif k < 8:
            ev.append((t, 1, (f"/loadcells/lc{k - 4}", {"t_s": t, "force_n": 0.5 + 1e-4 * i,
                                                         "counts": 123456 + i, "overload": False})))
        elif k == 8:
            ev.append((t, 1, ("/tension", {"t_s": t, "force_n": 3.21, "counts": 65432})))
        else:
            ev.append((t, 1, ("/imu/attitude", {"t_s": t, "roll_rad": 0.01, "pitch_rad": -0.2,
                                                "yaw_rad": 1.57})))
    for i in range(int(seconds * FPS)):
        t = t0 + (i + 0.25) / FPS
        ev.append((t, 2, ("/camera/image", jpegs[i % len(jpegs)])))
    ev.sort(key=lambda e: e[0])
    return ev


def record(path: Path, traffic, sink=None) -> float:
    """Record `traffic` (of `make_traffic`) into `path`, optionally also into `sink` (a recorder
    sink, e.g. benchmarks/live.py's live server); the CPU seconds it took."""
    t_cpu = time.process_time()
    rec = Recorder(path, metadata={"experiment": {"name": "benchmark"}, "seed": 1},
                   attachments={"bench.dbc": b"VERSION \"x\"\n"})
    if sink is not None:
        rec.sinks.append(sink)
    write_can, write, write_image = rec.write_can, rec.write, rec.write_image
    for t, kind, a in traffic:
        if kind == 0:
            write_can(a[0], a[1], a[2])
        elif kind == 1:
            write(a[0], a[1], t)
        else:
            write_image(a[0], t, a[1], "jpeg")
    rec.close()
    if rec.error:
        raise rec.error
    return time.process_time() - t_cpu


def bare_write(src: Path, dst: Path) -> float:
    """The mcap library alone writing the same message bytes (same chunking and flush cadence)."""
    log = open_log(src)
    schemas = {sid: (s.name, s.encoding, s.data) for sid, s in log.schemas.items()}
    chans = {cid: (c.topic, c.message_encoding, c.schema_id) for cid, c in log.channels.items()}
    topic_cid = {c.topic: cid for cid, c in log.channels.items()}
    msgs = [(topic_cid[m.topic], m.log_time_ns, m.raw) for m in log.messages()]
    log.close()
    t_cpu = time.process_time()
    with open(dst, "wb") as f:
        w = Writer(f, chunk_size=4 << 20, compression=CompressionType.ZSTD)
        w.start("", "bare")
        sid_map = {sid: w.register_schema(*v) for sid, v in schemas.items()}
        cid_map = {cid: w.register_channel(t, e, sid_map.get(s, 0)) for cid, (t, e, s) in chans.items()}
        last = msgs[0][1] if msgs else 0
        for seq, (cid, t, data) in enumerate(msgs):
            w.add_message(cid_map[cid], t, data, t, seq)
            if t - last >= 500_000_000:
                w.flush()
                last = t
        w.finish()
    return time.process_time() - t_cpu


def read_back(path: Path) -> dict:
    """CPU seconds (process_time) and wall seconds of three read passes."""
    out = {}

    def timed(name, fn):
        c, w = time.process_time(), time.perf_counter()
        n = fn()
        out[name] = (n, time.process_time() - c, time.perf_counter() - w)

    def raw():
        with open_log(path) as log:
            return sum(1 for _ in log.messages())

    def decoded():
        with open_log(path) as log:
            n = 0
            for m in log.messages():
                m.data  # noqa: B018 - decode every message
                n += 1
            return n

    def frames():
        with open_log(path) as log:
            return sum(1 for _ in log.can_frames(directions=("rx", "tx")))

    def scanned():  # a crashed recording: the same file without its summary, read by the scanning reader
        cut = path.with_name("nosummary.mcap")
        data = path.read_bytes()
        cut.write_bytes(data[: len(data) - 200_000])
        with open_log(cut) as log:
            assert log.kind == "scanned"
            return sum(1 for _ in log.messages())

    def mcap_linear():  # baseline: the mcap library's own non-seeking reader over the same file
        from mcap.reader import NonSeekingReader

        with open(path, "rb") as f:
            return sum(1 for _ in NonSeekingReader(f).iter_messages(log_time_order=False))

    def verified():  # `bench info` on a small file: every chunk decompressed and CRC-checked
        with open_log(path) as log:
            assert not log.verify()
            return log.message_count

    def recovered():
        from bench.record.recover import recover

        return recover(path, path.with_name("recovered.mcap")).messages

    timed("raw", raw)
    timed("decoded", decoded)
    timed("frames", frames)
    timed("scanned", scanned)
    timed("mcap_linear", mcap_linear)
    timed("verify", verified)
    timed("recover", recovered)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds of traffic (default 60)")
    ap.add_argument("--out", type=Path, help="keep the logs in this directory")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench-rec-"))
    out = args.out or tmp
    out.mkdir(parents=True, exist_ok=True)
    try:
        jpegs = make_jpegs()
        print(f"generating {args.seconds:.0f} s of traffic: {CAN_HZ} CAN frames/s, {SAMPLES_HZ} samples/s, "
              f"{FPS} fps JPEG ({np.mean([len(j) for j in jpegs]) / 1e3:.0f} kB each)", flush=True)
        traffic = make_traffic(args.seconds, jpegs)
        path = out / "recording.mcap"
        cpu = record(path, traffic)
        del traffic
        size = path.stat().st_size
        frac = cpu / args.seconds
        bare = bare_write(path, out / "bare.mcap")
        rb = read_back(path)
        n, raw_cpu, raw_wall = rb["raw"]
        print(f"recorder: {cpu:.2f} s CPU for {args.seconds:.0f} s of traffic = {100 * frac:.1f} % of one "
              f"core (target <= 50 %): {'PASS' if frac <= 0.5 else 'FAIL'}; file {size / 1e6:.1f} MB")
        print(f"bare mcap write of the same {n} messages: {bare:.2f} s CPU; "
              f"recorder / bare = {cpu / bare:.2f}")
        rate = n / raw_cpu
        print(f"read back: {n} messages in {raw_cpu:.2f} s CPU = {rate:,.0f} msg/s (target >= 150,000): "
              f"{'PASS' if rate >= 150_000 else 'FAIL'} [wall: {n / raw_wall:,.0f} msg/s]")
        nd, dec_cpu, dec_wall = rb["decoded"]
        nf, fr_cpu, fr_wall = rb["frames"]
        print(f"           decoding every message: {nd / dec_cpu:,.0f} msg/s; raw CAN frames as can.Message: "
              f"{nf / fr_cpu:,.0f} frames/s (per CPU second)")
        ns, sc_cpu, _ = rb["scanned"]
        nm, mc_cpu, _ = rb["mcap_linear"]
        print(f"scanning reader (no summary): {ns / sc_cpu:,.0f} msg/s; mcap NonSeekingReader on the intact "
              f"file: {nm / mc_cpu:,.0f} msg/s; scanning / mcap = {(ns / sc_cpu) / (nm / mc_cpu):.2f}")
        nv, v_cpu, _ = rb["verify"]
        nr, r_cpu, _ = rb["recover"]
        print(f"verify (every chunk, CRCs): {size / 1e6 / v_cpu:,.0f} MB/s = {nv / v_cpu:,.0f} msg/s; "
              f"recover: {nr / r_cpu:,.0f} msg/s ({nr} messages)")
        ok = frac <= 0.5 and rate >= 150_000
    finally:
        if args.out is None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
