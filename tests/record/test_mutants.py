"""Corrupt and hostile logs: a few hundred seeded mutants of a small recorded run log
through every log command (info, recover, replay, export) — no traceback, no hang, never
"complete" on a file that differs from the original; crafted logs: deeply nested JSON, a chunk
uncompressed_size >= 2^63, huge length fields, duplicated chunks, hostile topic names."""

from __future__ import annotations

import contextlib
import io
import json
import random
import re
import struct
import sys
from pathlib import Path

import can
import pytest
from mcap.writer import Writer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from fakerig import FakeRig  # noqa: E402

from bench.cli import main as cli  # noqa: E402
from bench.record import Recorder, open_log  # noqa: E402
from bench.record.records import chunk_at, chunk_records, frame, records  # noqa: E402
from bench.running.runner import run_experiment  # noqa: E402

SHORT = {"points": 4, "settle_s": 0.1, "capture_s": 0.1}
#: a Python class name where a message should speak in words
CLASS_NAME = re.compile(r"\b[A-Z][a-z]+(?:[A-Z][a-z]+)*(?:Error|Exception)\b")
N_MUTANTS = 200


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("mut")

    class WithFrames(Recorder):
        """The fake rig records no CAN: a frame beside every message, so export --can has work."""

        def write(self, topic, payload, t_s):
            super().write(topic, payload, t_s)
            for k in range(1):
                self.write_can(can.Message(timestamp=t_s + k * 1e-4, arbitration_id=0x281 + k,
                                           data=bytes([k] * 8)), "can0", "rx")

    def small_chunks(path, metadata, attachments):
        return WithFrames(path, metadata=metadata, attachments=attachments, chunk_size=3000,
                          flush_thread=False)

    run_experiment("spring-calibration", rig=FakeRig(spring_k_n_per_m=43.0), out_dir=d, overrides=SHORT,
                   progress=False, recorder_factory=small_chunks)
    path = d / "spring-calibration.mcap"
    return path, path.read_bytes()


def layout(data: bytes) -> tuple[list, list]:
    """(record offsets, (offset, end) of chunks) of the intact file."""
    recs = list(records(data, 8, len(data) - 8))
    return [r.offset for r in recs], [(r.offset, r.end) for r in recs if r.op == 0x06]


def mutate(data: bytes, rnd: random.Random, offsets, chunks) -> tuple[str, bytes]:
    b = bytearray(data)
    kind = rnd.choice(["flip", "flip", "flip", "truncate", "garbage", "length", "chunk-size", "duplicate",
                       "insert"])
    if kind == "flip":
        for _ in range(rnd.randint(1, 3)):
            b[rnd.randrange(len(b))] ^= rnd.randint(1, 255)
    elif kind == "truncate":
        del b[rnd.randrange(8, len(b) - 1):]
    elif kind == "garbage":
        at = rnd.randrange(len(b))
        n = rnd.randint(1, 300)
        b[at:at + n] = bytes(rnd.randrange(256) for _ in range(min(n, len(b) - at)))
    elif kind == "length":
        at = rnd.choice(offsets)
        b[at + 1:at + 9] = struct.pack("<Q", rnd.choice([2**63, 2**64 - 1, 2**32, len(b) * 2, 0]))
    elif kind == "chunk-size":  # uncompressed_size (after start and end times) of one chunk
        at = rnd.choice(chunks)[0]
        b[at + 25:at + 33] = struct.pack("<Q", rnd.choice([2**63, 2**63 + 7, 2**64 - 1, 1 << 40]))
    elif kind == "duplicate":
        s, e = rnd.choice(chunks)
        b[e:e] = data[s:e]
    else:
        at = rnd.randrange(8, len(b))
        b[at:at] = bytes(rnd.randrange(256) for _ in range(rnd.randint(1, 64)))
    return kind, bytes(b)


_PARSER = []


