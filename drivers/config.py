"""The bench config: which devices exist, on which bus, with which calibration and limits.

A bench config is a TOML file (documented example: `drivers/bench.example.toml`;
the simulated bench: `drivers/bench.sim.toml`) parsed into typed, frozen
dataclasses by `load_config(path)`. Every bad or missing key raises
`common.errors.ConfigError` naming the key, the file and what is expected.

Tables:

``[bench]``       name, description, dbc (the wire protocol; default drivers/bench.dbc), host_node,
                  catalog (the station's run catalogue, relative to the file)
``[safety]``      heartbeat_timeout_s, overload_action ("stop" | "disable"), check_period_s,
                  host_heartbeat_hz (the host's own HEARTBEAT, which the devices' watchdogs supervise)
``[buses.NAME]``  interface, channel, bitrate + parameters of that python-can interface (checked
                  against the interface's own parameters); sync_period_ms: the host's CANopen SYNC
``[actuators.NAME]`` bus, node, travel_mm = [lo, hi], max_speed_mm_s, max_accel_mm_s2, ...
``[loadcells.NAME]`` / ``[tension]`` bus, node, gain_n_per_count, offset_n, overload_n, rate_hz,
                  data_timeout_s, stuck_timeout_s
``[imu]``         connection ("udpin:HOST:PORT", "udpout:HOST:PORT", "/dev/ttyUSB0"), baud, system_id
``[camera]``      source (index | file | URL | "sim"), width, height, calibration, base_mm, ...
``[operator]``    channel ("HOST:PORT"): a service that performs the operator's steps (mount a
                  fixture, hang a weight, engage the SAM) when asked — the served simulated bench
                  (`bench sim serve`) has one (`drivers.operator`); timeout_s
``[robot]``       the lab's own robot: ``[robot.gccr]``, ``[robot.notched]``, ``[robot.arm]`` override the
                  papers' prototypes (models/params/*.toml) key by key (`models.robot`): the models,
                  the experiments and the simulated plants read that one description
``[sim]``         the simulated bench's options: kept as read, parsed and checked by the simulated
                  bench (drivers/sim/options.py) — the drivers never import the simulator

Every table is an annotated dataclass read by the one converter `models.schema.from_dict`, with
the ranges of the one range table `drivers.limits`; an unknown key is an error naming the key, the
table and the keys it takes.
"""

from __future__ import annotations

import copy
import functools
import importlib
import inspect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, cast

from common.errors import ConfigError
from common.jsonsafe import json_safe
from drivers import device_protocols
from drivers import limits as L
from models.schema import Invalid, Text, describe, did_you_mean, from_dict, load_toml, unknown_keys_message

#: Directory of the shipped configs and the DBC.
DRIVERS_DIR = Path(__file__).resolve().parent
DBC_PATH = DRIVERS_DIR / "bench.dbc"
SIM_CONFIG_PATH = DRIVERS_DIR / "bench.sim.toml"
#: the host's node id on the bus ([bench] host_node): its HEARTBEAT is 0x700 + 127 = 0x77F
DEFAULT_HOST_NODE = 127
EXAMPLE_CONFIG_PATH = DRIVERS_DIR / "bench.example.toml"

OVERLOAD_ACTIONS = ("stop", "disable")
#: range of FORCE_DATA force_counts (signed 24 bit, bench.dbc)
ADC_MIN_COUNTS, ADC_MAX_COUNTS = L.ADC_MIN_COUNTS, L.ADC_MAX_COUNTS
HOME_DIRECTIONS = ("low", "high")
CAMERA_ENCODINGS = ("jpeg", "png", "none")
#: samples of force history kept per sensor (rate_hz · history_s): bounds the memory
MAX_HISTORY_SAMPLES = 2_000_000
#: the top-level tables of a bench config
TABLES = ("bench", "safety", "buses", "actuators", "loadcells", "tension", "imu", "camera", "operator",
          "robot", "sim")

Position = Annotated[float, L.POSITION_MM]
Speed = Annotated[float, L.SPEED_MM_S]
Timeout = Annotated[float, L.TIMEOUT_S]
NodeId = Annotated[int, L.NODE_ID]
Label = Annotated[str, L.LABEL]


