"""Recorder -> reader round trips, ordering, windows, truncation at many offsets, splitting."""

import io
import json
import math
import threading

import can
import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk

from bench.record import LogMessage, Recorder, open_log
from bench.record.reader import chunk_messages
from bench.record.recorder import part_path
from bench.record.topics import schema_for_topic
from common.errors import RecordingError, SafetyFault

T0 = 1767225600.0


def write_sample_log(path, n=2000, flush_interval_s=0.05, **kw):
    """n samples at 1 kHz on two topics, CAN frames at 2 kHz, an image and markers every 100 ms."""
    rng = np.random.default_rng(7)
    sent = {"samples": [], "frames": []}
    with Recorder(path, metadata={"experiment": {"name": "t", "params": {"length_m": 0.75}}, "seed": 3,
                                  "truth": {"ei": 1.25e-3, "mu": 0.12}},
                  attachments={"bench.dbc": b"VERSION \"\"\n", "calibration.json": b"{}"},
                  flush_interval_s=flush_interval_s, flush_thread=False, **kw) as rec:
        for i in range(n):
            t = T0 + i / 1000
            for k in range(2):
                tf = t + k / 2000
                m = can.Message(timestamp=tf, arbitration_id=0x281 + k, is_extended_id=False,
                                data=bytes(rng.integers(0, 256, 8, dtype=np.uint8)))
                rec.write_can(m, "can0", "rx")
                sent["frames"].append(m)
            topic = "/loadcells/lc0" if i % 2 == 0 else "/actuators/a1/state"
            payload = {"t_s": t, "i": i, "force_n": float(rng.normal())}
            rec.write(topic, payload, t)
            sent["samples"].append((topic, t, payload))
            if i % 100 == 0:
                rec.write_image("/camera/image", t, b"\xff\xd8" + bytes([i % 256]) * 100, "jpeg")
                rec.write_annotations("/camera/markers", t, [(10.5, 20.0), (30.0, 40.25)], ["m0", "m1"])
    return sent


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    path = tmp_path_factory.mktemp("rd") / "sample.mcap"
    return path, write_sample_log(path)


def test_round_trip_all_kinds(sample):
    path, sent = sample
    log = open_log(path)
    assert log.complete and log.problem is None
    assert log.metadata["experiment"] == {"name": "t", "params": {"length_m": 0.75}}
    assert log.metadata["truth"] == {"ei": 1.25e-3, "mu": 0.12} and log.metadata["seed"] == 3
    sw = log.metadata["software"]
    import bench

    assert sw["bench_version"] == bench.__version__ and "git_commit" in sw
    assert log.attachments == {"bench.dbc": b"VERSION \"\"\n", "calibration.json": b"{}"}
    got = [(m.topic, m.t_s, m.data) for m in log.messages(["/loadcells/lc0", "/actuators/a1/state"])]
    assert got == [(tp, round(t * 1e9) / 1e9, p) for tp, t, p in sent["samples"]]
    frames = list(log.can_frames())
    assert [(f.timestamp, f.arbitration_id, bytes(f.data), f.channel, f.is_rx) for f in frames] == \
        [(f.timestamp, f.arbitration_id, bytes(f.data), "can0", True) for f in sent["frames"]]
    imgs = list(log.messages("/camera/image"))
    assert len(imgs) == 20 and imgs[1].data.format == "jpeg" and imgs[1].data.data[2] == 100
    assert imgs[1].schema == "foxglove.CompressedImage"
    assert imgs[1].data.timestamp.seconds + imgs[1].data.timestamp.nanos / 1e9 == pytest.approx(imgs[1].t_s)
    ann = next(iter(log.messages("/camera/markers"))).data
    assert [(p.x, p.y) for p in ann.points[0].points] == [(10.5, 20.0), (30.0, 40.25)]
    assert [t.text for t in ann.texts] == ["m0", "m1"]
    assert log.topics["/can/can0/rx"].schema == "bench.CanFrameBatch"
    assert log.topics["/loadcells/lc0"].count == 1000


def test_log_time_order_and_windows(sample):
    path, sent = sample
    log = open_log(path)
    ts = [m.log_time_ns for m in log.messages()]
    assert ts == sorted(ts) and len(ts) == log.message_count
    a, b = T0 + 0.5, T0 + 0.75
    win = [m.t_s for m in log.messages("/loadcells/lc0", start_s=a, end_s=b)]
    lc0 = [t for tp, t, _ in sent["samples"] if tp == "/loadcells/lc0"]
    assert win == [round(t * 1e9) / 1e9 for t in lc0 if a <= t < b]
    assert list(log.messages("/no/such/topic")) == []