def run_cli(argv) -> tuple[int, str]:
    """`bench ARGV` in this process (the parser built once: building it is most of a call's time)."""
    import bench.cli

    if not _PARSER:
        _PARSER.append(bench.cli.build_parser())
    out, err = io.StringIO(), io.StringIO()
    saved = bench.cli.build_parser
    bench.cli.build_parser = lambda: _PARSER[0]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = cli(argv)
    finally:
        bench.cli.build_parser = saved
    return rc, out.getvalue() + err.getvalue()


@pytest.mark.timeout(300)   # 200 mutants through five commands: ~25 s on a quiet 2-core machine
def test_seeded_mutants_through_every_log_command(run_log, tmp_path):
    path, data = run_log
    offsets, chunks = layout(data)
    assert len(chunks) >= 5
    rnd = random.Random(2026)
    kinds: dict[str, int] = {}
    partial = {True: 0, False: 0}
    for i in range(N_MUTANTS):
        kind, mutant = mutate(data, rnd, offsets, chunks)
        if mutant == data:
            continue
        kinds[kind] = kinds.get(kind, 0) + 1
        m = tmp_path / f"m{i}.mcap"
        m.write_bytes(mutant)
        where = f"mutant {i} ({kind})"
        try:
            rc, text = run_cli(["info", str(m)])
            assert rc in (1, 2), (where, rc, text)
            assert "integrity:    complete" not in text, (where, text)
            rc, text = run_cli(["recover", str(m), "-o", str(tmp_path / f"r{i}.mcap")])
            assert rc in (0, 2), (where, text)
            if rc == 0:
                assert open_log(tmp_path / f"r{i}.mcap").complete
                assert "the source was complete" not in text, (where, text)
            # a damaged log is never scored (exit 2, nothing written, said in words)
            rc, text = run_cli(["replay", str(m), "--out", str(tmp_path / f"p{i}"), "--jobs", "1"])
            assert rc == 2, (where, rc, text)
            assert not (tmp_path / f"p{i}").exists() and not CLASS_NAME.search(text), (where, text)
            if i % 4 == 0 and (tmp_path / f"r{i}.mcap").exists():   # what recover kept: partial, never a pass
                rc, text = run_cli(["replay", str(tmp_path / f"r{i}.mcap"), "--out", str(tmp_path / f"q{i}"),
                                    "--jobs", "1"])
                assert rc in (0, 1, 2), (where, text)
                for f in (tmp_path / f"q{i}").glob("*.scores.json"):
                    scores = json.loads(f.read_text())
                    partial[scores.get("partial") is not None] += 1
                    assert scores.get("partial") and scores["verdict"] != "pass", (where, scores)
            rc, text = run_cli(["export", str(m), "--can", str(tmp_path / f"e{i}.blf"),
                                "--csv", str(tmp_path / f"c{i}")])
            assert rc in (0, 2), (where, text)
            if rc == 2:   # an export that fails writes nothing
                assert not (tmp_path / f"e{i}.blf").exists() and not (tmp_path / f"c{i}").exists(), where
        except AssertionError:
            raise
        except BaseException as exc:  # a traceback: what the issue forbids
            raise AssertionError(f"{where}: {type(exc).__name__}: {exc}") from exc
        assert "Traceback" not in text
        for p in tmp_path.iterdir():
            assert not p.name.endswith(".tmp") and ".tmp." not in p.name, (where, p.name)
        m.unlink()
    assert len(kinds) == 7 and sum(kinds.values()) > 170, kinds
    assert partial[True] > 5 and partial[False] == 0, partial    # recovered logs were scored, as partial


def test_info_verifies_chunks_and_names_what_is_corrupt(run_log, tmp_path, capsys):
    path, data = run_log
    _, chunks = layout(data)
    s, e = chunks[2]
    b = bytearray(data)
    b[e - 20] ^= 0x40  # inside the compressed records of chunk 3: the summary alone looks fine
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(b))
    assert cli(["info", str(bad)]) == 1
    out = capsys.readouterr()
    assert f"corrupt: the chunk at byte {s} is corrupt" in out.out and "bench recover" in out.err
    assert cli(["info", "--no-verify", str(bad)]) == 0  # trusting the summary: what the old info said
    capsys.readouterr()
    # recover skips that chunk only and says so
    assert cli(["recover", str(bad), "-o", str(tmp_path / "fixed.mcap")]) == 0
    text = capsys.readouterr().out
    assert f"dropped: the chunk at byte {s}" in text
    full, fixed = open_log(path).message_count, open_log(tmp_path / "fixed.mcap").message_count
    assert 0.5 * full < fixed < full