@dataclass(frozen=True)
class BusConfig:
    """One CAN bus, opened as ``can.Bus(interface=..., channel=..., bitrate=..., **kwargs)``.

    `kwargs`: the table's other keys, each a parameter of the python-can interface (checked
    against the interface's signature and documented parameters, `bus_parameters`)."""

    name: str
    interface: Annotated[str, Text(max_len=64, empty=False)]
    channel: Annotated[str, Text(max_len=200, empty=False)] | int | None = None
    bitrate: Annotated[int, L.BITRATE] | None = None
    #: the host's CANopen SYNC on this bus (COB-ID 0x080) every this many ms, for the CANopen devices that
    #: need it (cyclic synchronous position drives, TPDOs sent on SYNC; docs/canopen.md); None: no SYNC
    sync_period_ms: Annotated[float, L.SYNC_PERIOD_MS] | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)

    def bus_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for `can.Bus`."""
        kw: dict[str, Any] = {"interface": self.interface}
        if self.channel is not None:
            kw["channel"] = self.channel
        if self.bitrate is not None:
            kw["bitrate"] = self.bitrate
        kw.update(self.kwargs)
        return kw


def _data_timeout(data_timeout_s: float, rate_hz: float, rate_key: str) -> None:
    """data_timeout_s, at least two periods of the expected message rate (else it always trips)."""
    if data_timeout_s < 2.0 / rate_hz:
        raise Invalid("data_timeout_s", f"{data_timeout_s:g} s is shorter than two periods of {rate_key} "
                                        f"= {rate_hz:g} ({2.0 / rate_hz:g} s): it would trip on every "
                                        "sample gap")


@dataclass(frozen=True)
class DeviceConfig:
    """What every CAN device of the config has: its wire protocol (``protocol``, default "bench"; the
    registry `drivers.device_protocols` gives its parser, driver, emulator and log attachments)."""

    #: "actuator" or "force": the kind of driver this config is for
    family: ClassVar[str] = ""
    protocol: str = field(default="bench", kw_only=True)


@dataclass(frozen=True)
class ActuatorConfig(DeviceConfig):
    """A lead-screw actuator node (ACT_CMD 0x200+node, ACT_STATUS 0x280+node, HEARTBEAT 0x700+node).

    Positions are mm of the nut from the home switch; ``travel_mm`` are the soft
    travel limits checked before any command leaves the host.
    """

    family: ClassVar[str] = "actuator"
    name: str
    bus: str
    node: NodeId
    travel_mm: tuple[Position, Position]
    max_speed_mm_s: Speed
    max_accel_mm_s2: Annotated[float, L.ACCEL_MM_S2]
    home: Literal["low", "high"] = "low"
    #: default min(5, max_speed_mm_s)
    home_speed_mm_s: Speed = 5.0
    lead_mm: Annotated[float, L.LEAD_MM] | None = None
    steps_per_mm: Annotated[float, L.STEPS_PER_MM] | None = None
    #: default [safety] heartbeat_timeout_s
    heartbeat_timeout_s: Timeout = 0.5
    #: no ACT_STATUS this long (heartbeat still present) trips the safety layer (default heartbeat_timeout_s)
    data_timeout_s: Timeout = 0.5
    status_rate_hz: Annotated[float, L.STATUS_RATE_HZ] = 100.0
    require_homed: bool = True
    position_tolerance_mm: Annotated[float, L.TOLERANCE_MM] = 0.05
    role: Label = ""
    #: the axial force the drive can push with (N; it stalls above); inf: not stated
    max_force_n: Annotated[float, L.FORCE_LIMIT_N] = math.inf
    #: the drive's own watchdog on the host's HEARTBEAT (s, as set in its firmware; 0: none): how long
    #: the host waits for it after an escalation silenced its heartbeat (drivers/stop_confirm.py)
    host_timeout_s: Annotated[float, L.TIMEOUT_OR_OFF_S] = 0.5

    def __post_init__(self) -> None:
        lo, hi = self.travel_mm
        if not lo < hi:
            raise Invalid("travel_mm", f"expected [low, high] with low < high, got {list(self.travel_mm)}")
        if self.home_speed_mm_s > self.max_speed_mm_s:
            raise Invalid("home_speed_mm_s", f"{self.home_speed_mm_s:g} exceeds max_speed_mm_s = "
                                             f"{self.max_speed_mm_s:g}")
        _data_timeout(self.data_timeout_s, self.status_rate_hz, "status_rate_hz")


@dataclass(frozen=True)
class ForceSensorConfig(DeviceConfig):
    """A load cell or the cable tension sensor (FORCE_DATA 0x300+node, FORCE_CMD 0x400+node).

    newtons = gain_n_per_count * counts + offset_n; |newtons| > overload_n trips safety.
    """

    family: ClassVar[str] = "force"
    name: str
    kind: str  # "loadcell" | "tension"
    bus: str
    node: NodeId
    gain_n_per_count: Annotated[float, L.GAIN_N_PER_COUNT]
    offset_n: Annotated[float, L.FORCE_N] = 0.0
    overload_n: Annotated[float, L.FORCE_LIMIT_N] = math.inf
    rate_hz: Annotated[float, L.FORCE_RATE_HZ] = 500.0
    heartbeat_timeout_s: Timeout = 0.5
    #: no FORCE_DATA this long trips the safety layer (the overload protection would be blind)
    data_timeout_s: Timeout = 0.5
    #: raw counts bit-identical this long (and for at least `drivers.force.STUCK_MIN_SAMPLES`
    #: samples) trips the safety layer: a live bridge amplifier always shows a few counts of
    #: noise, a frozen ADC does not (0 disables the check)
    stuck_timeout_s: Annotated[float, L.TIMEOUT_OR_OFF_S] = 0.5
    history_s: Annotated[float, L.POSITIVE_DURATION_S] = 20.0
    role: Label = ""

    def __post_init__(self) -> None:
        ends = sorted((self.gain_n_per_count * ADC_MIN_COUNTS + self.offset_n,
                       self.gain_n_per_count * ADC_MAX_COUNTS + self.offset_n))
        if math.isfinite(self.overload_n) and self.overload_n > max(abs(ends[0]), abs(ends[1])):
            raise Invalid("overload_n", f"{self.overload_n:g} N can never be reached: the sensor's range "
                                        f"is {ends[0]:+.4g} … {ends[1]:+.4g} N (24-bit counts · "
                                        "gain_n_per_count + offset_n); lower it")
        _data_timeout(self.data_timeout_s, self.rate_hz, "rate_hz")
        if self.rate_hz * self.history_s > MAX_HISTORY_SAMPLES:
            raise Invalid("history_s", f"{self.history_s:g} s is outside its physical range (at most "
                                       f"{MAX_HISTORY_SAMPLES / self.rate_hz:g} s: {MAX_HISTORY_SAMPLES:,} "
                                       f"samples at rate_hz = {self.rate_hz:g})")


@dataclass(frozen=True)
class ImuConfig:
    """The tip IMU over MAVLink (pymavlink connection string: udpin:/udpout:/serial device)."""

    connection: Annotated[str, Text(max_len=200, empty=False,
                                    hint="e.g. 'udpin:127.0.0.1:14550' or '/dev/ttyACM0'")]
    baud: Annotated[int, L.BAUD] = 115200
    system_id: Annotated[int, L.MAV_SYSTEM_ID] | None = None
    component_id: Annotated[int, L.MAV_COMPONENT_ID] | None = None
    source_system: Annotated[int, L.MAV_SYSTEM_ID] = 255
    source_component: Annotated[int, L.MAV_COMPONENT_ID] = 190
    heartbeat_timeout_s: Timeout = 2.0
    gcs_heartbeat_period_s: Timeout = 1.0
    poll_period_s: Annotated[float, L.PERIOD_S] = 0.005
    #: the MAVLink message recorded on /imu/raw (and converted to SI), see drivers/imu.py
    raw_message: Literal["RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU"] = "RAW_IMU"


def _direction(key: str, v: tuple[float, float]) -> tuple[float, float]:
    n = math.hypot(*v)
    if not n > 1e-9:
        raise Invalid(key, "must be a non-zero direction [x, y]")
    return (v[0] / n, v[1] / n)


PlaneMm = Annotated[float, L.PLANE_MM]


@dataclass(frozen=True)
class CameraConfig:
    """The camera (cv2.VideoCapture source) and the robot base pose in the plane frame.

    ``base_axis_plane`` and ``up_plane`` are unit vectors (normalised here). The simulated camera's
    optics are ``[sim.camera]`` keys."""

    source: Annotated[int, L.Range(0, 10_000, why="a camera device index")] | Annotated[
        str, Text(max_len=2000, empty=False, hint="a device index, a file, a URL or 'sim'")]
    width: Annotated[int, L.PIXELS] | None = None
    height: Annotated[int, L.PIXELS] | None = None
    fps: Annotated[float, L.FPS] | None = None
    calibration: Path | None = None
    encoding: Literal["jpeg", "png", "none"] = "jpeg"
    jpeg_quality: Annotated[int, L.JPEG_QUALITY] = 90
    base_mm: tuple[PlaneMm, PlaneMm] = (0.0, 0.0)
    base_axis_plane: tuple[float, float] = (1.0, 0.0)
    up_plane: tuple[float, float] = (0.0, 1.0)
    # a GenICam camera (source = "genicam:DEVICE", drivers/genicam.py): None leaves the camera's own
    exposure_us: Annotated[float, L.EXPOSURE_US] | None = None
    gain_db: Annotated[float, L.GAIN_DB] | None = None
    trigger: Annotated[str, Text(max_len=40, empty=False, hint="off, software, Line0, Line1, ...")] = "off"
    pixel_format: Annotated[str, Text(max_len=40, empty=False,
                                      hint="Mono8, BayerRG8, RGB8, ...")] | None = None
    timeout_s: Annotated[float, L.TIMEOUT_S] = 2.0

    def __post_init__(self) -> None:
        ax, ay = _direction("base_axis_plane", self.base_axis_plane)
        ux, uy = _direction("up_plane", self.up_plane)
        object.__setattr__(self, "base_axis_plane", (ax, ay))   # unit vectors (idempotent)
        object.__setattr__(self, "up_plane", (ux, uy))
        if abs(ax * uy - ay * ux) < 0.1:  # the two directions must span the plane (> ~6° apart)
            raise Invalid("up_plane", f"{list(self.up_plane)} is (nearly) parallel to base_axis_plane "
                                      f"{list(self.base_axis_plane)}: up_plane must point across the robot's "
                                      "base axis (e.g. [0, 1] with base_axis_plane [1, 0])")


@dataclass(frozen=True)
class SafetyConfig:
    heartbeat_timeout_s: Timeout = 0.5
    overload_action: Literal["stop", "disable"] = "stop"
    check_period_s: Annotated[float, L.PERIOD_S] = 0.01
    #: rate of the host's own HEARTBEAT (0x700 + [bench] host_node) on every bus; 0 = off
    host_heartbeat_hz: Annotated[float, L.HEARTBEAT_HZ] = 10.0
    #: its frame: "bench" (bench.dbc HEARTBEAT, 2 bytes), "cia301" (1 byte, the NMT state) or "auto" (the
    #: CiA 301 one on a bus that carries only CANopen devices; `drivers.device_protocols`)
    host_heartbeat_format: Literal["auto", "bench", "cia301"] = "auto"


def parse_host_port(text: str) -> tuple[str, int] | None:
    """("HOST", PORT) of "HOST:PORT" / "[IPv6]:PORT", None when it is not of that form."""
    host, sep, port = text.strip().rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) <= 65535:
        return None
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    return host, int(port)


@dataclass(frozen=True)
class OperatorConfig:
    """``[operator]``: where the operator's steps can be asked for (`drivers.operator`)."""

    #: "HOST:PORT" of the operator channel (JSON lines over TCP)
    channel: Annotated[str, Text(max_len=300, empty=False, hint="HOST:PORT, e.g. '127.0.0.1:47800'")]
    #: how long an operator step may take before the run stops with an error
    timeout_s: Timeout = 60.0

    def __post_init__(self) -> None:
        if parse_host_port(self.channel) is None:
            raise Invalid("channel", f"expected HOST:PORT (e.g. '127.0.0.1:47800'), got {self.channel!r}")

    @property
    def host(self) -> str:
        return cast(tuple[str, int], parse_host_port(self.channel))[0]

    @property
    def port(self) -> int:
        return cast(tuple[str, int], parse_host_port(self.channel))[1]


