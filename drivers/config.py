"""The bench config: which devices exist, on which bus, with which calibration and limits.

A bench config is a TOML file (documented example: `drivers/bench.example.toml`;
the simulated bench: `drivers/bench.sim.toml`) parsed into typed, frozen
dataclasses by `load_config(path)`. Every bad or missing key raises
`bench.errors.ConfigError` naming the key, the file and what is expected.

Tables:

``[bench]``       name, description, dbc (the wire protocol; default drivers/bench.dbc), host_node
``[safety]``      heartbeat_timeout_s, overload_action ("stop" | "disable"), check_period_s,
                  host_heartbeat_hz (the host's own HEARTBEAT, which the devices' watchdogs supervise)
``[buses.NAME]``  interface, channel, bitrate + any extra python-can kwargs (passed through)
``[actuators.NAME]`` bus, node, travel_mm = [lo, hi], max_speed_mm_s, max_accel_mm_s2, ...
``[loadcells.NAME]`` / ``[tension]`` bus, node, gain_n_per_count, offset_n, overload_n, rate_hz,
                  data_timeout_s, stuck_timeout_s
``[imu]``         connection ("udpin:HOST:PORT", "udpout:HOST:PORT", "/dev/ttyUSB0"), baud, system_id
``[camera]``      source (index | file | URL | "sim"), width, height, calibration, base_mm, ...
``[operator]``    channel ("HOST:PORT"): a service that performs the operator's steps (mount a
                  fixture, hang a weight, engage the SAM) when asked — the served simulated bench
                  (`bench sim serve`) has one; timeout_s
``[sim]``         free-form, passed through as a dict to the simulated bench
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.errors import ConfigError

#: Directory of the shipped configs and the DBC.
DRIVERS_DIR = Path(__file__).resolve().parent
DBC_PATH = DRIVERS_DIR / "bench.dbc"
SIM_CONFIG_PATH = DRIVERS_DIR / "bench.sim.toml"
#: the host's node id on the bus ([bench] host_node): its HEARTBEAT is 0x700 + 127 = 0x77F
DEFAULT_HOST_NODE = 127
EXAMPLE_CONFIG_PATH = DRIVERS_DIR / "bench.example.toml"

OVERLOAD_ACTIONS = ("stop", "disable")
#: range of FORCE_DATA force_counts (signed 24 bit, bench.dbc)
ADC_MIN_COUNTS, ADC_MAX_COUNTS = -8388608, 8388607
HOME_DIRECTIONS = ("low", "high")
CAMERA_ENCODINGS = ("jpeg", "png", "none")


@dataclass(frozen=True)
class BusConfig:
    """One CAN bus, opened as ``can.Bus(interface=..., channel=..., bitrate=..., **kwargs)``."""

    name: str
    interface: str
    channel: str | int | None = None
    bitrate: int | None = None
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


@dataclass(frozen=True)
class ActuatorConfig:
    """A lead-screw actuator node (ACT_CMD 0x200+node, ACT_STATUS 0x280+node, HEARTBEAT 0x700+node).

    Positions are mm of the nut from the home switch; ``travel_mm`` are the soft
    travel limits checked before any command leaves the host.
    """

    name: str
    bus: str
    node: int
    travel_mm: tuple[float, float]
    max_speed_mm_s: float
    max_accel_mm_s2: float
    home: str = "low"
    home_speed_mm_s: float = 5.0
    lead_mm: float | None = None
    steps_per_mm: float | None = None
    heartbeat_timeout_s: float = 0.5
    #: no ACT_STATUS this long (heartbeat still present) trips the safety layer
    data_timeout_s: float = 0.5
    status_rate_hz: float = 100.0
    require_homed: bool = True
    position_tolerance_mm: float = 0.05
    role: str = ""
    #: the axial force the drive can push with (N; it stalls above); inf: not stated
    max_force_n: float = math.inf


@dataclass(frozen=True)
class ForceSensorConfig:
    """A load cell or the cable tension sensor (FORCE_DATA 0x300+node, FORCE_CMD 0x400+node).

    newtons = gain_n_per_count * counts + offset_n; |newtons| > overload_n trips safety.
    """

    name: str
    kind: str  # "loadcell" | "tension"
    bus: str
    node: int
    gain_n_per_count: float
    offset_n: float = 0.0
    overload_n: float = math.inf
    rate_hz: float = 500.0
    heartbeat_timeout_s: float = 0.5
    #: no FORCE_DATA this long trips the safety layer (the overload protection would be blind)
    data_timeout_s: float = 0.5
    #: raw counts bit-identical this long (and for at least `drivers.force.STUCK_MIN_SAMPLES`
    #: samples) trips the safety layer: a live bridge amplifier always shows a few counts of
    #: noise, a frozen ADC does not (0 disables the check)
    stuck_timeout_s: float = 0.5
    history_s: float = 20.0
    role: str = ""


@dataclass(frozen=True)
class ImuConfig:
    """The tip IMU over MAVLink (pymavlink connection string: udpin:/udpout:/serial device)."""

    connection: str
    baud: int = 115200
    system_id: int | None = None
    component_id: int | None = None
    source_system: int = 255
    source_component: int = 190
    heartbeat_timeout_s: float = 2.0
    gcs_heartbeat_period_s: float = 1.0
    poll_period_s: float = 0.005
    #: the MAVLink message recorded on /imu/raw (and converted to SI), see drivers/imu.py
    raw_message: str = "RAW_IMU"


@dataclass(frozen=True)
class CameraConfig:
    """The camera (cv2.VideoCapture source) and the robot base pose in the plane frame."""

    source: int | str
    width: int | None = None
    height: int | None = None
    fps: float | None = None
    calibration: Path | None = None
    encoding: str = "jpeg"
    jpeg_quality: int = 90
    base_mm: tuple[float, float] = (0.0, 0.0)
    base_axis_plane: tuple[float, float] = (1.0, 0.0)
    up_plane: tuple[float, float] = (0.0, 1.0)
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class OperatorConfig:
    """``[operator]``: where the operator's steps can be asked for (`drivers.operator`)."""

    #: "HOST:PORT" of the operator channel (JSON lines over TCP)
    channel: str
    host: str
    port: int
    #: how long an operator step may take before the run stops with an error
    timeout_s: float = 60.0