def test_duplicated_chunk_is_counted_once(run_log, tmp_path, capsys):
    path, data = run_log
    _, chunks = layout(data)
    s, e = chunks[1]
    dup = tmp_path / "dup.mcap"
    dup.write_bytes(data[:e] + data[s:e] + data[e:])
    log = open_log(dup)
    assert log.message_count == open_log(path).message_count and not log.complete
    assert f"a duplicate of the chunk at byte {s}" in log.problem
    topics = {t: i.count for t, i in open_log(path).topics.items()}
    assert {t: i.count for t, i in log.topics.items()} == topics
    assert cli(["export", str(dup), "--csv", str(tmp_path / "csv")]) == 0
    rows = len((tmp_path / "csv" / "events.csv").read_text().splitlines()) - 1
    assert rows == topics["/events"]


def hostile_log(path, *, metadata=None, topic="/tension", payload=b'{"force_n": 1.0}', n=3):
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("", "hostile")
        for name, value in (metadata or {}).items():
            w.add_metadata(name, {"json": value})
        cid = w.register_channel(topic, "json", 0)
        for i in range(n):
            w.add_message(cid, 1767225600_000_000_000 + i * 10**6, payload, 0)
        w.finish()


def test_deeply_nested_json_is_a_clear_error_everywhere(tmp_path):
    deep = "[" * 100_000 + "]" * 100_000
    p = tmp_path / "deep.mcap"
    hostile_log(p, metadata={"experiment": deep}, payload=deep.encode())
    for argv in (["info", str(p)], ["recover", str(p), "-o", str(tmp_path / "r.mcap")],
                 ["replay", str(p), "--out", str(tmp_path / "rp")],
                 ["export", str(p), "--csv", str(tmp_path / "csv")]):
        rc, text = run_cli(argv)
        assert rc in (1, 2) or argv[0] == "recover", (argv[0], text)
        assert "Traceback" not in text and "RecursionError" not in text
    rc, text = run_cli(["info", str(p)])
    assert "not valid JSON" in text
    nested = '{"a":' * 500 + "1" + "}" * 500  # parseable, deeper than any consumer should recurse
    q = tmp_path / "nested.mcap"
    hostile_log(q, payload=nested.encode())
    assert run_cli(["export", str(q), "--csv", str(tmp_path / "csv2")])[0] == 0


def test_chunk_uncompressed_size_beyond_2_63(run_log, tmp_path):
    path, data = run_log
    _, chunks = layout(data)
    for k, (s, _e) in enumerate(chunks[:3]):
        b = bytearray(data)
        b[s + 25:s + 33] = struct.pack("<Q", 2**63 + k)
        p = tmp_path / f"big{k}.mcap"
        p.write_bytes(bytes(b))
        rc, text = run_cli(["info", str(p)])
        assert rc == 1 and "claims" in text and "OverflowError" not in text, text
        rc, text = run_cli(["replay", str(p), "--out", str(tmp_path / "rp")])
        assert rc == 2 and "Traceback" not in text


def test_huge_length_fields_allocate_nothing(run_log, tmp_path):
    path, data = run_log
    offsets, _ = layout(data)
    for k, at in enumerate(offsets[:40]):
        b = bytearray(data)
        b[at + 1:at + 9] = struct.pack("<Q", 2**62 + k)
        p = tmp_path / "huge.mcap"
        p.write_bytes(bytes(b))
        log = open_log(p)
        assert not log.complete or log.verify(), at
        with pytest.raises(Exception) as exc:  # noqa: PT011 - checked below
            frame(bytes(b), at, len(b))
        assert "claims" in str(exc.value)


