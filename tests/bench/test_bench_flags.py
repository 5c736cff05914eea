"""One rule for the bench flags of every command (docs/contracts.md "Backend modes"), checked over
every command that takes them, and a backend mode added as one class + one registry line."""

from __future__ import annotations

import argparse
import sys
import textwrap

import pytest

from bench.backends import modes as registry
from bench.backends.compose import open_bench
from bench.backends.modes import BACKENDS, add_bench_arguments, bench_config, bench_mode
from bench.cli import build_parser, main
from common.errors import ConfigError
from drivers.config import DRIVERS_DIR, SIM_CONFIG_PATH

HW = str(DRIVERS_DIR / "bench.example.toml")
#: every command with bench flags → its other required arguments (a new command must be added here)
COMMANDS = {
    "run": ["spring-calibration"],
    "demo": [],
    "sweep": ["spring-calibration", "--out", "x"],
    "devices": [],
    "jog": ["rod_1", "--to", "1"],
    "tare": ["tip"],
    "dbc": ["-o", "x.dbc"],
    "layout": [],
}


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _parse(command: str, *flags: str) -> argparse.Namespace:
    return build_parser().parse_args([command, *COMMANDS[command], *flags])


#: commands that read a bench config's file without opening any bench (`bench experiments NAME
#: --config FILE`: the robot-bound values on that config's [robot]): --config, but no mode flag
CONFIG_ONLY = {"experiments"}


def test_every_command_with_bench_flags_is_checked_here():
    with_flags = {name for name, p in _subparsers().items() if "bench_modes" in p._defaults}
    assert with_flags == set(COMMANDS)
    for name, p in _subparsers().items():   # --sim / --config are nowhere else
        if name not in COMMANDS:
            opts = {o for a in p._actions for o in a.option_strings}
            flags = {"--sim", "--sim-config", "--replay"} | (set() if name in CONFIG_ONLY else {"--config"})
            assert not opts & flags, name


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_the_one_rule(command):
    modes = _parse(command).bench_modes
    default = _parse(command).bench_default
    if "sim" in modes:   # --sim: the simulated bench; --sim --config FILE: FILE's devices, simulated
        assert bench_mode(_parse(command, "--sim")).name == "sim"
        assert bench_config(_parse(command, "--sim")).path == SIM_CONFIG_PATH
        args = _parse(command, "--sim", "--config", HW)
        assert bench_mode(args).name == "sim" and str(bench_config(args).path) == HW
    # --config FILE alone: the hardware of FILE (a simulation-only command: FILE simulated)
    args = _parse(command, "--config", HW)
    assert bench_mode(args).name == ("hardware" if "hardware" in modes else default)
    assert str(bench_config(args).path) == HW
    # no flag: the command's default mode, or an error naming the choices
    if default is None:
        with pytest.raises(ConfigError, match="no bench given: --config FILE for hardware(, | or )--sim for "
                                              "the simulated bench"):
            bench_mode(_parse(command))
    else:
        assert bench_mode(_parse(command)).name == default
    # a simulation option without the simulated bench is an error, not ignored
    opts = {o for a in _subparsers()[command]._actions for o in a.option_strings}
    if "--seed" in opts and "hardware" in modes:
        with pytest.raises(ConfigError, match=r"--seed only applies to the simulated bench \(--sim\)"):
            bench_mode(_parse(command, "--config", HW, "--seed", "3"))
    if "replay" not in modes:
        assert "--replay" not in opts
    with pytest.raises(ConfigError, match="not found"):
        bench_config(_parse(command, "--config", "/nonexistent/bench.toml"))


def test_mode_flags_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as ei:
        build_parser().parse_args(["devices", "--sim", "--replay", "x.mcap"])
    assert ei.value.code == 2 and "not allowed with argument" in capsys.readouterr().err


def test_bench_run_without_a_bench_opens_nothing(capsys, tmp_path):
    assert main(["run", "spring-calibration", "--out", str(tmp_path / "o")]) == 2
    assert "no bench given: --config FILE for hardware or --sim" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_devices_replays_a_recorded_log(tmp_path, capsys):
    """--replay LOG: the drivers on the traffic a log recorded, its own config by default."""
    from bench.running.runner import run_experiment

    out = run_experiment("spring-calibration", sim=True, demo=True, out_dir=tmp_path, progress=False,
                         interactive=False, overrides=["points=3"])
    capsys.readouterr()
    assert main(["devices", "--replay", str(out.log_path), "--listen-s", "2", "--json"]) in (0, 1)
    import json

    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["devices"]}
    assert rows["spring"]["frames"] > 0 and rows["spring"]["state"] != "no status"


def test_a_backend_mode_is_one_class_and_one_registry_line(tmp_path, monkeypatch):
    (tmp_path / "lab_mode.py").write_text(textwrap.dedent('''
        from bench.backends.modes import BackendMode, Flag
        from bench.backends.sim import SimMode

        class LabMode(BackendMode):
            """The simulated bench behind a lab's own flag (a stand-in for a served bench)."""
            name = "lab"
            summary = "the lab's bench"
            selector = Flag("--lab", dict(action="store_true", help="the lab's bench"))
            opened = []

            @classmethod
            def open(cls, config, args=None, *, hub=None):
                cls.opened.append(config.path)
                return SimMode.open(config, hub=hub, seed=0)
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(BACKENDS, "lab", ("lab_mode", "LabMode"))   # the one line
    p = argparse.ArgumentParser()
    add_bench_arguments(p, modes=("hardware", "sim", "lab"))
    args = p.parse_args(["--lab", "--config", HW])
    assert bench_mode(args).name == "lab" and "--lab" in p.format_help()
    rig = open_bench(SIM_CONFIG_PATH, mode="lab")
    try:
        assert rig.sim is not None and sys.modules["lab_mode"].LabMode.opened == [SIM_CONFIG_PATH]
    finally:
        rig.close()
    with pytest.raises(ConfigError, match="unknown backend mode 'nope'"):
        registry.mode_class("nope")


def test_an_option_of_another_mode_is_refused_by_the_composition_root():
    with pytest.raises(ConfigError, match="open_bench\\(mode='hardware'\\): fixture is not an option"):
        open_bench(HW, mode="hardware", fixture="gccr")
