"""One table of exit codes (bench/exit_codes.py), true for every command: every command has its row,
its --help ends with it, README.md and docs/logs.md hold the generated tables, and the commands exit
with the codes their rows name (each code a command lists is reached here, or in the test named)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from bench import exit_codes
from bench.cli import build_parser, main
from drivers.config import SIM_CONFIG_PATH

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--demo-params", "--param", "points=3", "--param", "settle_s=0.05", "--param", "capture_s=0.1"]


def silent_config(channel: str) -> str:
    """The simulated bench's devices as a hardware config on a virtual bus nobody else is on: no
    device ever answers (no IMU, camera or [sim] tables: only the CAN devices)."""
    text = SIM_CONFIG_PATH.read_text().split("\n[imu]")[0]
    return text.replace('channel = "continuum-bench-sim"', f'channel = "{channel}"')


def commands() -> dict:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices


def test_every_command_has_one_row_and_its_help_ends_with_it():
    cmds = commands()
    assert set(cmds) == set(exit_codes.COMMANDS)
    for name, p in cmds.items():
        text = " ".join(p.format_help().split())
        assert " ".join(exit_codes.epilog(name).split()) in text, name
        assert set(exit_codes.COMMANDS[name]) <= set(exit_codes.CODES), name


@pytest.mark.parametrize("doc, part", [("README.md", "codes"), ("docs/logs.md", "all")])
def test_the_documents_hold_the_generated_tables(doc, part):
    text = (ROOT / doc).read_text()
    m = re.search(r"<!-- BEGIN GENERATED: python -m bench.exit_codes --markdown[^>]*-->\n(.*?)"
                  r"<!-- END GENERATED -->", text, re.S)
    assert m, f"{doc}: no generated exit-code table"
    assert m.group(1).strip() == exit_codes.markdown(part).strip(), \
        f"{doc} is out of date: run `python -m bench.exit_codes --markdown {part if part != 'all' else ''}`"


def test_no_other_exit_code_tables_in_the_docs():
    """No hand-written 'Exit status: 0 ..., 1 ...' text left in a description or a document."""
    for p in [*ROOT.glob("docs/*.md"), ROOT / "README.md", *ROOT.glob("bench/commands/*.py")]:
        text = p.read_text()
        assert not re.search(r"Exit status:? \d", text), p


# -- the commands reach their codes ------------------------------------------------------------------
@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """Files the commands need: a finished run's log, a silent hardware config, a jamming sim config."""
    d = tmp_path_factory.mktemp("codes")
    cat = d / "cat.sqlite"
    run = d / "run"
    assert main(["run", "spring-calibration", "--sim", *SHORT, "--out", str(run), "--no-progress",
                 "--catalog", str(cat)]) == 0
    silent = d / "silent.toml"
    silent.write_text(silent_config(f"nobody-codes-{id(d)}"))
    jam = d / "jam.toml"
    jam.write_text(SIM_CONFIG_PATH.read_text()
                   + '\n[[sim.faults]]\nkind = "jam"\ndevice = "spring"\nat_s = 3.0\n')
    estop = d / "estop.toml"
    estop.write_text(SIM_CONFIG_PATH.read_text() + '\n[[sim.faults]]\nkind = "estop"\nat_s = 0.1\n')
    jam_now = d / "jam-now.toml"
    jam_now.write_text(jam.read_text().replace("at_s = 3.0", "at_s = 0.2"))
    flat = d / "flat"      # a spring "calibration" over 1 µm: the data cannot identify k_s
    assert main(["run", "spring-calibration", "--sim", *SHORT, "--param", "extension_min_mm=5.0", "--param",
                 "extension_max_mm=5.001", "--out", str(flat), "--no-progress", "--catalog", str(cat)]) == 1
    return {"d": d, "log": str(run / "spring-calibration.mcap"), "silent": str(silent), "jam": str(jam),
            "estop": str(estop), "jam_now": str(jam_now), "flat": str(flat / "spring-calibration.mcap"),
            "cat": str(cat)}