@pytest.mark.parametrize("topic", ["/a\x00b", "/x" * 200, "/\x1b[2Jclear", "/a/b", "/a_b", "/A_b"])
def test_hostile_topic_names_in_csv_export(tmp_path, topic, capsys):
    p = tmp_path / "t.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start("", "hostile")
        cids = [w.register_channel(t, "json", 0) for t in (topic, "/a/b", "/a_b")]
        for i in range(5):
            for k, cid in enumerate(cids):
                w.add_message(cid, 1767225600_000_000_000 + i, json.dumps({"v": i, "k": k}).encode(), 0)
        w.finish()
    out = tmp_path / "csv"
    assert cli(["export", str(p), "--csv", str(out)]) == 0
    text = capsys.readouterr().out
    assert "\x1b" not in text and "\x00" not in text
    files = sorted(out.iterdir())
    n_topics = len({topic, "/a/b", "/a_b"})
    assert len(files) == n_topics, [f.name for f in files]
    assert all(len(f.name.encode()) <= 200 and f.name.isprintable() for f in files)
    assert sum(len(f.read_text().splitlines()) - 1 for f in files) == 5 * 3


def test_csv_export_streams(tmp_path):
    import tracemalloc

    from bench.commands.export import export_csv

    peaks = []
    for n in (1000, 4000):
        p = tmp_path / f"s{n}.mcap"
        with Recorder(p, flush_thread=False) as rec:
            for i in range(n):
                t = 1767225600.0 + i * 1e-3
                rec.write("/tension", {"t_s": t, "force_n": i * 0.5, "raw": {"counts": i, "flags": [1]}}, t)
        with open_log(p) as log:
            tracemalloc.start()
            export_csv(log, tmp_path / f"csv{n}")
            peaks.append(tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
    assert peaks[1] < 1.5 * peaks[0] + 200_000, peaks  # 4x the rows, not 4x the memory


def stringly(v):
    """Every number of a decoded JSON value turned into a string (a well-formed, wrongly typed log)."""
    if isinstance(v, dict):
        return {k: stringly(x) for k, x in v.items()}
    if isinstance(v, list):
        return [stringly(x) for x in v]
    return "x" if isinstance(v, float) else v


def test_replay_of_wrong_value_types_is_a_recording_error(run_log, tmp_path):
    """A well-formed log whose messages have the wrong types: exit 2 with a clear message."""
    path, _ = run_log
    log = open_log(path)
    bad = tmp_path / "types.mcap"
    with Recorder(bad, metadata={k: v for k, v in log.metadata.items() if k not in ("software", "recording")},
                  flush_thread=False) as rec:
        for m in log.messages():
            d = m.data
            if isinstance(d, dict):
                rec.write(m.topic, stringly(d), m.t_s)
    rc, text = run_cli(["replay", str(bad), "--out", str(tmp_path / "rp")])
    assert rc == 2 and "Traceback" not in text, text
    assert "types.mcap" in text and "does not have the form" in text, text


def test_typed_access_names_topic_time_and_field():
    from bench.record import LogMessage
    from common.errors import RecordingError

    m = LogMessage("/tension", 2.5, {"force_n": True, "t_s": 2.5})
    assert m.typed(t_s=float) is m.data
    with pytest.raises(RecordingError, match=r"/tension at t=2.500000 s: field 'force_n' is bool, "
                                             "expected float"):
        m.typed(force_n=(float, int))
    with pytest.raises(RecordingError, match="field 'x' is missing"):
        m.typed(x=str)
    with pytest.raises(RecordingError, match="is a list, not an object"):
        LogMessage("/t", 0.0, [1]).typed()


def test_can_frames_of_wrong_types_are_a_recording_error(tmp_path):
    p = tmp_path / "c.mcap"
    hostile_log(p, topic="/can/can0/rx",
                payload=b'{"bus": "can0", "direction": "rx", "frames": [{"t_s": "x"}]}')
    from common.errors import RecordingError

    with pytest.raises(RecordingError, match="CAN"):
        list(open_log(p).can_frames())
    assert can  # python-can is what can_frames builds


def test_recover_resynchronises_after_broken_framing(run_log, tmp_path, capsys):
    """A chunk whose record length is destroyed: the scan finds the next intact chunk and goes on."""
    path, data = run_log
    _, chunks = layout(data)
    s, e = chunks[2]
    b = bytearray(data)
    b[s + 1:s + 9] = struct.pack("<Q", 2**63 + 5)
    bad = tmp_path / "framing.mcap"
    bad.write_bytes(bytes(b))
    log = open_log(bad)
    assert not log.complete and f"bytes {s}.." in log.problem
    lost = sum(1 for r in chunk_records(chunk_at(data, s, len(data))) if type(r) is tuple)
    total = open_log(path).message_count
    assert log.message_count == total - lost and lost > 0
    assert cli(["recover", str(bad), "-o", str(tmp_path / "fixed.mcap")]) == 0
    assert "dropped: bytes" in capsys.readouterr().out
    assert open_log(tmp_path / "fixed.mcap").message_count == total - lost


# -- crafted chunk indexes: the summary's CRC recomputed, so only the indexes themselves are wrong --
def _with_summary_crc(b: bytearray) -> bytes:
    """The footer's summary CRC made to match the (edited) summary section again."""
    import zlib

    foot = len(b) - 8 - 29                                   # the footer record before the closing magic
    summary_start = struct.unpack_from("<Q", b, foot + 9)[0]
    struct.pack_into("<I", b, foot + 25, zlib.crc32(b[summary_start:foot + 25]))
    return bytes(b)


def _chunk_indexes(data: bytes) -> list:
    return [r for r in records(data, 8, len(data) - 8) if r.op == 0x08]


def crafted_indexes(data: bytes) -> dict[str, bytes]:
    idx = _chunk_indexes(data)
    _, chunks = layout(data)
    out = {}
    b = bytearray(data)                  # index 1 points at chunk 0: chunk 1 unindexed, chunk 0 twice
    struct.pack_into("<Q", b, idx[1].offset + 9 + 16, chunks[0][0])
    out["pointing at another chunk"] = _with_summary_crc(b)
    b = bytearray(data)                  # index 2 points into the middle of chunk 2
    struct.pack_into("<Q", b, idx[2].offset + 9 + 16, chunks[2][0] + 7)
    out["pointing inside a chunk"] = _with_summary_crc(b)
    b = bytearray(data)                  # index 3 says its chunk is twice as long
    off = idx[3].offset + 9 + 24
    struct.pack_into("<Q", b, off, 2 * struct.unpack_from("<Q", b, off)[0])
    out["with a wrong length"] = _with_summary_crc(b)
    return out


def test_crafted_chunk_indexes_are_never_scored_or_half_exported(run_log, tmp_path):
    path, data = run_log
    assert len(_chunk_indexes(data)) >= 4
    for what, mutant in crafted_indexes(data).items():
        m = tmp_path / "crafted.mcap"
        m.write_bytes(mutant)
        rc, text = run_cli(["info", str(m)])
        assert rc in (1, 2) and "integrity:    intact" not in text, (what, text)
        out = tmp_path / f"rp-{len(what)}"
        rc, text = run_cli(["replay", str(m), "--out", str(out), "--jobs", "1"])
        assert rc == 2 and not out.exists(), (what, rc, text)
        assert "Traceback" not in text and not CLASS_NAME.search(text), (what, text)
        can_out, csv_out = tmp_path / f"e-{len(what)}.csv", tmp_path / f"c-{len(what)}"
        rc, text = run_cli(["export", str(m), "--can", str(can_out), "--csv", str(csv_out)])
        assert rc in (0, 2), (what, text)
        if rc == 2:
            assert not can_out.exists() and not csv_out.exists(), (what, text)
