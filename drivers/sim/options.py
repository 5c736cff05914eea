"""How to build the simulated bench: the config's ``[sim]`` table and `SimOptions` (its overrides
from code and the command line), read by the one converter and checked against the bench config.

`parse_sim(config, options)` reads every key of ``[sim]`` — rates, ``devices``, the device tables
``[sim.actuators.NAME]`` / ``[sim.loadcells.NAME]`` / ``[sim.tension]`` (`ActuatorParams` /
`ForceParams` fields over what the config implies), ``[sim.imu]``, ``[sim.camera]``,
``[sim.canopen.NAME]``, the plant truths ``[sim.plants.FIXTURE]`` and every ``[[sim.faults]]``
entry with what it names — into a `SimSpec`. The simulated bench is built from it, and a dry run
calls it on the same config: whatever the dry run accepts, the run accepts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from common.errors import ConfigError
from drivers import limits as L
from drivers.fixtures import FIXTURES
from drivers.sim.faults import FaultOptions, FaultTargets, parse_fault
from drivers.sim.firmware import ActuatorParams, ForceParams
from drivers.sim.mavlink_imu import RAW_MESSAGES
from drivers.sim.plants import truth_class
from models.schema import NAME, Check, Range, from_dict, unknown_keys_message

#: the host's IMU connection in simulation (port 0: a free port; the emulator sends to it)
SIM_IMU_CONNECTION = "udpin:127.0.0.1:0"


@dataclass
class SimOptions:
    """How to build the simulated bench (overrides of the config's [sim] table)."""

    seed: int | None = None
    fixture: str | None = None
    faults: Iterable[Mapping[str, Any]] = ()
    tick_hz: float | None = None
    plant_hz: float | None = None
    devices: str | list[str] | None = None   # "all" | "mounted" | list of device names
    plants: dict[str, dict] = field(default_factory=dict)


def _fixture(v: Any) -> str | None:
    return None if v in FIXTURES or v == "none" else f"unknown fixture {v!r}; known: {', '.join(FIXTURES)}"


SimRate = Annotated[float, L.SIM_RATE_HZ]
Name = Annotated[str, NAME]


@dataclass(frozen=True)
class SimTable:
    """The ``[sim]`` table as the converter reads it (sub-tables checked by `parse_sim`)."""

    #: the simulated bench's seed (the command line's ``--seed`` wins when given)
    seed: Annotated[int, L.SEED] | None = None
    #: the fixture mounted at start ("none": none)
    fixture: Annotated[str, Check(_fixture)] | None = None
    tick_hz: SimRate | None = None
    plant_hz: SimRate | None = None
    motion_hz: SimRate | None = None
    pump_hz: SimRate | None = None
    #: "all", "mounted" (the other devices send status/data at 10 Hz only) or the devices' names
    devices: Literal["all", "mounted"] | list[Name] = "all"
    actuators: dict[Name, dict[str, Any]] = field(default_factory=dict)
    loadcells: dict[Name, dict[str, Any]] = field(default_factory=dict)
    tension: dict[str, Any] = field(default_factory=dict)
    imu: dict[str, Any] = field(default_factory=dict)
    camera: dict[str, Any] = field(default_factory=dict)
    canopen: dict[Name, dict[str, Any]] = field(default_factory=dict)
    plants: dict[str, dict[str, Any]] = field(default_factory=dict)
    faults: list[Any] = field(default_factory=list)


#: the keys of the config's [sim] table
SIM_KEYS = frozenset(f.name for f in dataclasses.fields(SimTable))

Rate = Annotated[float, L.DEVICE_RATE_HZ]
RawMessage = Annotated[str, Check(lambda m: None if m in RAW_MESSAGES else
                                  f"must be one of {', '.join(RAW_MESSAGES)}, got {m!r}")]
NonNegative = Annotated[float, Range(0.0)]


@dataclass(frozen=True)
class ImuEmulatorOptions:
    """``[sim.imu]``: the MAVLink IMU emulator (drivers/sim/mavlink_imu.py)."""

    attitude_hz: Rate = 50.0
    raw_hz: Rate = 25.0
    heartbeat_hz: Rate = 1.0
    noise_rad: Annotated[float, Range(0.0, 1.0, unit="rad")] = 0.002
    gyro_noise_rad_s: Annotated[float, Range(0.0, 10.0, unit="rad/s")] = 0.005
    accel_noise_mg: Annotated[float, Range(0.0, 10_000.0, unit="mg")] = 3.0
    component_id: Annotated[int, L.MAV_COMPONENT_ID] | None = None
    #: the raw messages it sends (default: the one the host's [imu] raw_message records)
    raw_messages: tuple[RawMessage, ...] | None = None

    def kwargs(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


Mm = Annotated[float, L.PLANE_MM]
Deg = Annotated[float, Range(-90.0, 90.0, unit="°")]


@dataclass(frozen=True)
class SimCameraOptions:
    """``[sim.camera]``: the rendered camera's optics and scene (drivers/sim/sim_camera.py); image
    size and the robot base pose come from ``[camera]``."""

    fx: Annotated[float, Range(1.0, 1e6, unit="px")] = 1000.0
    fy: Annotated[float, Range(1.0, 1e6, unit="px")] | None = None
    cx: Annotated[float, Range(-1e5, 1e5, unit="px")] | None = None
    cy: Annotated[float, Range(-1e5, 1e5, unit="px")] | None = None
    #: k1, k2, p1, p2, k3
    dist: tuple[float, float, float, float, float] = (-0.08, 0.03, 0.0, 0.0, 0.0)
    #: the plane pose: rvec + tvec_mm, or distance_mm + target_mm and the tilts
    rvec: tuple[float, float, float] | None = None
    tvec_mm: tuple[Mm, Mm, Mm] | None = None
    distance_mm: Annotated[float, Range(1.0, 1e5, unit="mm")] = 1100.0
    target_mm: tuple[Mm, Mm] | None = None
    tilt_x_deg: Deg = 8.0
    tilt_y_deg: Deg = -6.0
    roll_deg: Annotated[float, Range(-180.0, 180.0, unit="°")] = 0.0
    marker_radius_mm: Annotated[float, Range(0.0, 1000.0, lo_open=True, unit="mm")] = 4.0
    body_radius_mm: Annotated[float, Range(0.0, 1000.0, unit="mm")] = 0.0
    blur_sigma_px: Annotated[float, Range(0.0, 100.0, unit="px")] = 0.8
    noise_sigma: Annotated[float, Range(0.0, 255.0)] = 2.0
    supersample: Annotated[int, Range(1, 16)] = 4

    def model_dict(self) -> dict[str, Any]:
        """The optics and pose keys of `SimCameraModel.from_dict` that are given."""
        skip = ("marker_radius_mm", "body_radius_mm", "blur_sigma_px", "noise_sigma", "supersample")
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()
                if k not in skip and v is not None}


U32 = Annotated[int, L.U32]


@dataclass(frozen=True)
class CanopenSimOptions:
    """``[sim.canopen.NAME]``: how the emulated CANopen node misbehaves at start-up (the build-time
    faults ``sdo_abort``, ``wrong_identity``, ``stuck_preop`` set the same keys)."""

    #: [index, subindex (-1: any), abort code]
    sdo_abort: tuple[Annotated[int, L.OD_INDEX], Annotated[int, L.OD_SUBINDEX_OR_ANY],
                     U32] | None = None
    vendor_id: U32 | None = None
    product_code: U32 | None = None
    stuck_preop: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()
                if v is not None and v is not False}


