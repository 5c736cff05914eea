"""python-can interop: MCAP <-> asc/blf round trips, can.Logger / can.LogReader, CSV export."""

import csv
import random
from importlib.metadata import entry_points

import can
import pytest

from bench.cli import main as cli
from bench.record import Recorder, open_log

T0 = 1767225600.0 + 0.123456


def frames(n=1500, seed=3):
    """Mixed traffic on two buses: classic and FD (BRS, ESI), 11/29-bit ids, rx/tx, error and
    remote frames; hardware-style timestamps on whole microseconds."""
    rnd = random.Random(seed)
    t = T0
    out = []
    for i in range(n):
        t = round(t + rnd.randint(40, 400) * 1e-6, 6)
        fd = i % 10 == 0
        ext = i % 3 == 0
        bus = "can0" if i % 2 else "can1"
        if i == 500:
            m = can.Message(timestamp=t, is_error_frame=True, arbitration_id=0, dlc=0, channel=bus,
                            is_rx=True)
        elif i == 600:
            m = can.Message(timestamp=t, is_remote_frame=True, arbitration_id=0x123, is_extended_id=False,
                            dlc=4, channel=bus, is_rx=False)
        else:
            size = 64 if fd else rnd.randint(0, 8)
            m = can.Message(timestamp=t, arbitration_id=rnd.randint(0, 0x1FFFFFFF if ext else 0x7FF),
                            is_extended_id=ext, is_fd=fd, bitrate_switch=fd and i % 20 == 0,
                            error_state_indicator=fd and i % 30 == 0,
                            data=bytes(rnd.randint(0, 255) for _ in range(size)), is_rx=i % 4 != 0,
                            channel=bus)
        out.append(m)
    return out


def key(m):
    return (round(m.timestamp * 1e6), m.arbitration_id, bytes(m.data), m.dlc, m.is_extended_id,
            m.is_remote_frame, m.is_error_frame, m.is_fd, m.bitrate_switch, m.error_state_indicator, m.is_rx,
            str(m.channel))


@pytest.fixture(scope="module")
def can_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("canio") / "frames.mcap"
    sent = frames()
    with Recorder(path, flush_thread=False) as rec:
        for m in sent:
            rec.write_can(m, m.channel, "rx" if m.is_rx else "tx")
    return path, sent


def test_mcap_keeps_every_frame_property(can_log):
    path, sent = can_log
    back = list(open_log(path).can_frames(directions=("rx", "tx")))
    assert [key(m) for m in back] == [key(m) for m in sent]
    assert [m.timestamp for m in back] == [m.timestamp for m in sent]  # bit for bit


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_round_trip_through_asc_and_blf(can_log, tmp_path, suffix, capsys):
    path, sent = can_log
    side = tmp_path / f"frames{suffix}"
    assert cli(["export", str(path), "--can", str(side)]) == 0
    again = tmp_path / "again.mcap"
    assert cli(["import", str(side), "-o", str(again)]) == 0
    assert f"imported {len(sent)} frames" in capsys.readouterr().out
    back = list(open_log(again).can_frames(directions=("rx", "tx")))
    assert [key(m) for m in back] == [key(m) for m in sent]
    # and the side file itself, read by python-can (ASC: absolute timestamps)
    if suffix == ".asc":
        reader = can.ASCReader(str(side), relative_timestamp=False)
    else:
        reader = can.LogReader(str(side))
    direct = list(reader)
    assert [key(m)[:-1] for m in direct] == [key(m)[:-1] for m in sent]


def test_export_one_bus_and_direction(can_log, tmp_path):
    path, sent = can_log
    out = tmp_path / "rx0.blf"
    assert cli(["export", str(path), "--can", str(out), "--bus", "can0", "--direction", "rx"]) == 0
    got = list(can.LogReader(str(out)))
    want = [m for m in sent if m.channel == "can0" and m.is_rx]
    assert [key(m)[:-1] for m in got] == [key(m)[:-1] for m in want]


def test_python_can_logger_and_logreader(tmp_path):
    assert ".mcap" in {e.name for e in entry_points(group="can.io.message_writer")}
    assert ".mcap" in {e.name for e in entry_points(group="can.io.message_reader")}
    path = tmp_path / "pycan.mcap"
    sent = frames(300, seed=5)
    with can.Logger(str(path)) as logger:
        for m in sent:
            logger(m)
    back = list(can.LogReader(str(path)))
    assert [key(m) for m in back] == [key(m) for m in sent]
    # through a Notifier on the virtual bus, like `python -m can.logger`
    path2 = tmp_path / "notifier.mcap"
    with can.Bus(interface="virtual", channel="rec-t", receive_own_messages=False) as rx, \
            can.Bus(interface="virtual", channel="rec-t", preserve_timestamps=True) as tx:
        logger = can.Logger(str(path2))
        for m in sent[:50]:
            tx.send(m)
        got = [rx.recv(1.0) for _ in range(50)]
        for m in got:
            logger(m)
        logger.stop()
    assert [key(m)[:-1] for m in can.LogReader(str(path2))] == [key(m)[:-1] for m in got]


def test_csv_export_of_decoded_topics(tmp_path):
    path = tmp_path / "dec.mcap"
    with Recorder(path, flush_thread=False) as rec:
        for i in range(50):
            t = T0 + i * 0.01
            rec.write("/loadcells/lc0", {"t_s": t, "force_n": i * 0.5, "flags": {"tared": True}}, t)
            rec.write("/actuators/a1/state", {"t_s": t, "position_mm": i * 1.0, "moving": i < 40}, t)
            rec.write_can(can.Message(timestamp=t, arbitration_id=1, data=b"\x01"), "can0", "rx")
        rec.write_image("/camera/image", T0, b"\xff\xd8", "jpeg")
    out = tmp_path / "csv"
    assert cli(["export", str(path), "--csv", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["actuators_a1_state.csv", "loadcells_lc0.csv"]
    rows = list(csv.DictReader(open(out / "loadcells_lc0.csv")))
    assert len(rows) == 50 and list(rows[0]) == ["t_s", "force_n", "flags.tared"]
    assert float(rows[7]["force_n"]) == 3.5 and float(rows[7]["t_s"]) == pytest.approx(T0 + 0.07, abs=1e-9)


def test_csv_can_export_keeps_ids_data_and_exact_timestamps(can_log, tmp_path, capsys):
    path, sent = can_log
    out = tmp_path / "frames.csv"
    assert cli(["export", str(path), "--can", str(out)]) == 0
    assert "does not store is_fd" in capsys.readouterr().out
    got = list(can.LogReader(str(out)))
    assert [(m.timestamp, m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_error_frame)
            for m in got] == \
        [(m.timestamp, m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_error_frame) for m in sent]
