"""Bad bench configs, table-driven: each case is the shipped simulated config with one edit, the
message fragment the CLI must print and exit code 2 — never a traceback, never accepted.

The dry run (`bench run NAME --sim --config FILE --dry-run`) is the cheapest command that reads
a config the way a run does: whatever it accepts, `run` and `devices` accept too.
"""

from __future__ import annotations

import re

import pytest

from bench.cli import main
from drivers.config import SIM_CONFIG_PATH

BASE = SIM_CONFIG_PATH.read_text(encoding="utf-8")


def edited(table: str | None, line: str, *, replace: str | None = None) -> str:
    """The shipped sim config with `line` added to `[table]` (a new table if absent; None: the top
    of the file), or put in place of the line matching `replace`."""
    text = BASE
    if replace is not None:
        text, n = re.subn(replace, lambda _: line, text, count=1, flags=re.M)
        assert n == 1, replace
    elif table is None:
        text = line + "\n" + text
    elif table.startswith("[["):
        text += f"\n{table}\n{line}\n"
    elif re.search(header := rf"^\[{re.escape(table)}\]$", text, flags=re.M):
        text = re.sub(header, lambda m: f"{m.group(0)}\n{line}", text, count=1, flags=re.M)
    else:
        text += f"\n[{table}]\n{line}\n"
    return text


def run_dry(tmp_path, text: str, capsys, experiment: str = "spring-calibration") -> tuple[int, str]:
    path = tmp_path / "bench.toml"
    path.write_text(text, encoding="utf-8")
    code = main(["run", experiment, "--sim", "--config", str(path), "--dry-run", "--no-progress"])
    return code, capsys.readouterr().err