@dataclass(frozen=True)
class BenchTable:
    """The ``[bench]`` table."""

    #: default: the config file's name
    name: Label = "bench"
    description: Annotated[str, Text(max_len=4000, multiline=True)] = ""
    #: the wire protocol, relative to the config file (default drivers/bench.dbc)
    dbc: Path | None = None
    host_node: NodeId = DEFAULT_HOST_NODE
    #: the station's run catalogue, relative to the config file (read by bench/campaigns/catalog)
    catalog: Path | None = None


@dataclass(frozen=True)
class BenchConfig:
    """The whole bench: parsed from TOML by `load_config`."""

    path: Path | None
    name: str
    buses: dict[str, BusConfig]
    actuators: dict[str, ActuatorConfig]
    loadcells: dict[str, ForceSensorConfig]
    tension: ForceSensorConfig | None
    imu: ImuConfig | None
    camera: CameraConfig | None
    safety: SafetyConfig
    #: the [sim] table as read (the simulated bench parses and checks it: drivers/sim/options.py)
    sim: dict[str, Any]
    raw: dict[str, Any]
    description: str = ""
    #: the wire protocol ([bench] dbc, relative to the config file; default drivers/bench.dbc)
    dbc_path: Path = DBC_PATH
    #: node id of the host's HEARTBEAT (0x700 + host_node), supervised by the devices' watchdogs
    host_node: int = DEFAULT_HOST_NODE
    #: ``[operator]``: the channel that performs the operator's steps (None: a person at the terminal)
    operator: OperatorConfig | None = None
    #: the [robot] table as read (checked): overrides of the papers' prototypes, per parameter set
    robot: dict[str, Any] = field(default_factory=dict)

    def robot_tables(self) -> dict[str, dict[str, Any]]:
        """The robot description: the prototypes with this config's [robot] overrides (`models.robot`)."""
        from models.robot import robot_tables

        return robot_tables(self.robot, str(self.path or "<config>"))

    @property
    def force_sensors(self) -> dict[str, ForceSensorConfig]:
        """Load cells and the tension sensor, by name."""
        out = dict(self.loadcells)
        if self.tension is not None:
            out[self.tension.name] = self.tension
        return out

    def to_dict(self) -> dict[str, Any]:
        """The raw TOML tables (JSON-able), for the log's metadata."""
        return json_safe(self.raw, default=str)

    def variant(self, label: str, edit: Callable[[dict[str, Any]], None]) -> BenchConfig:
        """This config with its TOML tables changed by `edit(tables)` (on a copy) and checked again
        as a whole; errors name the file and `label` (what changed it)."""
        raw = copy.deepcopy(self.raw)
        edit(raw)
        return parse_config(raw, source=f"{self.path or '<config>'} ({label})", path=self.path)