def test_out_of_order_writes_come_back_sorted(tmp_path):
    path = tmp_path / "ooo.mcap"
    rng = np.random.default_rng(1)
    times = T0 + np.sort(rng.uniform(0, 5, 3000))
    jitter = times + rng.uniform(-0.2, 0.0, times.size)  # e.g. camera frames stamped at exposure
    with Recorder(path, flush_interval_s=0.1, flush_thread=False) as rec:
        for i, t in enumerate(jitter):
            rec.write("/x", {"i": i}, float(t))
    got = [m.log_time_ns for m in open_log(path).messages()]
    assert got == sorted(round(float(t) * 1e9) for t in jitter)


def test_chunk_parser_matches_mcap(sample):
    """The fast Message parser reads exactly what mcap's breakup_chunk reads."""
    path, _ = sample
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            ours = [r for r in chunk_messages(chunk) if isinstance(r, tuple)]
            ref = [(r.log_time, r.channel_id, r.data)
                   for r in breakup_chunk(chunk, True) if isinstance(r, Message)]
            assert ours == ref and ours


def test_json_edge_cases(tmp_path):
    path = tmp_path / "edge.mcap"
    with Recorder(path, metadata={"arr": np.arange(3), "nested": {"a": [1, 2.5, None, "x"]}},
                  flush_thread=False) as rec:
        rec.write("/odd", {"nan": math.nan, "inf": -math.inf, "np": np.float32(1.5), "arr": np.ones(2)}, T0)
        rec.write("/faults", SafetyFault("overload", "lc0 over 5 N", device="lc0", t_s=T0).as_dict(), T0 + 1)
    log = open_log(path)
    odd, fault = [m.data for m in log.messages()]
    assert odd == {"nan": None, "inf": None, "np": 1.5, "arr": [1.0, 1.0]}
    assert fault["kind"] == "overload" and fault["device"] == "lc0"
    assert log.metadata["arr"] == [0, 1, 2] and log.metadata["nested"] == {"a": [1, 2.5, None, "x"]}
    assert schema_for_topic("/faults") == "bench.Fault"
    assert schema_for_topic("/loadcells/lc0") == "bench.ForceSample"
    assert schema_for_topic("/loadcells/lc0/extra") == "bench.Message"
    # every bench JSON schema is valid JSON with a title (Foxglove names the schema after it)
    with open(path, "rb") as f:
        for s in make_reader(f).get_summary().schemas.values():
            if s.encoding == "jsonschema":
                assert json.loads(s.data)["title"] == s.name


def expected_per_cut(path):
    """For each chunk: (end offset of the chunk record, messages in it), from the intact file."""
    out = []
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return out


def test_truncation_at_many_offsets(tmp_path):
    path = tmp_path / "full.mcap"
    write_sample_log(path, n=600, flush_interval_s=0.02)
    data = path.read_bytes()
    full = [(m.topic, m.log_time_ns, m.raw) for m in open_log(path).messages()]
    chunks = expected_per_cut(path)
    assert len(chunks) >= 20
    first_chunk = chunks[0][0]
    rng = np.random.default_rng(0)
    cuts = set(rng.integers(9, len(data) - 1, 150).tolist())
    for end, _ in chunks[:6]:  # around chunk boundaries
        cuts.update({end - 1, end, end + 1, end + 9})
    cuts.update(range(9, 200, 13))
    cut_path = tmp_path / "cut.mcap"
    for cut in sorted(cuts):
        cut_path.write_bytes(data[:cut])
        log = open_log(cut_path)
        assert not log.complete, cut
        got = [(m.topic, m.log_time_ns, m.raw) for m in log.messages()]
        expect = sum(n for end, n in chunks if end <= cut)
        assert len(got) == expect == log.message_count, (cut, len(got), expect)
        assert log.problem.startswith(f"truncated: {expect} messages recoverable"), log.problem
        # only whole, valid messages: exactly the intact file's, in log-time order, all decodable
        assert sorted(got, key=lambda g: g[1]) == got
        assert set(got) <= set(full)
        for m in log.messages():
            m.data  # noqa: B018 - decodes (raises RecordingError on a damaged message)
        if cut > first_chunk:
            assert log.metadata["seed"] == 3 and log.attachments["bench.dbc"]
        log.close()
    with pytest.raises(RecordingError, match="not an MCAP file"):
        cut_path.write_bytes(data[:5])
        open_log(cut_path)