#: (id, table, line, replace, the fragment of the message)
CASES = [
    ("bus key typo", "buses.can0", "bitrat = 1_000_000", None,
     "[buses.can0] unknown key 'bitrat' (did you mean 'bitrate'?); valid keys: bitrate, can_filters, "
     "channel, interface, preserve_timestamps, protocol, receive_own_messages, rx_queue_size, "
     "sync_period_ms (the "
     "parameters of python-can's 'virtual' interface)"),
    ("bus key of another interface", "buses.can0", "f_clock = 80000000", None,
     "unknown key 'f_clock'; valid keys: "),
    ("empty interface", None, 'interface = ""', r'^interface = "virtual"',
     "[buses.can0] interface: must not be empty"),
    ("interface typo", None, 'interface = "virtul"', r'^interface = "virtual"',
     "interface: 'virtul' is not a python-can interface (did you mean 'virtual'?)"),
    ("misspelt required key", None, "max_sped_mm_s = 20.0", r"^max_speed_mm_s = 20\.0$",
     "[actuators.rod_1] unknown key 'max_sped_mm_s' (did you mean 'max_speed_mm_s'?); valid keys:"),
    ("unknown table", None, "[actuatorz.x]\nnode = 1", None,
     "top level: unknown key 'actuatorz' (did you mean 'actuators'?)"),
    ("camera key of the simulated camera", "camera", "fx = 900.0", None,
     "[camera] unknown key 'fx'; valid keys: base_axis_plane"),
    ("role with NUL", "actuators.spring", 'role = "a\\u0000b"', r'^role = "spring_stretch"$',
     "[actuators.spring] role: contains the control character U+0000 at position 1"),
    ("role with a newline", "actuators.spring", 'role = "a\\nb"', r'^role = "spring_stretch"$',
     "[actuators.spring] role: contains the control character U+000A"),
    ("role of 1000 bidi overrides", "actuators.spring", 'role = "' + "\\u202e" * 1000 + '"',
     r'^role = "spring_stretch"$', "[actuators.spring] role: is 1000 characters long; at most 64"),
    ("role of one bidi override", "actuators.spring", 'role = "x\\u202e"', r'^role = "spring_stretch"$',
     "[actuators.spring] role: contains the control character U+202E"),
    ("lead beyond any screw", None, "lead_mm = 1.7e308", r"^lead_mm = 2\.0$",
     "[actuators.rod_1] lead_mm: must be in (0, 100] mm, got 1.7e+308"),
    ("gain of -2^63", None, "gain_n_per_count = -9223372036854775808", r"^gain_n_per_count = 1\.0e-6 .*$",
     "[loadcells.tip] gain_n_per_count: must be of magnitude in [1.19209e-11, 0.0119209] N/count, "
     "got -9223372036854775808"),
    ("accel of 1e-300", None, "max_accel_mm_s2 = 1e-300", r"^max_accel_mm_s2 = 200\.0$",
     "[actuators.rod_1] max_accel_mm_s2: must be in [0.1, 100000] mm/s², got 1e-300"),
    ("unhashable tension name", None, 'name = ["a", "b"]', r'^name = "tension"$',
     "[tension] name: expected a string, got ['a', 'b']"),
    ("device name with a space", None, '[actuators."rod 9"]\nnode = 99\ntravel_mm = [0, 1]\n'
     "max_speed_mm_s = 1\nmax_accel_mm_s2 = 1", None,
     "[actuators.rod 9] 'rod 9' is not a name (letters, digits"),
    # device names unique per bench: a fault, a plan step or `bench devices` names one device
    ("load cell named like an actuator", None, "[loadcells.spring]", r"^\[loadcells\.spring_cell\]$",
     "[loadcells.spring] the device name 'spring' is also [actuators.spring]: device names must be "
     "unique per bench"),
    ("tension named like a load cell", None, 'name = "tip"', r'^name = "tension"$',
     "[tension] the device name 'tip' is also [loadcells.tip]: device names must be unique"),
    ("array nested 50 000 deep", None, "deep = " + "[" * 50_000 + "]" * 50_000, None,
     "not valid TOML: arrays or tables nested too deep for the parser"),
    ("speed beyond the protocol", None, "max_speed_mm_s = 301", r"^max_speed_mm_s = 20\.0$",
     "max_speed_mm_s: must be in (0, 300] mm/s, got 301 (the protocol's act_speed, bench.dbc)"),
    ("timeout beyond supervision", "safety", "check_period_s = 5", None,
     "[safety] check_period_s: must be in (0, 1] s, got 5"),
    # the [sim] table and its faults: the dry run checks them as the simulated bench does
    ("seed a word", None, 'seed = "one"', r"^seed = 1$", "[sim] seed: expected an integer, got 'one'"),
    ("fixture -inf", None, "fixture = -inf", r'^fixture = "gccr"$',
     "[sim] fixture: expected a string, got -inf"),
    ("fixture unknown", None, 'fixture = "gcr"', r'^fixture = "gccr"$',
     "[sim] fixture: unknown fixture 'gcr'"),
    ("tick rate 0", "sim", "tick_hz = 0", None, "[sim] tick_hz: must be in (0, 20000] Hz, got 0"),
    ("tick rate negative", "sim", "tick_hz = -100.0", None, "[sim] tick_hz: must be in (0, 20000] Hz"),
    ("sim key typo", "sim", "plant_hzz = 50", None,
     "[sim] unknown key 'plant_hzz' (did you mean 'plant_hz'?)"),
    ("sim device table typo", "sim.actuators.sprin", "backlash_mm = 0.1", None,
     "[sim.actuators] no actuator 'sprin' (did you mean 'spring'?); the actuators: cylinder,"),
    ("sim device key typo", "sim.actuators.spring", "latency = 0.1", None,
     "[sim.actuators.spring] unknown key 'latency' (did you mean 'latency_s'?)"),
    ("plant truth typo", "sim.plants.spring", "k_n_per_mm = 40", None,
     "[sim.plants.spring] unknown key 'k_n_per_mm'"),
    ("plant truth negative", "sim.plants.gccr", "ei_nm2 = -0.4", None,
     "[sim.plants.gccr] ei_nm2: must be > 0"),
    ("estop source a word", "[[sim.faults]]", 'kind = "estop"\nsource = "x"', None,
     "[[sim.faults]] entry 1 (estop): source: expected an integer, got 'x'"),
    ("fault kind typo", "[[sim.faults]]", 'kind = "overlaod"\ndevice = "tip"', None,
     "[[sim.faults]] entry 1: kind: unknown kind 'overlaod' (did you mean 'overload'?)"),
    ("fault on an unknown device", "[[sim.faults]]", 'kind = "overload"\ndevice = "tipp"', None,
     "(overload): device: unknown device 'tipp' (did you mean 'tip'?)"),
    ("fault of the wrong kind", "[[sim.faults]]", 'kind = "jam"\ndevice = "tip"', None,
     "(jam): device: 'tip' is a force sensor, not an actuator"),
    ("fault option typo", "[[sim.faults]]", 'kind = "host_drop"\nmesage = "ACT_CMD"', None,
     "(host_drop): unknown key 'mesage' (did you mean 'message'?)"),
    ("fault at a NaN time", "[[sim.faults]]", 'kind = "silent"\ndevice = "tip"\nat_s = nan', None,
     "(silent): at_s: must be a finite number, got nan"),
    ("fault on an unknown bus", "[[sim.faults]]", 'kind = "bus_error"\nbus = "can1"', None,
     "(bus_error): bus: unknown bus 'can1'; the buses: can0"),
    ("fault of an unknown message", "[[sim.faults]]", 'kind = "drop"\ndevice = "tip"\nmessage = "FORCE"',
     None,
     "(drop): message: unknown DBC message 'FORCE'"),
    ("CANopen fault on a bench drive", "[[sim.faults]]", 'kind = "nmt_state"\ndevice = "spring"', None,
     "(nmt_state): device: 'spring' is not a CANopen node"),
    ("delay without its time", "[[sim.faults]]", 'kind = "host_delay"', None,
     "(host_delay): delay_s: missing (required: a number)"),
]


@pytest.mark.parametrize("name, table, line, replace, fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_config_is_a_clear_error_with_exit_2(tmp_path, capsys, name, table, line, replace, fragment):
    code, err = run_dry(tmp_path, edited(table, line, replace=replace), capsys)
    assert code == 2, err
    assert fragment in err, err
    assert "Traceback" not in err and str(tmp_path / "bench.toml") in err


def test_the_unedited_config_passes_the_dry_run(tmp_path, capsys):
    code, err = run_dry(tmp_path, BASE, capsys)
    assert code == 0, err


@pytest.mark.parametrize("name, table, line, replace, fragment", CASES, ids=[c[0] for c in CASES])
def test_devices_refuses_what_the_dry_run_refuses(tmp_path, capsys, name, table, line, replace, fragment):
    """`bench devices --sim` reads the config as the run does: the same error, before any device opens."""
    path = tmp_path / "bench.toml"
    path.write_text(edited(table, line, replace=replace), encoding="utf-8")
    code = main(["devices", "--sim", "--config", str(path), "--listen-s", "0.1"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert fragment in err and "Traceback" not in err, err
