"""The device-protocol registry (drivers/device_protocols.py, drivers/sim/emulators.py)."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from common.errors import ConfigError
from drivers import device_protocols
from drivers.config import ActuatorConfig, ForceSensorConfig, load_sim_config, parse_config
from drivers.sim import emulators
from drivers.sim.bench import open_sim_rig

ONE_DRIVE = """
[buses.can0]
interface = "virtual"
[actuators.x]
protocol = "{protocol}"
node = 5
travel_mm = [0.0, 50.0]
max_speed_mm_s = 10.0
max_accel_mm_s2 = 100.0
[sim]
seed = 2
"""


def test_protocol_is_a_field_of_every_device_config():
    for cls in (ActuatorConfig, ForceSensorConfig):
        assert "protocol" in {f.name for f in dataclasses.fields(cls)}
    cfg = load_sim_config()
    assert {d.protocol for d in cfg.actuators.values()} == {"bench"}
    assert cfg.tension is not None and cfg.tension.protocol == "bench"


def test_every_protocol_has_its_parts():
    """Config class + parser, driver class, emulator and a DBC description for each kind it drives."""
    assert set(device_protocols.PROTOCOLS) == {"bench", "cia402", "canopen-ai"}
    for name in device_protocols.PROTOCOLS:
        proto = device_protocols.get(name)
        assert proto.name == name and proto.kinds
        for kind, dk in proto.kinds.items():
            assert kind in device_protocols.KINDS and dk.config.family == kind
            assert callable(dk.parse) and isinstance(device_protocols.resolve(dk.driver), type)
            assert callable(device_protocols.resolve(emulators.EMULATORS[(name, kind)]))
    assert device_protocols.names_for("actuator") == ["bench", "cia402"]
    assert device_protocols.names_for("force") == ["bench", "canopen-ai"]


def test_the_registries_respect_the_layers():
    """The host registry names host modules only; the emulators live in drivers/sim."""
    for ref in device_protocols.PROTOCOLS.values():
        assert ref.startswith("drivers.") and not ref.startswith("drivers.sim")
    for ref in emulators.EMULATORS.values():
        assert ref.startswith("drivers.sim.")


def test_a_wrong_protocol_is_a_clear_error():
    with pytest.raises(ConfigError, match=r"\[actuators.x\] protocol: must be one of 'bench', 'cia402' "
                                          r"\(the actuator protocols\), got 'canopen-ai'"):
        parse_config(tomllib.loads(ONE_DRIVE.format(protocol="canopen-ai")))
    with pytest.raises(ConfigError, match="got 'ethercat'"):
        parse_config(tomllib.loads(ONE_DRIVE.format(protocol="ethercat")))


ECHO_MODULE = '''
from drivers import device_protocols
from drivers.actuator import Actuator
from drivers.config import ActuatorConfig, parse_actuator


class EchoActuator(Actuator):
    """A bench-protocol drive under another name."""


PROTOCOL = device_protocols.DeviceProtocol(
    name="echo", summary="test protocol",
    kinds={"actuator": device_protocols.DeviceKind(config=ActuatorConfig, parse=parse_actuator,
                                                   driver="echo_protocol:EchoActuator")},
    attachments=lambda dev: {f"echo/{dev.name}.txt": b"echo"},
    describe=lambda row: f"  {row['name']}: echo",
)
'''


def test_adding_a_protocol_is_one_module_and_one_registry_line(tmp_path, monkeypatch):
    """A new protocol: its module (config, parser, driver, attachments, devices line) and one line in
    PROTOCOLS; its emulator: one line in EMULATORS. Nothing else changes."""
    (tmp_path / "echo_protocol.py").write_text(ECHO_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(device_protocols.PROTOCOLS, "echo", "echo_protocol:PROTOCOL")
    monkeypatch.setitem(emulators.EMULATORS, ("echo", "actuator"), "drivers.sim.emulators:bench_actuator")
    cfg = parse_config(tomllib.loads(ONE_DRIVE.format(protocol="echo")), source="<echo>")
    assert cfg.actuators["x"].protocol == "echo"
    assert device_protocols.log_attachments(cfg) == {"echo/x.txt": b"echo"}
    rig = open_sim_rig(cfg, fixture="none")
    try:
        a = rig.actuators["x"]
        assert type(a).__name__ == "EchoActuator"
        assert rig.wait_until(lambda: a.state is not None, 0.5)
        a.enable()
        assert rig.wait_until(lambda: a.state.enabled, 1.0)
        a.home()
        assert rig.wait_until(lambda: a.state.homed and a.idle(), 20.0)
        row = next(r for r in rig.devices() if r["name"] == "x")
        assert row["protocol"] == "echo" and device_protocols.describe_row(row) == "  x: echo"
    finally:
        rig.close()
