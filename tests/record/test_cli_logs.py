"""bench info / recover / export / import: output, and bad input -> clear message, non-zero exit."""

import json

import can
import pytest
from mcap.writer import Writer

from bench.cli import main as cli
from bench.record import Recorder, open_log
from common.errors import RecordingError

T0 = 1767225600.0


@pytest.fixture
def good_log(tmp_path):
    path = tmp_path / "good.mcap"
    with Recorder(path, metadata={"experiment": {"name": "stiffness", "params": {"load_n": 0.5}},
                                  "seed": 4}, attachments={"bench.dbc": b"VERSION \"\"\n"},
                  flush_thread=False) as rec:
        for i in range(1000):
            t = T0 + i / 100
            rec.write("/tension", {"t_s": t, "force_n": 1.0}, t)
            rec.write_can(can.Message(timestamp=t, arbitration_id=0x301, data=b"\0" * 6), "can0", "rx")
        rec.event("step_start", T0, step="load")
    return path


def foreign_log(path, encoding="cbor", schema_encoding="", schema_data=b""):
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("", "test")
        sid = w.register_schema("x.Thing", schema_encoding, schema_data) if schema_encoding else 0
        cid = w.register_channel("/thing", encoding, sid)
        for i in range(10):
            w.add_message(cid, int((T0 + i) * 1e9), b"\xa1\x01\x02", int((T0 + i) * 1e9))
        w.finish()


def test_info_on_a_complete_log(good_log, capsys):
    assert cli(["info", str(good_log)]) == 0
    out = capsys.readouterr().out
    assert "integrity:    intact" in out
    assert "/tension" in out and "1000 msgs" in out and "100.0 Hz" in out
    assert "/can/can0/rx" in out and "bench.CanFrameBatch (json)" in out
    assert "experiment:" in out and "stiffness" in out and "seed: 4" in out and "software:" in out
    assert "bench.dbc (" in out and "10.000 s" in out
    assert cli(["info", "--json", "--frames", str(good_log)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["integrity"] == "intact" and d["topics"]["/tension"]["count"] == 1000
    assert d["topics"]["/can/can0/rx"]["frames"] == 1000


def test_info_on_a_truncated_log(good_log, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    data = good_log.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    n = open_log(cut).message_count
    assert 0 < n < open_log(good_log).message_count
    assert cli(["info", str(cut)]) == 1
    cap = capsys.readouterr()
    assert f"integrity:    truncated: {n} messages recoverable" in cap.out
    assert "truncated" in cap.err
    out = tmp_path / "fixed.mcap"
    assert cli(["recover", str(cut), "-o", str(out)]) == 0
    assert f"recovered {n} messages" in capsys.readouterr().out
    assert cli(["info", str(out)]) == 0


@pytest.mark.parametrize("content, message", [
    (b"", "empty file"),
    (b"hello, this is text\n" * 10, "not an MCAP file"),
    (b"\x89MCAP", "not an MCAP file (too short"),
    (b"PK\x03\x04" + b"\0" * 100, "not an MCAP file"),
])
@pytest.mark.parametrize("command", ["info", "recover", "export"])
def test_not_an_mcap_file(tmp_path, capsys, content, message, command):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    argv = {"info": ["info", str(bad)], "recover": ["recover", str(bad), "-o", str(tmp_path / "o.mcap")],
            "export": ["export", str(bad), "--can", str(tmp_path / "o.blf")]}[command]
    assert cli(argv) == RecordingError.exit_code
    err = capsys.readouterr().err
    assert message in err and str(bad) in err and "Traceback" not in err


def test_missing_file_and_directory(tmp_path, capsys):
    assert cli(["info", str(tmp_path / "nope.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert cli(["info", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_unknown_message_encoding(tmp_path, capsys):
    path = tmp_path / "cbor.mcap"
    foreign_log(path, "cbor")
    assert cli(["info", str(path)]) == 1
    cap = capsys.readouterr()
    assert "unknown message encoding 'cbor'" in cap.out and "/thing" in cap.err
    log = open_log(path)
    assert log.complete and "/thing" in log.undecodable
    msgs = list(log.messages())
    assert len(msgs) == 10 and msgs[0].raw == b"\xa1\x01\x02"  # a partial read: kept raw
    with pytest.raises(RecordingError, match="cannot decode the messages on /thing"):
        msgs[0].data  # noqa: B018


def test_unknown_schema_encoding_and_broken_protobuf(tmp_path, capsys):
    p1 = tmp_path / "schema.mcap"
    foreign_log(p1, "json", "yaml-schema", b"a: 1")
    assert cli(["info", str(p1)]) == 1
    assert "unknown schema encoding 'yaml-schema'" in capsys.readouterr().out
    p2 = tmp_path / "proto.mcap"
    foreign_log(p2, "protobuf", "protobuf", b"\x0a\xff garbage")
    log = open_log(p2)
    assert "/thing" in log.undecodable and "cannot be loaded" in log.problem
    with pytest.raises(RecordingError):
        next(iter(log.messages())).data  # noqa: B018


def test_bad_json_message_is_a_clear_error(tmp_path):
    path = tmp_path / "badjson.mcap"
    foreign_log(path, "json")
    m = next(iter(open_log(path).messages()))
    with pytest.raises(RecordingError, match="not valid JSON"):
        m.data  # noqa: B018


def test_export_and_import_bad_arguments(good_log, tmp_path, capsys):
    assert cli(["export", str(good_log)]) == 2
    assert "nothing to do" in capsys.readouterr().err
    assert cli(["export", str(good_log), "--can", str(tmp_path / "x.xyz")]) == 2
    assert "unsupported CAN log format '.xyz'" in capsys.readouterr().err
    assert cli(["import", str(tmp_path / "none.asc"), "-o", str(tmp_path / "o.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.blf"
    junk.write_bytes(b"not a blf file at all" * 10)
    assert cli(["import", str(junk), "-o", str(tmp_path / "o.mcap")]) == 2
    assert "not a readable .blf log" in capsys.readouterr().err
    assert cli(["import", str(junk), "-o", str(tmp_path / "o.txt")]) == 2
    assert "must end in .mcap" in capsys.readouterr().err
    assert cli(["recover", str(good_log), "-o", str(good_log)]) == 2
    assert "is the input" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["info", "recover", "export", "import"])
def test_every_command_has_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        cli([name, "--help"])
    assert exc.value.code == 0
    assert f"usage: bench {name}" in capsys.readouterr().out


def test_info_and_export_of_a_split_recording(tmp_path, capsys):
    path = tmp_path / "split.mcap"
    rec = Recorder(path, split_s=1.0, flush_interval_s=0.25, flush_thread=False)
    for i in range(2500):
        rec.write("/tension", {"force_n": i * 0.01}, T0 + i / 1000)
    rec.close()
    assert len(rec.paths) == 3
    assert cli(["info", "--all-parts", str(path)]) == 0
    out = capsys.readouterr().out
    assert "parts:        3" in out and "2500 msgs" in out
    assert cli(["export", "--all-parts", str(path), "--csv", str(tmp_path / "csv")]) == 0
    assert len((tmp_path / "csv" / "tension.csv").read_text().splitlines()) == 2501
