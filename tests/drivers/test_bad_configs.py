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
    elif f"[{table}]\n" in text:
        text = text.replace(f"[{table}]\n", f"[{table}]\n{line}\n", 1)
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
    ("array nested 50 000 deep", None, "deep = " + "[" * 50_000 + "]" * 50_000, None,
     "not valid TOML: arrays or tables nested too deep for the parser"),
    ("speed beyond the protocol", None, "max_speed_mm_s = 301", r"^max_speed_mm_s = 20\.0$",
     "max_speed_mm_s: must be in (0, 300] mm/s, got 301 (the protocol's act_speed, bench.dbc)"),
    ("timeout beyond supervision", "safety", "check_period_s = 5", None,
     "[safety] check_period_s: must be in (0, 1] s, got 5"),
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