def _cases(e):
    d = e["d"]
    cut = d / "cut.mcap"
    if not cut.exists():
        data = Path(e["log"]).read_bytes()
        cut.write_bytes(data[: len(data) // 2])
    run = ["run", "spring-calibration", "--sim", *SHORT, "--no-progress", "--catalog", e["cat"]]
    return [
        ("run", 0, [*run, "--out", str(d / "r0")]),
        ("run", 1, [*run, "--param", "tolerance_pct=0.001", "--out", str(d / "r1")]),
        ("run", 2, [*run, "--param", "points=-3"]),
        ("run", 3, ["run", "spring-calibration", "--config", e["jam"], "--sim", *SHORT[1:], "--demo-params",
                    "--no-progress", "--catalog", e["cat"], "--out", str(d / "r3")]),
        ("run", 4, ["run", "spring-calibration", "--config", e["silent"], "--non-interactive",
                    "--no-progress", "--catalog", e["cat"], "--out", str(d / "r4")]),
        ("devices", 0, ["devices", "--sim", "--listen-s", "0.2"]),
        ("devices", 2, ["devices", "--config", str(d / "none.toml")]),
        ("devices", 3, ["devices", "--sim", "--config", e["estop"], "--listen-s", "0.3"]),
        ("devices", 4, ["devices", "--config", e["silent"], "--listen-s", "0.2"]),
        ("jog", 0, ["jog", "spring", "--sim", "--velocity-mm-s", "1", "--duration-s", "0.3"]),
        ("jog", 2, ["jog", "nothing", "--sim", "--velocity-mm-s", "1", "--duration-s", "0.3"]),
        ("jog", 3, ["jog", "spring", "--sim", "--config", e["jam_now"], "--velocity-mm-s", "1",
                    "--duration-s", "1"]),
        ("jog", 4, ["jog", "spring", "--config", e["silent"], "--velocity-mm-s", "1", "--duration-s", "0.3"]),
        ("tare", 0, ["tare", "spring_cell", "--sim"]),
        ("tare", 2, ["tare", "nothing", "--sim"]),
        ("tare", 3, ["tare", "spring_cell", "--sim", "--config", e["estop"]]),
        ("tare", 4, ["tare", "tension", "--config", e["silent"]]),
        ("replay", 0, ["replay", e["log"], "--out", str(d / "rp0"), "--jobs", "1", "--catalog", e["cat"]]),
        ("replay", 1, ["replay", str(d / "r1" / "spring-calibration.mcap"), "--out", str(d / "rp1"), "--jobs",
                       "1", "--catalog", e["cat"]]),
        ("replay", 2, ["replay", str(cut), "--out", str(d / "rp2"), "--jobs", "1", "--catalog", e["cat"]]),
        ("fit", 0, ["fit", e["log"], "--model", "spring", "--params", "ks", "--catalog", e["cat"]]),
        ("fit", 1, ["fit", e["flat"], "--model", "spring", "--params", "ks", "--catalog", e["cat"]]),
        ("fit", 2, ["fit", e["log"], "--model", "spring", "--params", "nope"]),
        ("info", 0, ["info", e["log"]]),
        ("info", 1, ["info", str(cut)]),
        ("info", 2, ["info", str(d / "silent.toml")]),
        ("recover", 0, ["recover", str(cut), "-o", str(d / "fixed.mcap")]),
        ("recover", 2, ["recover", str(d / "silent.toml"), "-o", str(d / "x.mcap")]),
        ("export", 0, ["export", e["log"], "--can", str(d / "f.asc")]),
        ("export", 2, ["export", e["log"]]),
        ("import", 0, ["import", str(d / "f.asc"), "-o", str(d / "i.mcap")]),
        ("import", 2, ["import", str(d / "none.asc"), "-o", str(d / "j.mcap")]),
        ("dbc", 0, ["dbc", "--sim", "-o", str(d / "n.dbc")]),
        ("dbc", 2, ["dbc", "--sim", "-o", str(d / "n.txt")]),
        ("layout", 0, ["layout", "-o", str(d / "l.json")]),
        ("layout", 2, ["layout", "--config", str(d / "none.toml")]),
        ("report", 0, ["report", str(d / "r0")]),
        ("report", 2, ["report", str(d / "nowhere")]),
        ("plant-sensitivity", 0, ["plant-sensitivity", "notched-shape"]),
        ("plant-sensitivity", 2, ["plant-sensitivity", "spring-calibration"]),
        ("new", 0, ["new", "experiment", "hold-check", "--dir", str(d / "new")]),
        ("new", 2, ["new", "experiment", "friction", "--dir", str(d / "new2")]),
        ("experiments", 0, ["experiments"]),
        ("experiments", 2, ["experiments", "stifness"]),
        ("runs", 0, ["runs", "list", "--catalog", e["cat"]]),
        ("runs", 2, ["runs", "list", "--catalog", e["cat"], "--where", "verdcit=pass"]),
        ("vision", 2, ["vision", "calibrate", "--board", "checkerboard:9x6:25", "-o", str(d / "c.json"),
                       str(d / "none.png")]),
        ("view", 2, ["view", str(d / "missing.mcap")]),
        ("sweep", 2, ["sweep", "spring-calibration", "--out", str(d / "sw"), "--param", "nope=1:2:2"]),
        ("demo", 2, ["demo", "--out", str(d / "silent.toml" / "x")]),
        ("sim", 2, ["sim", "events", "--config", str(SIM_CONFIG_PATH)]),        # no [operator] channel
        ("sim", 4, ["sim", "status", "--control", f"127.0.0.1:{_closed_port()}"]),
    ]


#: codes reached by other tests (too slow or too involved to repeat here)
ELSEWHERE = {
    ("demo", 0): "tests/bench/test_demo_outputs.py", ("demo", 1): "tests/bench/test_demo_report.py",
    ("sweep", 0): "tests/runs/test_sweep.py", ("sweep", 1): "tests/runs/test_dask_faults.py",
    ("vision", 0): "tests/vision/test_cli.py", ("view", 0): "tests/live/test_view_cli.py",
    ("sim", 0): "tests/sitl/test_served_bench.py",
}


def _closed_port() -> int:
    """A loopback TCP port nobody listens on."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_commands_exit_with_the_codes_of_their_rows(env, capsys):
    seen = set()
    for cmd, code, argv in _cases(env):
        assert code in exit_codes.COMMANDS[cmd], (cmd, code)
        rc = main(argv)
        cap = capsys.readouterr()
        assert rc == code, (argv, rc, cap.err[-600:])
        assert "Traceback" not in cap.err, (argv, cap.err)
        seen.add((cmd, code))
    listed = {(cmd, code) for cmd, row in exit_codes.COMMANDS.items() for code in row
              if code not in (exit_codes.INTERNAL, exit_codes.SIGINT, exit_codes.SIGTERM)}
    assert listed - seen - set(ELSEWHERE) == set(), "a listed code no test reaches"


def test_a_bug_exits_70_with_its_traceback(monkeypatch, capsys):
    import bench.commands.info as info

    def bug(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(info, "run", bug)
    assert main(["info", "x.mcap"]) == exit_codes.INTERNAL
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError" in err and "internal error (a bug)" in err