def test_split_by_size_and_duration(tmp_path):
    path = tmp_path / "split.mcap"
    rec = Recorder(path, metadata={"seed": 9}, attachments={"bench.dbc": b"x"}, split_s=1.0,
                   flush_interval_s=0.25, flush_thread=False)
    for i in range(3500):
        rec.write("/tension", {"i": i}, T0 + i / 1000)
    rec.close()
    assert rec.paths == [part_path(path, k) for k in range(len(rec.paths))] and len(rec.paths) == 4
    got = []
    for k, p in enumerate(rec.paths):
        log = open_log(p)
        assert log.complete and log.metadata["seed"] == 9 and log.attachments == {"bench.dbc": b"x"}
        assert log.metadata["recording"]["part"] == k
        assert log.duration_s <= 1.0 + 0.25
        got += [m.data["i"] for m in log.messages()]
    assert got == list(range(3500))
    whole = open_log(path, all_parts=True)
    assert [m.data["i"] for m in whole.messages()] == list(range(3500))
    assert whole.complete and whole.message_count == 3500 and whole.metadata["seed"] == 9
    assert whole.topics["/tension"].count == 3500 and whole.duration_s == pytest.approx(3.499)
    assert [m.data["i"] for m in whole.messages("/tension", start_s=T0 + 0.9, end_s=T0 + 1.1)] == \
        list(range(900, 1100))

    path2 = tmp_path / "bysize.mcap"
    rec = Recorder(path2, split_bytes=20_000, flush_interval_s=0.1, flush_thread=False)
    for i in range(5000):
        rec.write("/tension", {"i": i, "pad": "x" * 20}, T0 + i / 1000)
    rec.close()
    assert len(rec.paths) >= 2
    assert [m.data["i"] for p in rec.paths for m in open_log(p).messages()] == list(range(5000))


def test_recorder_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="flush_interval_s"):
        Recorder(tmp_path / "a.mcap", flush_interval_s=0)
    with pytest.raises(RecordingError, match="cannot read"):
        Recorder(tmp_path / "b.mcap", attachments={"x": tmp_path / "missing.dbc"})
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(RecordingError, match="cannot create"):
        Recorder(tmp_path / "file.txt" / "c.mcap")


def test_write_error_sets_error_and_calls_back(tmp_path):
    """An I/O error in the middle of a run (here: the stream fails) -> rec.error, on_error, data kept."""
    calls, other_thread_done = [], []

    def on_error(err):
        # the engine stops the motion here, which records through other threads: the
        # recorder's lock must not be held while the callback runs
        calls.append(err)
        th = threading.Thread(target=lambda: (rec.write("/x", {}, T0), other_thread_done.append(1)))
        th.start()
        th.join(5)

    path = tmp_path / "err.mcap"
    rec = Recorder(path, on_error=on_error, flush_interval_s=0.1, flush_thread=False)
    for i in range(1000):
        rec.write("/tension", {"i": i}, T0 + i / 1000)
    real = rec._stream

    class Failing(io.RawIOBase):
        def write(self, b):
            raise OSError(28, "No space left on device")

        def tell(self):
            return real.tell()

        def flush(self):
            raise OSError(28, "No space left on device")

    real.flush()
    rec._stream = Failing()
    rec._writer._Writer__stream = rec._stream
    for i in range(1000, 1500):
        rec.write("/tension", {"i": i}, T0 + i / 1000)
    assert len(calls) == 1 and calls[0] is rec.error and other_thread_done == [1]
    assert "No space left" in str(rec.error) and "kept" in str(rec.error)
    dropped = rec.messages_dropped
    assert dropped > 0
    rec.close()
    real.close()
    log = open_log(path)
    got = [m.data["i"] for m in log.messages()]
    assert got == list(range(len(got))) and len(got) >= 900
    with pytest.raises(RecordingError):
        with Recorder(tmp_path / "ctx.mcap", flush_thread=False) as r2:
            r2._fail(OSError(5, "Input/output error"))


def test_annotation_groups_travel_in_one_message(tmp_path):
    path = tmp_path / "ann.mcap"
    groups = [{"points_px": [(1.0, 2.0), (3.0, 4.0)], "labels": ["0", "1"], "color": (0.1, 0.9, 0.2, 1.0),
               "lines_px": [(1.0, 2.0), (3.0, 4.0)]},
              {"points_px": [(9.0, 9.0)], "labels": ["too small"], "color": (1.0, 0.15, 0.1, 1.0),
               "lines_px": None}]
    with Recorder(path, flush_thread=False) as rec:
        rec.write_annotation_groups("/camera/annotations", T0, groups)
    (m,) = open_log(path).messages()
    assert m.schema == "foxglove.ImageAnnotations"
    ann = m.data
    assert [len(p.points) for p in ann.points] == [2, 2, 1]  # points, centreline, rejected
    assert ann.points[1].type == ann.points[1].LINE_STRIP
    assert [t.text for t in ann.texts] == ["0", "1", "too small"]
    assert ann.points[2].outline_color.r == pytest.approx(1.0)