# --------------------------------------------------------------------------- python-can buses
_DOC_PARAM = re.compile(r":param\s+(?:[^:\n]*?\s)?(\w+)\s*:")


@functools.cache
def bus_parameters(interface: str) -> frozenset[str] | None:
    """The keyword parameters of python-can interface `interface` (its bus class's signature and
    documented ``:param`` entries, and `can.BusABC`'s); None when its driver module cannot be
    imported here (then `can.Bus` itself reports what is missing when the bus opens)."""
    import can
    from can.interfaces import BACKENDS

    if interface not in BACKENDS:
        return None
    module, cls_name = BACKENDS[interface]
    try:
        cls = getattr(importlib.import_module(module), cls_name)
    except Exception:  # a vendor driver that is not installed on this machine
        return None
    names: set[str] = set()
    for fn in (cls.__init__, can.BusABC.__init__):
        names |= {p.name for p in inspect.signature(fn).parameters.values()
                  if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and p.name != "self"}
    names |= set(_DOC_PARAM.findall(f"{cls.__init__.__doc__ or ''}\n{cls.__doc__ or ''}"))
    return frozenset(names - {"kwargs", "args", "config_context", "context"})


def _interfaces() -> list[str]:
    from can.interfaces import VALID_INTERFACES

    return sorted(VALID_INTERFACES)