@dataclass(frozen=True)
class SafetyConfig:
    heartbeat_timeout_s: float = 0.5
    overload_action: str = "stop"
    check_period_s: float = 0.01
    #: rate of the host's own HEARTBEAT (0x700 + [bench] host_node) on every bus; 0 = off
    host_heartbeat_hz: float = 10.0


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
    sim: dict[str, Any]
    raw: dict[str, Any]
    description: str = ""
    #: the wire protocol ([bench] dbc, relative to the config file; default drivers/bench.dbc)
    dbc_path: Path = DBC_PATH
    #: node id of the host's HEARTBEAT (0x700 + host_node), supervised by the devices' watchdogs
    host_node: int = DEFAULT_HOST_NODE
    #: ``[operator]``: the channel that performs the operator's steps (None: a person at the terminal)
    operator: OperatorConfig | None = None

    @property
    def force_sensors(self) -> dict[str, ForceSensorConfig]:
        """Load cells and the tension sensor, by name."""
        out = dict(self.loadcells)
        if self.tension is not None:
            out[self.tension.name] = self.tension
        return out

    def to_dict(self) -> dict[str, Any]:
        """The raw TOML tables (JSON-able), for the log's metadata."""
        return _jsonable(self.raw)


# --------------------------------------------------------------------------- physical ranges
#: a supervision timeout longer than this is supervision switched off in all but name
MAX_TIMEOUT_S = 3600.0
#: device message rates (ACT_STATUS, FORCE_DATA) the host can service
MAX_STATUS_RATE_HZ = 2000.0
#: samples of force history kept per sensor (rate_hz · history_s): bounds the memory
MAX_HISTORY_SAMPLES = 2_000_000
#: the simulated bench's tick and plant rates ([sim] tick_hz, plant_hz, motion_hz, pump_hz)
MAX_SIM_RATE_HZ = 20_000.0
_TIMEOUT = "longer is supervision switched off"

# --------------------------------------------------------------------------- parsing


