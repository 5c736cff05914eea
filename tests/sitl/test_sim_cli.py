"""`bench sim` without a served bench: clear errors, never a traceback."""

from __future__ import annotations

import socket
from pathlib import Path

from bench.cli import main

REPO = Path(__file__).resolve().parents[2]


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serving_a_config_whose_bus_does_not_cross_processes_is_refused(capsys):
    assert main(["sim", "serve", "--config", str(REPO / "drivers" / "bench.sim.toml")]) == 2
    err = capsys.readouterr().err
    assert "interface 'virtual' does not cross processes" in err and "udp_multicast" in err


def test_a_control_channel_off_loopback_is_refused():
    import pytest

    from bench.sitl.control import ControlServer, is_loopback
    from common.errors import ConfigError

    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    with pytest.raises(ConfigError, match="loopback only"):
        ControlServer("10.0.0.5", 47800, lambda r: None)


def test_fault_and_status_without_a_served_bench_say_so(capsys):
    port = _closed_port()
    assert main(["sim", "status", "--control", f"127.0.0.1:{port}"]) == 4      # no answer
    err = capsys.readouterr().err
    assert "cannot reach it" in err and "bench sim serve" in err and "Traceback" not in err
    assert main(["sim", "fault", "overload", "--device", "tip", "--set", "force_n", "--control",
                 f"127.0.0.1:{port}"]) == 2
    assert "--set 'force_n': expected KEY=VALUE" in capsys.readouterr().err
    assert main(["sim", "events", "--config", str(REPO / "drivers" / "bench.sim.toml")]) == 2
    assert "no [operator] channel" in capsys.readouterr().err
