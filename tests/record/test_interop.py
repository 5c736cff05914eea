"""Issue 13, "every MCAP readable, every export faithful": a log rewritten by the official
writer without repeated channels, exports that write nothing, ASC start times, .asc.gz imports,
imports and exports that fail leave existing files intact."""

from __future__ import annotations

import gzip
import random
import sys
from pathlib import Path

import can
import pytest
from mcap.reader import make_reader

sys.path.insert(0, str(Path(__file__).resolve().parent))

from mcap_rewrite import rewrite  # noqa: E402

from bench.cli import main as cli  # noqa: E402
from bench.record import Recorder, open_log  # noqa: E402

T0 = 1767225600.0


def can_log(path, t0=T0, n=200, seed=1):
    rnd = random.Random(seed)
    sent = []
    with Recorder(path, flush_thread=False, chunk_size=4096) as rec:
        t = t0
        for i in range(n):
            t = round(t + rnd.randint(50, 900) * 1e-6, 6)
            m = can.Message(timestamp=t, arbitration_id=0x281 + i % 3, is_extended_id=False,
                            data=bytes(rnd.randint(0, 255) for _ in range(8)), channel="can0",
                            is_rx=i % 5 != 0)
            rec.write_can(m, "can0", "rx" if m.is_rx else "tx")
            rec.write("/tension", {"t_s": t, "force_n": i * 0.1}, t)
            sent.append(m)
    return sent


def rewrite_official(src, dst, **writer_kw):
    """src rewritten by the official `mcap` writer (schemas/channels only inside the chunks)."""
    rewrite(src, dst, chunk_size=2048, **writer_kw)


def test_log_rewritten_with_repeat_channels_false_yields_every_frame(tmp_path, capsys):
    sent = can_log(tmp_path / "a.mcap")
    b = tmp_path / "b.mcap"
    rewrite_official(tmp_path / "a.mcap", b, repeat_channels=False, repeat_schemas=False)
    with open(b, "rb") as f:
        assert not make_reader(f).get_summary().channels  # the case of the issue
    log = open_log(b)
    assert log.complete and log.message_count == open_log(tmp_path / "a.mcap").message_count
    frames = list(log.can_frames(directions=("rx", "tx")))
    assert [(f.timestamp, bytes(f.data)) for f in frames] == [(m.timestamp, bytes(m.data)) for m in sent]
    assert log.topics["/tension"].schema == "bench.ForceSample" or log.topics["/tension"].schema
    assert log.metadata["software"]["bench_version"]
    out = tmp_path / "b.blf"
    assert cli(["export", str(b), "--can", str(out)]) == 0
    assert len(list(can.LogReader(str(out)))) == len(sent)


def test_export_of_nothing_is_an_error_and_writes_no_file(tmp_path, capsys):
    path = tmp_path / "nocan.mcap"
    with Recorder(path, flush_thread=False) as rec:
        rec.write("/tension", {"t_s": T0, "force_n": 1.0}, T0)
    assert cli(["export", str(path), "--can", str(tmp_path / "x.asc")]) == 2
    assert "no CAN frames" in capsys.readouterr().err and not (tmp_path / "x.asc").exists()
    can_log(tmp_path / "c.mcap", n=20)
    assert cli(["export", str(tmp_path / "c.mcap"), "--can", str(tmp_path / "y.blf"), "--bus", "can7"]) == 2
    assert "no CAN frame" in capsys.readouterr().err and not (tmp_path / "y.blf").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp files left


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_round_trip_within_one_microsecond_for_random_start_times(tmp_path, suffix, capsys):
    rnd = random.Random(13)
    starts = [T0 + k * 3600 + ms / 1000 + rnd.randint(0, 999) * 1e-6
              for k, ms in enumerate([1, 5, 50, 99, 100, 999] + [rnd.randint(0, 999) for _ in range(4)])]
    for k, t0 in enumerate(starts):
        src = tmp_path / f"s{k}.mcap"
        sent = can_log(src, t0=t0, n=30, seed=k)
        side = tmp_path / f"s{k}{suffix}"
        back = tmp_path / f"b{k}.mcap"
        assert cli(["export", str(src), "--can", str(side)]) == 0
        assert cli(["import", str(side), "-o", str(back)]) == 0
        got = list(open_log(back).can_frames(directions=("rx", "tx")))
        assert len(got) == len(sent)
        worst = max(abs(g.timestamp - m.timestamp) for g, m in zip(got, sent))
        assert worst <= 1e-6 + 1e-9, (t0, worst)


def test_import_reads_gzip_compressed_logs(tmp_path, capsys):
    src = tmp_path / "s.mcap"
    sent = can_log(src, n=40)
    asc = tmp_path / "frames.asc"
    assert cli(["export", str(src), "--can", str(asc)]) == 0
    for name, mode in [("run.2026.asc.gz", "wt"), ("frames.blf.gz", "wb")]:
        plain = asc if name.endswith("asc.gz") else tmp_path / "frames.blf"
        if not plain.exists():
            assert cli(["export", str(src), "--can", str(plain)]) == 0
        gz = tmp_path / name
        with gzip.open(gz, mode) as f:
            f.write(plain.read_text() if "t" in mode else plain.read_bytes())
        out = tmp_path / f"{name}.mcap"
        assert cli(["import", str(gz), "-o", str(out)]) == 0, capsys.readouterr().err
        got = list(open_log(out).can_frames(directions=("rx", "tx")))
        assert [round(g.timestamp, 6) for g in got] == [round(m.timestamp, 6) for m in sent]


def test_failed_import_leaves_the_existing_log_intact(tmp_path, capsys):
    good = tmp_path / "existing.mcap"
    can_log(good, n=10)
    before = good.read_bytes()
    garbage = tmp_path / "garbage.asc"
    garbage.write_text("this is not\nan ASC file\n\x00\x01 at all\n")
    assert cli(["import", str(garbage), "-o", str(good), "--force"]) == 2   # even with --force
    err = capsys.readouterr().err
    assert "no CAN frames" in err and "Traceback" not in err
    assert good.read_bytes() == before and open_log(good).complete
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