class _Table:
    """A TOML table being read: typed getters that name the key and the file on error."""

    def __init__(self, data: Any, where: str, source: str):
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: [{where}] must be a table, got {type(data).__name__}")
        self.data = data
        self.where = where
        self.source = source
        self.used: set[str] = set()

    def _err(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.source}: [{self.where}] {key}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise self._err(key, "missing (required)")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., *, positive=False, nonneg=False, finite=True,
               hi: float | None = None, why: str = "") -> Any:
        """A number; `positive` (> 0), `nonneg` (>= 0), `finite`, at most `hi` (the physical range,
        `why` says where it comes from); the default as given (which may be None)."""
        value = self.get(key, default)
        if value is None or value is default and not isinstance(value, int | float):
            return value  # None only where the caller's default is None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self._err(key, f"expected a number, got {value!r}")
        value = float(value)
        if math.isnan(value) or finite and not math.isfinite(value):
            raise self._err(key, f"must be a finite number, got {value!r}")
        if positive and not value > 0:
            raise self._err(key, f"must be > 0, got {value!r}")
        if nonneg and value < 0:
            raise self._err(key, f"must be >= 0, got {value!r}")
        if hi is not None and value > hi:
            raise self._err(key, f"{value!r} is outside its physical range (at most {hi:g}"
                                 + (f": {why}" if why else "") + ")")
        return value

    def integer(self, key: str, default: Any = ..., *, lo=None, hi=None) -> Any:
        """An integer in [lo, hi] (or the default, which may be None)."""
        value = self.get(key, default)
        if value is None or value is default and not isinstance(value, int):
            return value  # None only where the caller's default is None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self._err(key, f"expected an integer, got {value!r}")
        if lo is not None and value < lo or hi is not None and value > hi:
            raise self._err(key, f"must be in [{lo}, {hi}], got {value}")
        return value

    def string(self, key: str, default: Any = ..., *, choices=None) -> Any:
        """A string, one of `choices` when given (or the default, which may be None)."""
        value = self.get(key, default)
        if value is None or value is default and not isinstance(value, str):
            return value  # None only where the caller's default is None
        if not isinstance(value, str):
            raise self._err(key, f"expected a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self._err(key, f"must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return value

    def boolean(self, key: str, default: Any = ...) -> bool:
        value = self.get(key, default)
        if not isinstance(value, bool):
            raise self._err(key, f"expected true or false, got {value!r}")
        return value

    def pair(self, key: str, default: Any = ..., *, increasing=False) -> tuple[float, float]:
        value = self.get(key, default)
        if value is default and not isinstance(value, list | tuple):
            return value
        if (
            not isinstance(value, list | tuple)
            or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
            or not all(math.isfinite(v) for v in value)
        ):
            raise self._err(key, f"expected [a, b] (two finite numbers), got {value!r}")
        a, b = float(value[0]), float(value[1])
        if increasing and not a < b:
            raise self._err(key, f"expected [low, high] with low < high, got {value!r}")
        return (a, b)

    def reject_unknown(self, allowed: set[str]) -> None:
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            raise ConfigError(
                f"{self.source}: [{self.where}] unknown key(s) {', '.join(unknown)}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )

    def done(self) -> None:
        self.reject_unknown(self.used)


def _node(t: _Table) -> int:
    return t.integer("node", lo=1, hi=127)


def _parse_bus(name: str, data: Any, source: str) -> BusConfig:
    t = _Table(data, f"buses.{name}", source)
    interface = t.string("interface")
    channel = t.get("channel", None)
    if channel is not None and (isinstance(channel, bool) or not isinstance(channel, str | int)):
        raise t._err("channel", f"expected a string or an integer, got {channel!r}")
    bitrate = t.integer("bitrate", None, lo=1)
    kwargs = {k: v for k, v in data.items() if k not in ("interface", "channel", "bitrate")}
    return BusConfig(name=name, interface=interface, channel=channel, bitrate=bitrate, kwargs=kwargs)


def _parse_actuator(name: str, data: Any, source: str, buses, safety: SafetyConfig) -> ActuatorConfig:
    if isinstance(data, dict) and "protocol" in data:  # CANopen CiA 402 drives
        from drivers.canopen.config import actuator_table
        return actuator_table(name, data, source, buses, safety, _parse_actuator)
    t = _Table(data, f"actuators.{name}", source)
    bus = _bus_ref(t, buses)
    lo, hi = t.pair("travel_mm", increasing=True)
    max_speed = t.number("max_speed_mm_s", positive=True)
    if max_speed > 300.0:
        raise t._err("max_speed_mm_s", f"{max_speed} exceeds the protocol's 300 mm/s (bench.dbc act_speed)")
    if lo < -1000.0 or hi > 1000.0:
        raise t._err("travel_mm", f"[{lo}, {hi}] exceeds the protocol's ±1000 mm (bench.dbc act_position)")
    home_speed = t.number("home_speed_mm_s", min(5.0, max_speed), positive=True)
    hb = t.number("heartbeat_timeout_s", safety.heartbeat_timeout_s, positive=True, hi=MAX_TIMEOUT_S,
                  why=_TIMEOUT)
    status_rate = t.number("status_rate_hz", 100.0, positive=True, hi=MAX_STATUS_RATE_HZ,
                           why="what the host services per drive")
    if home_speed > max_speed:
        raise t._err("home_speed_mm_s", f"{home_speed} exceeds max_speed_mm_s = {max_speed}")
    cfg = ActuatorConfig(
        name=name,
        bus=bus,
        node=_node(t),
        travel_mm=(lo, hi),
        max_speed_mm_s=max_speed,
        max_accel_mm_s2=t.number("max_accel_mm_s2", positive=True, hi=100_000.0,
                                 why="10 g of a lead-screw stage"),
        home=t.string("home", "low", choices=HOME_DIRECTIONS),
        home_speed_mm_s=home_speed,
        lead_mm=t.number("lead_mm", None, positive=True),
        steps_per_mm=t.number("steps_per_mm", None, positive=True),
        heartbeat_timeout_s=hb,
        data_timeout_s=_data_timeout(t, hb, status_rate, "status_rate_hz"),
        status_rate_hz=status_rate,
        require_homed=t.boolean("require_homed", True),
        position_tolerance_mm=t.number("position_tolerance_mm", 0.05, positive=True, hi=10.0,
                                       why="a move is done within this"),
        role=t.string("role", ""),
        max_force_n=t.number("max_force_n", math.inf, positive=True, finite=False),
    )
    t.done()
    return cfg


def _parse_force(
    name: str, kind: str, where: str, data: Any, source: str, buses, safety
) -> ForceSensorConfig:
    if isinstance(data, dict) and "protocol" in data:  # CANopen CiA 301/404 amplifiers
        from drivers.canopen.config import force_table
        return force_table(name, kind, where, data, source, buses, safety, _parse_force)
    t = _Table(data, where, source)
    bus = _bus_ref(t, buses)
    gain = t.number("gain_n_per_count")
    if gain == 0.0:
        raise t._err("gain_n_per_count", "must not be 0")
    rate = t.number("rate_hz", 500.0, positive=True)
    hb = t.number("heartbeat_timeout_s", safety.heartbeat_timeout_s, positive=True, hi=MAX_TIMEOUT_S,
                  why=_TIMEOUT)
    if rate > 5000:
        raise t._err("rate_hz", f"{rate} exceeds the protocol's 5000 Hz (bench.dbc force_rate)")
    if rate < 1:
        raise t._err("rate_hz", f"{rate} is below the protocol's 1 Hz (bench.dbc force_rate)")
    offset = t.number("offset_n", 0.0)
    overload = t.number("overload_n", math.inf, positive=True, finite=False)
    ends = sorted((gain * ADC_MIN_COUNTS + offset, gain * ADC_MAX_COUNTS + offset))
    if math.isfinite(overload) and overload > max(abs(ends[0]), abs(ends[1])):
        raise t._err("overload_n", f"{overload:g} N can never be reached: the sensor's range is "
                                   f"{ends[0]:+.4g} … {ends[1]:+.4g} N (24-bit counts · gain_n_per_count "
                                   f"+ offset_n); lower it")
    cfg = ForceSensorConfig(
        name=name,
        kind=kind,
        bus=bus,
        node=_node(t),
        gain_n_per_count=gain,
        offset_n=offset,
        overload_n=overload,
        rate_hz=rate,
        heartbeat_timeout_s=hb,
        data_timeout_s=_data_timeout(t, hb, rate, "rate_hz"),
        stuck_timeout_s=t.number("stuck_timeout_s", 0.5, nonneg=True, hi=3600.0, why="0 turns it off"),
        history_s=t.number("history_s", 20.0, positive=True, hi=MAX_HISTORY_SAMPLES / rate,
                           why=f"{MAX_HISTORY_SAMPLES:,} samples at rate_hz = {rate:g}"),
        role=t.string("role", ""),
    )
    t.done()
    return cfg


def _data_timeout(t: _Table, default: float, rate_hz: float, rate_key: str) -> float:
    """data_timeout_s, at least two periods of the expected message rate (else it always trips)."""
    v = t.number("data_timeout_s", default, positive=True, hi=MAX_TIMEOUT_S, why=_TIMEOUT)
    if v < 2.0 / rate_hz:
        raise t._err("data_timeout_s", f"{v:g} s is shorter than two periods of {rate_key} = {rate_hz:g} "
                                       f"({2.0 / rate_hz:g} s): it would trip on every sample gap")
    return v


def _bus_ref(t: _Table, buses: dict[str, BusConfig]) -> str:
    if not t.has("bus") and len(buses) == 1:
        t.used.add("bus")
        return next(iter(buses))
    bus = t.string("bus")
    if bus not in buses:
        raise t._err("bus", f"unknown bus {bus!r}; the config defines [buses.{'|'.join(buses) or '?'}]")
    return bus


def _parse_imu(data: Any, source: str) -> ImuConfig:
    t = _Table(data, "imu", source)
    conn = t.string("connection")
    if not conn:
        raise t._err("connection", "must not be empty (e.g. 'udpin:127.0.0.1:14550' or '/dev/ttyACM0')")
    cfg = ImuConfig(
        connection=conn,
        baud=t.integer("baud", 115200, lo=1),
        system_id=t.integer("system_id", None, lo=1, hi=255),
        component_id=t.integer("component_id", None, lo=0, hi=255),
        source_system=t.integer("source_system", 255, lo=1, hi=255),
        source_component=t.integer("source_component", 190, lo=0, hi=255),
        heartbeat_timeout_s=t.number("heartbeat_timeout_s", 2.0, positive=True, hi=MAX_TIMEOUT_S,
                                     why=_TIMEOUT),
        gcs_heartbeat_period_s=t.number("gcs_heartbeat_period_s", 1.0, positive=True, hi=MAX_TIMEOUT_S),
        poll_period_s=t.number("poll_period_s", 0.005, positive=True, hi=1.0),
        raw_message=t.string("raw_message", "RAW_IMU", choices=("RAW_IMU", "SCALED_IMU", "SCALED_IMU2",
                                                                  "SCALED_IMU3", "HIGHRES_IMU")),
    )
    t.done()
    return cfg


def _parse_camera(data: Any, source: str, base_dir: Path | None) -> CameraConfig:
    t = _Table(data, "camera", source)
    src = t.get("source")
    if isinstance(src, bool) or not isinstance(src, int | str) or src == "":
        raise t._err("source", f"expected a device index, a file, a URL or 'sim', got {src!r}")
    cal = t.string("calibration", None)
    cal_path = None
    if cal:
        cal_path = Path(cal)
        if not cal_path.is_absolute() and base_dir is not None:
            cal_path = base_dir / cal_path
    known = {
        "source", "width", "height", "fps", "calibration", "encoding", "jpeg_quality",
        "base_mm", "base_axis_plane", "up_plane",
    }
    cfg = CameraConfig(
        source=src,
        width=t.integer("width", None, lo=1),
        height=t.integer("height", None, lo=1),
        fps=t.number("fps", None, positive=True, hi=1000.0),
        calibration=cal_path,
        encoding=t.string("encoding", "jpeg", choices=CAMERA_ENCODINGS),
        jpeg_quality=t.integer("jpeg_quality", 90, lo=1, hi=100),
        base_mm=t.pair("base_mm", (0.0, 0.0)),
        base_axis_plane=_unit(t, "base_axis_plane", (1.0, 0.0)),
        up_plane=_unit(t, "up_plane", (0.0, 1.0)),
        options={k: v for k, v in data.items() if k not in known},
    )
    (ax, ay), (ux, uy) = cfg.base_axis_plane, cfg.up_plane
    if abs(ax * uy - ay * ux) < 0.1:  # the two directions must span the plane (> ~6° apart)
        raise t._err("up_plane", f"{list(cfg.up_plane)} is (nearly) parallel to base_axis_plane "
                                 f"{list(cfg.base_axis_plane)}: up_plane must point across the robot's "
                                 "base axis (e.g. [0, 1] with base_axis_plane [1, 0])")
    return cfg


def parse_host_port(text: str) -> tuple[str, int] | None:
    """("HOST", PORT) of "HOST:PORT" / "[IPv6]:PORT", None when it is not of that form."""
    host, sep, port = text.strip().rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) <= 65535:
        return None
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    return host, int(port)


def _parse_operator(data: Any, source: str) -> OperatorConfig:
    t = _Table(data, "operator", source)
    channel = t.string("channel")
    addr = parse_host_port(channel)
    if addr is None:
        raise t._err("channel", f"expected HOST:PORT (e.g. '127.0.0.1:47800'), got {channel!r}")
    cfg = OperatorConfig(channel=channel, host=addr[0], port=addr[1],
                         timeout_s=t.number("timeout_s", 60.0, positive=True, hi=MAX_TIMEOUT_S))
    t.done()
    return cfg


def _unit(t: _Table, key: str, default) -> tuple[float, float]:
    x, y = t.pair(key, default)
    n = math.hypot(x, y)
    if n < 1e-9:
        raise t._err(key, "must be a non-zero direction [x, y]")
    return (x / n, y / n)


def _parse_safety(data: Any, source: str) -> SafetyConfig:
    t = _Table(data, "safety", source)
    cfg = SafetyConfig(
        heartbeat_timeout_s=t.number("heartbeat_timeout_s", 0.5, positive=True, hi=MAX_TIMEOUT_S,
                                     why=_TIMEOUT),
        overload_action=t.string("overload_action", "stop", choices=OVERLOAD_ACTIONS),
        check_period_s=t.number("check_period_s", 0.01, positive=True, hi=1.0),
        host_heartbeat_hz=t.number("host_heartbeat_hz", 10.0, nonneg=True),
    )
    if cfg.host_heartbeat_hz > 1000.0:
        raise t._err("host_heartbeat_hz", f"{cfg.host_heartbeat_hz:g} Hz is more than a heartbeat needs "
                                          "(10 Hz is usual; 0 turns it off)")
    t.done()
    return cfg


def _check_sim(sim: dict[str, Any], source: str) -> None:
    """Physical ranges of the [sim] table (the simulated bench reads it later): its rates, every
    number of its device tables, and the times of its [[sim.faults]]."""
    t = _Table(sim, "sim", source)
    for key in ("tick_hz", "plant_hz", "motion_hz", "pump_hz"):
        if key in sim:
            t.number(key, positive=True, hi=MAX_SIM_RATE_HZ, why="a tick per device frame is enough")

    def walk(value: Any, where: str, key: str) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, f"{where}.{key}" if key else where, str(k))
            return
        if isinstance(value, list):
            for i, v in enumerate(value):
                walk(v, where, f"{key}[{i}]")
            return
        if isinstance(value, bool) or not isinstance(value, int | float):
            return
        name = key.split("[")[0]
        bad = None
        if math.isnan(value):
            bad = "must be a number, got nan"
        elif name.endswith("_s") and not (0 <= value <= 1e6):
            bad = f"a duration must be finite and >= 0, got {value!r}"
        elif name.endswith("_hz") and not (0 < value <= 1e6):
            bad = f"a rate must be finite and > 0, got {value!r}"
        if bad:
            raise ConfigError(f"{source}: [{where}] {key}: {bad}")

    for sub in ("actuators", "loadcells", "tension", "imu", "camera", "plants"):
        if sub in sim:
            walk(sim[sub], f"sim.{sub}", "")
    faults = sim.get("faults", [])
    if not isinstance(faults, list):
        raise ConfigError(f"{source}: [[sim.faults]] must be an array of tables")
    for i, f in enumerate(faults):
        if not isinstance(f, dict):
            raise ConfigError(f"{source}: [[sim.faults]] entry {i + 1} must be a table, got {f!r}")
        ft = _Table(f, f"[sim.faults] entry {i + 1} ({f.get('kind', '?')})", source)
        for key in ("at_s", "duration_s", "delay_s"):
            if key in f:
                ft.number(key, nonneg=key == "at_s", positive=key != "at_s", hi=1e6)


