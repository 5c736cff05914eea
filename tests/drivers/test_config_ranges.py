"""Every numeric config key has a physical range: values that would hang, allocate without bound,
switch supervision off or crash later are a ConfigError naming the key and the file (the [sim]
table's: when the simulated bench reads it, `drivers.sim.options.parse_sim`)."""

from __future__ import annotations

import re

import pytest

from bench.cli import main
from drivers.config import SIM_CONFIG_PATH, load_config

BASE = SIM_CONFIG_PATH.read_text(encoding="utf-8")


def _with(tmp_path, table: str, line: str, *, replace: str | None = None):
    """The shipped sim config with `line` added to (or `replace`d in) `[table]`."""
    text = BASE
    if replace is not None:
        text, n = re.subn(replace, line, text, count=1, flags=re.M)
        assert n == 1, replace
    elif table.startswith("[["):
        text += f"\n{table}\n{line}\n"
    else:
        header = f"[{table}]"
        if header in text:
            text = text.replace(header + "\n", f"{header}\n{line}\n", 1)
        else:
            text += f"\n{header}\n{line}\n"
    path = tmp_path / "bench.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("table,line,words", [
    ("actuators.cylinder", "status_rate_hz = 1e9", "[actuators.cylinder] status_rate_hz"),
    ("loadcells.cylinder_cell", "history_s = 1e7", "[loadcells.cylinder_cell] history_s"),
    ("safety", "check_period_s = 1e300", "[safety] check_period_s"),
    ("actuators.rod_1", "heartbeat_timeout_s = 1e300", "[actuators.rod_1] heartbeat_timeout_s"),
])
def test_out_of_range_values_name_the_key_and_the_file(tmp_path, table, line, words):
    path = _with(tmp_path, table, line)
    with pytest.raises(Exception) as ei:
        load_config(path)
    assert type(ei.value).__name__ == "ConfigError"
    msg = str(ei.value)
    assert str(path) in msg and words in msg, msg


@pytest.mark.parametrize("table,line,words", [
    ("sim", "tick_hz = 1e9", "[sim] tick_hz: must be in (0, 20000] Hz, got 1000000000.0"),
    ("sim", "tick_hz = nan", "[sim] tick_hz: must be a finite number"),
    ("sim.actuators.cylinder", "latency_s = nan",
     "[sim.actuators.cylinder] latency_s: must be a finite number"),
    ("sim.actuators.cylinder", "latency_s = -1.0", "[sim.actuators.cylinder] latency_s: must be in [0, 1] s"),
    ("[[sim.faults]]", 'kind = "overload"\ndevice = "tip"\nat_s = nan', "at_s: must be a finite number"),
])
def test_out_of_range_sim_values_name_the_key_and_the_file(tmp_path, table, line, words):
    """The [sim] table is the simulated bench's: it reads and checks it (drivers never import it)."""
    from drivers.sim.options import parse_sim

    path = _with(tmp_path, table, line)
    with pytest.raises(Exception) as ei:
        parse_sim(load_config(path))
    assert type(ei.value).__name__ == "ConfigError"
    msg = str(ei.value)
    assert str(path) in msg and words in msg, msg


def test_a_huge_safety_heartbeat_timeout_is_refused(tmp_path):
    """heartbeat_timeout_s = 1e300 is supervision switched off."""
    path = _with(tmp_path, "safety", "heartbeat_timeout_s = 1e300", replace=r"^heartbeat_timeout_s = .*$")
    with pytest.raises(Exception, match=r"\[safety\] heartbeat_timeout_s: must be in \(0, 3600\] s, got "
                                        r"1e\+300 \(longer is supervision switched off"):
        load_config(path)


def test_up_plane_parallel_to_the_base_axis_is_refused(tmp_path):
    path = _with(tmp_path, "camera", "up_plane = [2.0, 0.01]", replace=r"^up_plane = .*$")
    with pytest.raises(Exception, match=r"\[camera\] up_plane: .*parallel to base_axis_plane") as ei:
        load_config(path)
    assert str(path) in str(ei.value)


def test_a_non_utf8_config_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(BASE.replace("Simulated", "Simul\u00e9").encode("latin-1"))
    assert main(["devices", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert "is not UTF-8 text" in err and str(path) in err and "Traceback" not in err


def test_the_shipped_configs_are_within_range():
    from drivers.config import DRIVERS_DIR

    for p in sorted(DRIVERS_DIR.glob("bench*.toml")):
        load_config(p)