@dataclass(frozen=True)
class SimSpec:
    """The simulated bench of a config, checked: what `SimBench` builds."""

    seed: int
    fixture: str | None
    tick_hz: float | None
    plant_hz: float | None
    motion_hz: float | None
    pump_hz: float | None
    devices: str | list[str]
    actuators: dict[str, ActuatorParams]
    forces: dict[str, ForceParams]
    imu: ImuEmulatorOptions
    camera: SimCameraOptions
    canopen: dict[str, CanopenSimOptions]
    #: [sim.plants.FIXTURE] (checked against the fixture's truth dataclass) with SimOptions.plants
    plants: dict[str, dict[str, Any]]
    faults: list[FaultOptions]


def actuator_base(ac) -> dict[str, Any]:
    """The firmware parameters an actuator's config implies (``[sim.actuators.NAME]`` overrides them)."""
    lo, hi = ac.travel_mm
    margin = max(2.0, 0.02 * (hi - lo))
    return dict(
        travel_mm=hi + margin, low_switch_mm=min(0.0, lo),
        max_speed_mm_s=ac.max_speed_mm_s, max_accel_mm_s2=ac.max_accel_mm_s2,
        home=ac.home, home_speed_mm_s=ac.home_speed_mm_s, status_hz=ac.status_rate_hz,
        # powered on where the last run parked it: near home ([sim.actuators.X] start_mm)
        start_mm=min(max(lo + min(0.05 * (hi - lo), 5.0), lo), hi),
        # the drive's watchdog as the config states it ([sim.actuators.X] host_timeout_s: another)
        host_timeout_s=ac.host_timeout_s,
    )


def force_base(fc) -> dict[str, Any]:
    """The firmware parameters a force sensor's config implies (``[sim.loadcells.NAME]`` /
    ``[sim.tension]`` override them)."""
    over = fc.overload_n if math.isfinite(fc.overload_n) else 1e9
    # noise of at least 2 counts RMS, like a live bridge amplifier: 20 equal readings in a
    # row (the drivers' stuck-sensor check) have a probability below 1e-13
    return dict(gain_n_per_count=fc.gain_n_per_count, offset_n=fc.offset_n, overload_n=over,
                rate_hz=fc.rate_hz,
                noise_n=max(2.0 * abs(fc.gain_n_per_count), 2e-4 * over if over < 1e8 else 1e-3))