def test_foreign_unchunked_and_lz4_files(tmp_path):
    from mcap.writer import CompressionType, Writer

    for name, kw in {"unchunked": {"use_chunking": False}, "lz4": {"compression": CompressionType.LZ4},
                     "plain": {"compression": CompressionType.NONE}}.items():
        path = tmp_path / f"{name}.mcap"
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=200, **kw)
            w.start("", "other tool")
            sid = w.register_schema("x", "jsonschema", b"{}")
            cid = w.register_channel("/x", "json", sid)
            for i in range(100):
                w.add_message(cid, int((T0 + i / 10) * 1e9), json.dumps({"i": i}).encode(), 0)
            w.finish()
        log = open_log(path)
        assert log.complete and log.problem is None, name
        assert [m.data["i"] for m in log.messages()] == list(range(100)), name
        assert [m.data["i"] for m in log.messages(start_s=T0 + 5, end_s=T0 + 6)] == list(range(50, 60))


def test_corrupt_chunk_is_reported_and_recover_keeps_the_rest(tmp_path, sample):
    from bench.record.recover import recover

    path, _ = sample
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        idx = make_reader(f).get_summary().chunk_indexes
    victim = idx[len(idx) // 2]
    data[victim.chunk_start_offset + victim.chunk_length - 40] ^= 0xFF  # inside the compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    log = open_log(bad)
    with pytest.raises(RecordingError, match=f"chunk at byte {victim.chunk_start_offset} is corrupt"):
        for _ in log.messages():
            pass
    res = recover(bad, tmp_path / "fixed.mcap")
    assert res.problem is not None and ("CRC" in res.problem or "Zstd" in res.problem), res.problem
    fixed = open_log(tmp_path / "fixed.mcap")
    assert fixed.complete
    # recover skips the damaged chunk and keeps every other one (it used to stop there)
    per_chunk = expected_per_cut(path)
    lost = [n for end, n in per_chunk if end == victim.chunk_start_offset + victim.chunk_length]
    assert fixed.message_count == res.messages == sum(n for _, n in per_chunk) - lost[0] > 0
    assert any(f"byte {victim.chunk_start_offset}" in d for d in res.dropped)


def test_log_message_contract_constructor():
    m = LogMessage("/tension", T0 + 1.5, {"force_n": 2.0}, "bench.ForceSample")
    assert (m.topic, m.t_s, m.data, m.schema) == ("/tension", T0 + 1.5, {"force_n": 2.0}, "bench.ForceSample")
    assert m.log_time_ns == round((T0 + 1.5) * 1e9)


@pytest.mark.parametrize("truncated", [False, True])
def test_interleaved_iterators_on_one_reader(sample, tmp_path, truncated):
    """A replay bus and a replay camera iterate the same LogReader at once."""
    path, _ = sample
    if truncated:
        data = path.read_bytes()
        path = tmp_path / "cut.mcap"
        path.write_bytes(data[: len(data) * 3 // 4])
    log = open_log(path)
    alone_a = [m.log_time_ns for m in log.messages("/loadcells/lc0")]
    alone_b = [m.log_time_ns for m in log.messages("/camera/image")]
    a, b = log.messages("/loadcells/lc0"), log.messages("/camera/image")
    got_a, got_b = [], []
    for x in a:
        got_a.append(x.log_time_ns)
        if len(got_a) % 50 == 0:
            y = next(b, None)
            if y is not None:
                got_b.append(y.log_time_ns)
    got_b += [y.log_time_ns for y in b]
    assert got_a == alone_a and got_b == alone_b and len(alone_b) > 3


def test_bad_times_are_clear_errors(tmp_path):
    with Recorder(tmp_path / "t.mcap", flush_thread=False) as rec:
        for bad in (math.nan, None, -1.0, math.inf):
            with pytest.raises(ValueError, match="t_s must be"):
                rec.write("/x", {}, bad)
        with pytest.raises(ValueError, match="t_s must be"):
            rec.write_can(can.Message(timestamp=math.nan), "can0", "rx")
        with pytest.raises(ValueError, match="direction must be"):
            rec.write_can(can.Message(timestamp=T0), "can0", "up")
        rec.write("/x", {"ok": True}, T0)
    assert [m.data for m in open_log(tmp_path / "t.mcap").messages()] == [{"ok": True}]


def test_concurrent_writers(tmp_path):
    """Receive threads (python-can Notifiers) and the engine write at the same time."""
    path = tmp_path / "threads.mcap"
    rec = Recorder(path, flush_interval_s=0.05)
    n = 5000

    def frames():
        for i in range(n):
            msg = can.Message(timestamp=T0 + i * 1e-4, arbitration_id=1, data=i.to_bytes(4, "little"))
            rec.write_can(msg, "can0", "rx")

    def samples():
        for i in range(n):
            rec.write("/tension", {"i": i}, T0 + i * 1e-4)

    threads = [threading.Thread(target=frames), threading.Thread(target=samples)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    rec.close()
    assert rec.error is None
    log = open_log(path)
    assert [m.data["i"] for m in log.messages("/tension")] == list(range(n))
    got = sorted(int.from_bytes(f.data, "little") for f in log.can_frames())
    assert got == list(range(n))