# --------------------------------------------------------------------------- parsing
def _err(source: str, table: str, key: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: [{table}] {key}: {msg}" if key else f"{source}: [{table}] {msg}")


def _tables(data: Any, table: str, source: str) -> dict[str, Any]:
    """A table of named sub-tables ([buses], [actuators], ...), its names checked."""
    if not isinstance(data, dict):
        raise _err(source, table, "", f"must be a table, got {data!r}")
    for name in data:
        problem = L.DEVICE_NAME.problem(name)
        if problem:
            raise _err(source, f"{table}.{name}", "", problem)
    return data


def _parse_bus(name: str, data: Any, source: str) -> BusConfig:
    table = f"buses.{name}"
    if not isinstance(data, dict):
        raise _err(source, table, "", f"must be a table, got {data!r}")
    own = ("interface", "channel", "bitrate", "sync_period_ms")
    rest = {k: v for k, v in data.items() if k not in own}
    cfg = from_dict(BusConfig, {k: v for k, v in data.items() if k in own}, source, table,
                    given={"name": name, "kwargs": rest})
    valid = _interfaces()
    if cfg.interface not in valid:
        raise _err(source, table, "interface", f"{cfg.interface!r} is not a python-can interface"
                   f"{did_you_mean(cfg.interface, valid)}; the interfaces: {', '.join(valid)}")
    params = bus_parameters(cfg.interface)
    if params is not None:
        unknown = [k for k in rest if k not in params]
        if unknown:
            raise _err(source, table, "", unknown_keys_message(unknown, sorted(set(own) | params))
                       + f" (the parameters of python-can's {cfg.interface!r} interface)")
    return cfg


def _device(cls: type, name: str, table: str, data: Any, source: str, buses: dict[str, BusConfig],
            safety: SafetyConfig, **given: Any) -> Any:
    """A device table through the converter, with the defaults that depend on the rest of the config."""
    defaults: dict[str, Any] = {
        "heartbeat_timeout_s": safety.heartbeat_timeout_s,
        "data_timeout_s": lambda v: v["heartbeat_timeout_s"],
        "home_speed_mm_s": lambda v: min(5.0, v["max_speed_mm_s"]),
    }
    if len(buses) == 1:
        defaults["bus"] = next(iter(buses))
    cfg: Any = from_dict(cls, data, source, table, given={"name": name, **given}, defaults=defaults)
    if cfg.bus not in buses:
        raise _err(source, table, "bus", f"unknown bus {cfg.bus!r}; the config defines "
                                         f"[buses.{'|'.join(buses) or '?'}]")
    return cfg


def parse_actuator(name: str, kind: str, where: str, data: Any, source: str, buses,
                   safety: SafetyConfig) -> ActuatorConfig:
    """The keys of an ``[actuators.NAME]`` table every protocol shares (the bench protocol's whole table;
    other protocols parse their own keys and hand the rest here)."""
    return _device(ActuatorConfig, name, where, data, source, buses, safety)


def parse_force(name: str, kind: str, where: str, data: Any, source: str, buses,
                safety: SafetyConfig) -> ForceSensorConfig:
    """The keys of a force-sensor table every protocol shares (the bench protocol's whole table)."""
    return _device(ForceSensorConfig, name, where, data, source, buses, safety, kind=kind)


def parse_config(data: dict[str, Any], *, source: str = "<config>", path: Path | None = None) -> BenchConfig:
    """Parse the tables of a bench config (already read from TOML)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a bench config must be a TOML table")
    unknown = [k for k in data if k not in TABLES]
    if unknown:
        raise ConfigError(f"{source}: top level: {unknown_keys_message(unknown, list(TABLES))}")
    bench = from_dict(BenchTable, data.get("bench", {}), source, "bench",
                      defaults={"name": path.stem if path else "bench"})
    dbc_path = DBC_PATH
    if bench.dbc is not None and str(bench.dbc):
        dbc_path = bench.dbc
        if not dbc_path.is_absolute() and path is not None:
            dbc_path = path.parent / dbc_path
        if not dbc_path.is_file():
            raise ConfigError(f"{source}: [bench] dbc: file {str(dbc_path)!r} not found")
    host_node = bench.host_node
    safety = from_dict(SafetyConfig, data.get("safety", {}), source, "safety")

    buses = {n: _parse_bus(n, d, source) for n, d in _tables(data.get("buses", {}), "buses", source).items()}
    devices_present = any(k in data for k in ("actuators", "loadcells", "tension"))
    if devices_present and not buses:
        raise ConfigError(f"{source}: [buses] missing: CAN devices need at least one [buses.NAME] table")

    parse_device = device_protocols.parse_device  # each table through the parser of its protocol
    actuators = {n: parse_device(n, "actuator", f"actuators.{n}", d, source, buses, safety)
                 for n, d in _tables(data.get("actuators", {}), "actuators", source).items()}
    loadcells = {n: parse_device(n, "loadcell", f"loadcells.{n}", d, source, buses, safety)
                 for n, d in _tables(data.get("loadcells", {}), "loadcells", source).items()}
    tension = None
    if "tension" in data:
        td = data["tension"]
        if not isinstance(td, dict):
            raise _err(source, "tension", "", f"must be a table, got {td!r}")
        tname = td.get("name", "tension")
        problem = L.DEVICE_NAME.problem(tname) if isinstance(tname, str) else \
            f"expected {describe(str)}, got {tname!r}"
        if problem:
            raise _err(source, "tension", "name", problem)
        tension = parse_device(tname, "tension", "tension", {k: v for k, v in td.items() if k != "name"},
                               source, buses, safety)

    # device names: unique per bench (faults, plans and the device commands name a device by it)
    named: dict[str, str] = {}
    for table, names in (("actuators", actuators), ("loadcells", loadcells),
                         ("tension", {tension.name: tension} if tension is not None else {})):
        for n in names:
            here = f"{table}.{n}" if table != "tension" else "tension"
            if n in named:
                raise ConfigError(
                    f"{source}: [{here}] the device name {n!r} is also [{named[n]}]: device names must be "
                    "unique per bench (faults, plans and the device commands name a device by it); "
                    "rename one")
            named[n] = here

    # node ids: unique per bus across every device (HEARTBEAT 0x700+node is shared by all nodes)
    seen: dict[tuple[str, int], str] = {}
    devices: list[ActuatorConfig | ForceSensorConfig] = [*actuators.values(), *loadcells.values()]
    for dev in devices + ([tension] if tension is not None else []):
        key = (dev.bus, dev.node)
        if key in seen:
            raise ConfigError(
                f"{source}: [{named.get(dev.name, dev.name)}] node {dev.node} on bus {dev.bus!r} is already "
                f"used by {seen[key]!r}; node ids must be unique per bus (heartbeat 0x700+node)")
        seen[key] = dev.name
        if dev.node == host_node:
            raise ConfigError(
                f"{source}: [bench] host_node {host_node} is also the node id of {dev.name!r} on bus "
                f"{dev.bus!r}; the host's HEARTBEAT (0x700+host_node) needs a node id of its own")

    imu = from_dict(ImuConfig, data["imu"], source, "imu") if "imu" in data else None
    camera = None
    if "camera" in data:
        camera = from_dict(CameraConfig, data["camera"], source, "camera")
        cal = camera.calibration
        if cal is not None and not str(cal):
            camera = _replace(camera, calibration=None)
        elif cal is not None and not cal.is_absolute() and path is not None:
            camera = _replace(camera, calibration=path.parent / cal)
    operator = from_dict(OperatorConfig, data["operator"], source, "operator") if "operator" in data else None
    sim = data.get("sim", {})
    if not isinstance(sim, dict):
        raise ConfigError(f"{source}: [sim] must be a table")
    robot = data.get("robot", {})
    if not isinstance(robot, dict):
        raise ConfigError(f"{source}: [robot] must be a table of parameter sets ([robot.gccr], ...)")
    if robot:   # checked here: a bad description is an error of the config, before anything opens
        from models.robot import robot_tables

        robot_tables(robot, source)
    return BenchConfig(
        path=path,
        name=bench.name,
        description=bench.description,
        buses=buses,
        actuators=actuators,
        loadcells=loadcells,
        tension=tension,
        imu=imu,
        camera=camera,
        safety=safety,
        sim=dict(sim),
        raw=data,
        dbc_path=dbc_path,
        host_node=host_node,
        operator=operator,
        robot=dict(robot),
    )


def _replace(obj: Any, **changes: Any) -> Any:
    import dataclasses

    return dataclasses.replace(obj, **changes)


def camera_calibration_problem(cfg: BenchConfig | None) -> str | None:
    """What is wrong with the [camera] calibration file a real run will read (None: nothing,
    also when there is no camera or the camera is simulated)."""
    if cfg is None or cfg.camera is None:
        return None
    cam = cfg.camera
    if cam.calibration is None or cam.source == "sim":
        return None
    where = f"{cfg.path}: " if cfg.path is not None else ""
    if not cam.calibration.is_file():
        return (f"{where}[camera] calibration = {str(cam.calibration)!r}: file not found (make one with "
                "`bench vision calibrate`, or fix the path; it is relative to the config file)")
    return None


def load_config(path: BenchConfig | str | Path) -> BenchConfig:
    """Read and validate a bench config TOML file. Raises ConfigError naming the key and the file."""
    if isinstance(path, BenchConfig):
        return path
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"bench config {str(p)!r} not found (use --config FILE or --sim)")
    data = load_toml(p, what="bench config")
    return parse_config(data, source=str(p), path=p)


def load_sim_config() -> BenchConfig:
    """The shipped simulated-bench config (`drivers/bench.sim.toml`)."""
    return load_config(SIM_CONFIG_PATH)