def _names(table: dict, have: Iterable[str], where: str, what: str, source: str) -> None:
    unknown = [n for n in table if n not in have]
    if unknown:
        raise ConfigError(f"{source}: [{where}] " + unknown_keys_message(unknown, list(have))
                          .replace("unknown key", f"no {what}", 1).replace("valid keys", f"the {what}s"))


def parse_sim(config, options: SimOptions | None = None, *, seed: int | None = None,
              default_seed: int = 0, codec: Any = None) -> SimSpec:
    """The ``[sim]`` table of `config` with the `options` overrides, checked completely (see the
    module docstring). The seed: ``options.seed``, else `seed`, else ``[sim] seed``, else
    `default_seed`."""
    opts = options or SimOptions()
    source = str(config.path or "<config>")
    t = from_dict(SimTable, config.sim, source, "sim")
    run_seed = next((v for v in (opts.seed, seed, t.seed) if v is not None), default_seed)
    if isinstance(run_seed, bool) or not isinstance(run_seed, int) or not L.SEED.contains(run_seed):
        raise ConfigError(f"the simulated bench's seed must be an integer >= 0, got {run_seed!r}")
    fixture = opts.fixture if opts.fixture is not None else t.fixture
    if fixture is not None and (problem := _fixture(fixture)):
        raise ConfigError(f"sim: {problem}")
    devices: str | list[str] = opts.devices if opts.devices is not None else t.devices
    every = [*config.actuators, *config.force_sensors]
    if not isinstance(devices, str):
        _names({d: None for d in devices}, every, "sim] devices", "device", source)
    elif devices not in ("all", "mounted"):
        raise ConfigError(f"[sim] devices must be 'all', 'mounted' or a list of device names, "
                          f"got {devices!r}")

    _names(t.actuators, config.actuators, "sim.actuators", "actuator", source)
    _names(t.loadcells, config.loadcells, "sim.loadcells", "load cell", source)
    if t.tension and config.tension is None:
        raise ConfigError(f"{source}: [sim.tension] the config has no [tension] sensor")
    actuators = {
        n: from_dict(ActuatorParams, t.actuators.get(n, {}), source, f"sim.actuators.{n}",
                     given={"node_id": ac.node}, defaults=actuator_base(ac))
        for n, ac in config.actuators.items()}
    forces = {}
    for n, fc in config.force_sensors.items():
        table, where = ((t.tension, "sim.tension") if fc.kind == "tension"
                        else (t.loadcells.get(n, {}), f"sim.loadcells.{n}"))
        forces[n] = from_dict(ForceParams, table, source, where, given={"node_id": fc.node},
                              defaults=force_base(fc))
    imu = from_dict(ImuEmulatorOptions, t.imu, source, "sim.imu")
    camera = from_dict(SimCameraOptions, t.camera, source, "sim.camera")
    canopen_nodes = [n for n, d in {**config.actuators, **config.force_sensors}.items()
                     if getattr(d, "protocol", "bench") != "bench"]
    _names(t.canopen, canopen_nodes, "sim.canopen", "CANopen node", source)
    canopen = {n: from_dict(CanopenSimOptions, v, source, f"sim.canopen.{n}") for n, v in t.canopen.items()}

    plants: dict[str, dict[str, Any]] = {}
    for fx, truth in {**t.plants, **opts.plants}.items():
        if fx not in FIXTURES:
            raise ConfigError(f"{source}: [sim.plants] " + unknown_keys_message([fx], list(FIXTURES))
                              .replace("valid keys", "the fixtures"))
        from_dict(truth_class(fx), truth, source, f"sim.plants.{fx}")
        plants[fx] = dict(truth)

    if codec is None:
        from drivers.sim.firmware import FrameCodec

        codec = FrameCodec()
    targets = FaultTargets.from_config(config, codec)
    faults = [parse_fault(f, targets, f"[[sim.faults]] entry {i + 1}", source)
              for i, f in enumerate(t.faults)]
    faults += [parse_fault(dict(f), targets, "sim fault")
               for i, f in enumerate(opts.faults)]
    return SimSpec(seed=int(run_seed), fixture=None if fixture in (None, "none") else fixture,
                   tick_hz=opts.tick_hz or t.tick_hz, plant_hz=opts.plant_hz or t.plant_hz,
                   motion_hz=t.motion_hz, pump_hz=t.pump_hz, devices=devices,
                   actuators=actuators, forces=forces, imu=imu, camera=camera, canopen=canopen,
                   plants=plants, faults=faults)