def parse_config(data: dict[str, Any], *, source: str = "<config>", path: Path | None = None) -> BenchConfig:
    """Parse the tables of a bench config (already read from TOML)."""
    top = _Table(data, "top level", source)
    top.reject_unknown(
        {"bench", "safety", "buses", "actuators", "loadcells", "tension", "imu", "camera", "operator", "sim"}
    )
    bench = _Table(data.get("bench", {}), "bench", source)
    name = bench.string("name", path.stem if path else "bench")
    description = bench.string("description", "")
    dbc = bench.string("dbc", None)
    dbc_path = DBC_PATH
    if dbc:
        dbc_path = Path(dbc)
        if not dbc_path.is_absolute() and path is not None:
            dbc_path = path.parent / dbc_path
        if not dbc_path.is_file():
            raise ConfigError(f"{source}: [bench] dbc: file {str(dbc_path)!r} not found")
    host_node = bench.integer("host_node", DEFAULT_HOST_NODE, lo=1, hi=127)
    bench.done()
    safety = _parse_safety(data.get("safety", {}), source)

    buses_t = _Table(data.get("buses", {}), "buses", source)
    buses = {n: _parse_bus(n, d, source) for n, d in buses_t.data.items()}
    devices_present = any(k in data for k in ("actuators", "loadcells", "tension"))
    if devices_present and not buses:
        raise ConfigError(f"{source}: [buses] missing: CAN devices need at least one [buses.NAME] table")

    act_t = _Table(data.get("actuators", {}), "actuators", source)
    actuators = {n: _parse_actuator(n, d, source, buses, safety) for n, d in act_t.data.items()}
    lc_t = _Table(data.get("loadcells", {}), "loadcells", source)
    loadcells = {
        n: _parse_force(n, "loadcell", f"loadcells.{n}", d, source, buses, safety)
        for n, d in lc_t.data.items()
    }
    tension = None
    if "tension" in data:
        td = data["tension"]
        tname = td.get("name", "tension") if isinstance(td, dict) else "tension"
        td = {k: v for k, v in td.items() if k != "name"} if isinstance(td, dict) else td
        tension = _parse_force(tname, "tension", "tension", td, source, buses, safety)
        if tname in loadcells:
            raise ConfigError(f"{source}: [tension] name {tname!r} is also a [loadcells.{tname}]")

    # node ids: unique per bus across every device (HEARTBEAT 0x700+node is shared by all nodes)
    seen: dict[tuple[str, int], str] = {}
    for kind, devs in (("actuators", actuators), ("loadcells", loadcells), ("tension", {})):
        for dev in devs.values():
            key = (dev.bus, dev.node)
            if key in seen:
                raise ConfigError(
                    f"{source}: [{kind}.{dev.name}] node {dev.node} on bus {dev.bus!r} is already used by "
                    f"{seen[key]!r}; node ids must be unique per bus (heartbeat 0x700+node)"
                )
            seen[key] = dev.name
    if tension is not None:
        key = (tension.bus, tension.node)
        if key in seen:
            raise ConfigError(
                f"{source}: [tension] node {tension.node} on bus {tension.bus!r} "
                f"is already used by {seen[key]!r}"
            )

    for (bus_name, node), dev_name in seen.items():
        if node == host_node:
            raise ConfigError(
                f"{source}: [bench] host_node {host_node} is also the node id of {dev_name!r} on bus "
                f"{bus_name!r}; the host's HEARTBEAT (0x700+host_node) needs a node id of its own"
            )
    if tension is not None and tension.node == host_node:
        raise ConfigError(f"{source}: [bench] host_node {host_node} is also the node id of [tension]; "
                          "the host's HEARTBEAT (0x700+host_node) needs a node id of its own")

    imu = _parse_imu(data["imu"], source) if "imu" in data else None
    base_dir = path.parent if path is not None else None
    camera = _parse_camera(data["camera"], source, base_dir) if "camera" in data else None
    operator = _parse_operator(data["operator"], source) if "operator" in data else None
    sim = data.get("sim", {})
    if not isinstance(sim, dict):
        raise ConfigError(f"{source}: [sim] must be a table")
    _check_sim(sim, source)
    return BenchConfig(
        path=path,
        name=name,
        description=description,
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
    )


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
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"bench config {str(p)!r} not found (use --config FILE or --sim)") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"bench config {str(p)!r} is not UTF-8 text (byte {exc.start}: "
                          f"{exc.reason}); save it as UTF-8") from None
    except OSError as exc:
        raise ConfigError(f"bench config {str(p)!r} cannot be read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_config(data, source=str(p), path=p)


def load_sim_config() -> BenchConfig:
    """The shipped simulated-bench config (`drivers/bench.sim.toml`)."""
    return load_config(SIM_CONFIG_PATH)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, str | int | float | bool) or obj is None:
        return obj
    return str(obj)
