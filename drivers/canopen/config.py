"""Config of CANopen devices: ``protocol = "cia402"`` actuators and ``protocol = "canopen-ai"`` force sensors.

The standard keys of ``[actuators.NAME]`` / ``[loadcells.NAME]`` / ``[tension]`` keep their meaning and
checks (`drivers.config`); the CANopen keys are read here (docs/canopen.md lists them). The result is a
subclass of the bench-protocol config, so every reader of `ActuatorConfig` / `ForceSensorConfig`
(engine, plans, experiments, the simulated bench) sees the same fields.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import ConfigError
from drivers.config import ActuatorConfig, ForceSensorConfig

EDS_DIR = Path(__file__).resolve().parent / "eds"
GENERIC_DRIVE_EDS = EDS_DIR / "generic-cia402.eds"
GENERIC_AMPLIFIER_EDS = EDS_DIR / "generic-cia404-ai.eds"

ACTUATOR_PROTOCOLS = ("bench", "cia402")
FORCE_PROTOCOLS = ("bench", "canopen-ai")
#: homing methods the host accepts (CiA 402 0x6098): limit switch (with/without index pulse), current position
HOMING_METHODS = {1: "low", 2: "high", 17: "low", 18: "high", 35: None, 37: None}
I32_MAX = 2**31 - 1


@dataclass(frozen=True)
class CanopenIdentity:
    """Expected 0x1018 identity (None: not checked)."""

    vendor_id: int | None = None
    product_code: int | None = None
    revision: int | None = None


@dataclass(frozen=True)
class CanopenNodeConfig:
    """The keys every CANopen device of the rig has besides its ``protocol`` and ``eds``."""

    identity: CanopenIdentity = CanopenIdentity()
    #: producer heartbeat time written to 0x1017 (ms)
    heartbeat_ms: int = 100
    sdo_timeout_s: float = 0.3


@dataclass(frozen=True)
class Cia402ActuatorConfig(CanopenNodeConfig, ActuatorConfig):
    """A CiA 402 drive on a lead screw: positions in drive counts = sign · counts_per_mm · mm."""

    protocol: str = "cia402"
    eds: Path = GENERIC_DRIVE_EDS
    counts_per_mm: float = 1.0
    #: drive velocity units (0x606C, 0x6081, 0x60FF) per mm/s, acceleration units (0x6083..85) per mm/s²
    velocity_units_per_mm_s: float = 1.0
    accel_units_per_mm_s2: float = 1.0
    sign: int = 1
    homing_method: int = 17
    #: drive-side watchdog on the host's heartbeat (0x1016), s; 0 = not configured
    host_timeout_s: float = 0.5
    following_error_mm: float = 0.5
    rated_current_a: float | None = None

    def counts(self, position_mm: float) -> int:
        return int(round(self.sign * self.counts_per_mm * position_mm))

    def mm(self, counts: int) -> float:
        return self.sign * counts / self.counts_per_mm

    def velocity_units(self, v_mm_s: float) -> int:
        return int(round(self.sign * self.velocity_units_per_mm_s * v_mm_s))

    def mm_s(self, units: int) -> float:
        return self.sign * units / self.velocity_units_per_mm_s


@dataclass(frozen=True)
class CanopenForceConfig(CanopenNodeConfig, ForceSensorConfig):
    """A CANopen (CiA 301/404) amplifier: newtons = gain_n_per_count · process value + offset_n, with
    gain_n_per_count = sign · force_per_count_n."""

    protocol: str = "canopen-ai"
    eds: Path = GENERIC_AMPLIFIER_EDS
    pv_index: int = 0x9130
    pv_subindex: int = 1
    #: AI status (bit 0 not valid, bit 1 positive overload, bit 2 negative overload); 0 = not mapped
    status_index: int = 0x6150
    status_subindex: int = 1
    offset_index: int = 0x6124


_COMMON_KEYS = {
    "protocol",
    "node_id",
    "eds",
    "vendor_id",
    "product_code",
    "revision",
    "heartbeat_ms",
    "sdo_timeout_s",
}
ACTUATOR_KEYS = _COMMON_KEYS | {
    "counts_per_mm",
    "encoder_counts_per_rev",
    "velocity_units_per_mm_s",
    "accel_units_per_mm_s2",
    "sign",
    "homing_method",
    "host_timeout_s",
    "following_error_mm",
    "rated_current_a",
}
FORCE_KEYS = _COMMON_KEYS | {
    "force_per_count_n",
    "sign",
    "pv_index",
    "pv_subindex",
    "status_index",
    "status_subindex",
    "offset_index",
}


class _Keys:
    """Typed getters for the CANopen keys of one table (errors name the file, table and key)."""

    def __init__(self, data: dict, where: str, source: str):
        self.data, self.where, self.source = data, where, source

    def err(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.source}: [{self.where}] {key}: {msg}")

    def number(self, key: str, default: Any, *, positive: bool = False) -> Any:
        v = self.data.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.err(key, f"expected a finite number, got {v!r}")
        if positive and not v > 0:
            raise self.err(key, f"must be > 0, got {v!r}")
        return float(v)

    def integer(self, key: str, default: Any, lo: int | None = None, hi: int | None = None) -> Any:
        v = self.data.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(key, f"expected an integer, got {v!r}")
        if lo is not None and v < lo or hi is not None and v > hi:
            raise self.err(key, f"must be in [{lo}, {hi}], got {v}")
        return v

    def sign(self) -> int:
        v = self.data.get("sign", 1)
        if v not in (1, -1) or isinstance(v, bool):
            raise self.err("sign", f"must be 1 or -1 (direction of the drive's counts), got {v!r}")
        return int(v)

    def eds(self, default: Path, base_dir: Path | None) -> Path:
        v = self.data.get("eds")
        if v is None:
            return default
        if not isinstance(v, str) or not v:
            raise self.err("eds", f"expected a file name, got {v!r}")
        p = Path(v)
        if not p.is_absolute():
            cands = [base_dir / p] if base_dir is not None else []
            cands += [EDS_DIR / p, Path.cwd() / p]
            p = next((c for c in cands if c.is_file()), cands[0])
        if not p.is_file():
            raise self.err(
                "eds",
                f"EDS file {str(p)!r} not found (relative to the config file; the shipped "
                f"generic ones are {GENERIC_DRIVE_EDS.name} and {GENERIC_AMPLIFIER_EDS.name})",
            )
        return p

    def identity(self) -> CanopenIdentity:
        return CanopenIdentity(
            self.integer("vendor_id", None, 0, 0xFFFFFFFF),
            self.integer("product_code", None, 0, 0xFFFFFFFF),
            self.integer("revision", None, 0, 0xFFFFFFFF),
        )


def _split(data: Any, keys: set[str], where: str, source: str) -> tuple[dict, dict]:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: [{where}] must be a table, got {type(data).__name__}")
    std = {k: v for k, v in data.items() if k not in keys}
    own = {k: v for k, v in data.items() if k in keys}
    if "node_id" in own:
        if "node" in std and std["node"] != own["node_id"]:
            raise ConfigError(
                f"{source}: [{where}] node and node_id differ ({std['node']} vs {own['node_id']}); "
                "give one of them"
            )
        std["node"] = own["node_id"]
    return std, own


def _base_dir(source: str) -> Path | None:
    p = Path(source)
    return p.parent if p.suffix == ".toml" else None


def _nonneg(k: _Keys, key: str, default: float) -> float:
    v = k.number(key, default)
    if v < 0:
        raise k.err(key, f"must be >= 0 (0 = not configured), got {v:g}")
    return v


def _heartbeat_ms(k: _Keys, heartbeat_timeout_s: float) -> int:
    """``heartbeat_ms`` (1..65535), at most half the host's ``heartbeat_timeout_s``."""
    hb_ms = k.integer("heartbeat_ms", 100, 1, 65535)
    if hb_ms / 1000.0 * 2 > heartbeat_timeout_s:
        raise k.err(
            "heartbeat_ms",
            f"{hb_ms} ms is more than half of heartbeat_timeout_s = "
            f"{heartbeat_timeout_s:g} s: one late heartbeat would trip",
        )
    return hb_ms


def parse_actuator(name: str, data: Any, source: str, buses, safety, parse_standard) -> ActuatorConfig:
    """``[actuators.NAME]`` with ``protocol = "cia402"`` (`parse_standard` checks the standard keys)."""
    where = f"actuators.{name}"
    std, own = _split(data, ACTUATOR_KEYS, where, source)
    k = _Keys(own, where, source)
    base = parse_standard(name, std, source, buses, safety)
    cpm = k.number("counts_per_mm", None, positive=True)
    if cpm is None:
        enc = k.number("encoder_counts_per_rev", None, positive=True)
        if enc is not None:
            if base.lead_mm is None:
                raise k.err("encoder_counts_per_rev", "needs lead_mm (the screw lead) to give counts per mm")
            cpm = enc / base.lead_mm
        elif base.steps_per_mm is not None:
            cpm = base.steps_per_mm
        else:
            raise k.err(
                "counts_per_mm", "missing: give counts_per_mm, or encoder_counts_per_rev with lead_mm"
            )
    lo, hi = base.travel_mm
    if max(abs(lo), abs(hi)) * cpm > I32_MAX:
        raise k.err(
            "counts_per_mm",
            f"{cpm:g} counts/mm puts the travel [{lo:g}, {hi:g}] mm outside the "
            "drive's 32-bit position range",
        )
    method = k.integer("homing_method", 17 if base.home == "low" else 18)
    if method not in HOMING_METHODS:
        raise k.err(
            "homing_method",
            f"{method} not supported; use one of {', '.join(map(str, HOMING_METHODS))} (CiA 402 0x6098)",
        )
    side = HOMING_METHODS[method]
    if side is not None and side != base.home:
        raise k.err(
            "homing_method",
            f"method {method} homes on the {side} limit switch but home = {base.home!r}; make them agree",
        )
    hb_ms = _heartbeat_ms(k, base.heartbeat_timeout_s)
    rate = base.status_rate_hz
    if rate > 1000:
        raise ConfigError(
            f"{source}: [{where}] status_rate_hz: {rate:g} Hz exceeds 1000 Hz (the TPDO event "
            "timer counts whole milliseconds)"
        )
    vel = k.number("velocity_units_per_mm_s", cpm, positive=True)
    acc = k.number("accel_units_per_mm_s2", cpm, positive=True)
    if base.max_speed_mm_s * vel > I32_MAX or base.max_accel_mm_s2 * acc > I32_MAX:
        raise k.err(
            "velocity_units_per_mm_s", "the max speed / acceleration do not fit the drive's 32-bit units"
        )
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(ActuatorConfig)}
    return Cia402ActuatorConfig(
        **fields,
        protocol="cia402",
        eds=k.eds(GENERIC_DRIVE_EDS, _base_dir(source)),
        counts_per_mm=cpm,
        velocity_units_per_mm_s=vel,
        accel_units_per_mm_s2=acc,
        sign=k.sign(),
        homing_method=method,
        identity=k.identity(),
        heartbeat_ms=hb_ms,
        host_timeout_s=_nonneg(k, "host_timeout_s", 0.5),
        following_error_mm=k.number("following_error_mm", 0.5, positive=True),
        rated_current_a=k.number("rated_current_a", None, positive=True),
        sdo_timeout_s=k.number("sdo_timeout_s", 0.3, positive=True),
    )


def parse_force(
    name: str, kind: str, where: str, data: Any, source: str, buses, safety, parse_standard
) -> ForceSensorConfig:
    """A force sensor table with ``protocol = "canopen-ai"``."""
    std, own = _split(data, FORCE_KEYS, where, source)
    k = _Keys(own, where, source)
    per = k.number("force_per_count_n", None)
    if per is not None:
        if "gain_n_per_count" in std:
            raise k.err("force_per_count_n", "give either force_per_count_n (with sign) or gain_n_per_count")
        if per == 0:
            raise k.err("force_per_count_n", "must not be 0")
        std["gain_n_per_count"] = k.sign() * per
    elif "sign" in own:
        raise k.err("sign", "needs force_per_count_n")
    base = parse_standard(name, kind, where, std, source, buses, safety)
    if base.rate_hz > 1000:
        raise ConfigError(
            f"{source}: [{where}] rate_hz: {base.rate_hz:g} Hz exceeds 1000 Hz (the TPDO event "
            "timer counts whole milliseconds)"
        )
    hb_ms = _heartbeat_ms(k, base.heartbeat_timeout_s)
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(ForceSensorConfig)}
    return CanopenForceConfig(
        **fields,
        protocol="canopen-ai",
        eds=k.eds(GENERIC_AMPLIFIER_EDS, _base_dir(source)),
        pv_index=k.integer("pv_index", 0x9130, 0x1000, 0xFFFF),
        pv_subindex=k.integer("pv_subindex", 1, 0, 255),
        status_index=k.integer("status_index", 0x6150, 0, 0xFFFF),
        status_subindex=k.integer("status_subindex", 1, 0, 255),
        offset_index=k.integer("offset_index", 0x6124, 0, 0xFFFF),
        identity=k.identity(),
        heartbeat_ms=hb_ms,
        sdo_timeout_s=k.number("sdo_timeout_s", 0.3, positive=True),
    )


def protocol_of(data: Any, where: str, source: str, allowed: tuple[str, ...]) -> str:
    """The table's ``protocol`` key (default "bench"), checked."""
    p = data.get("protocol", "bench") if isinstance(data, dict) else "bench"
    if p not in allowed:
        raise ConfigError(
            f"{source}: [{where}] protocol: must be one of {', '.join(map(repr, allowed))}, got {p!r}"
        )
    return p


def actuator_table(name: str, data: dict, source: str, buses, safety, standard) -> ActuatorConfig:
    """Dispatch an ``[actuators.NAME]`` table that has a ``protocol`` key."""
    p = protocol_of(data, f"actuators.{name}", source, ACTUATOR_PROTOCOLS)
    if p == "bench":
        return standard(name, {k: v for k, v in data.items() if k != "protocol"}, source, buses, safety)
    return parse_actuator(name, data, source, buses, safety, standard)


def force_table(
    name: str, kind: str, where: str, data: dict, source: str, buses, safety, standard
) -> ForceSensorConfig:
    """Dispatch a force-sensor table that has a ``protocol`` key."""
    p = protocol_of(data, where, source, FORCE_PROTOCOLS)
    if p == "bench":
        return standard(
            name, kind, where, {k: v for k, v in data.items() if k != "protocol"}, source, buses, safety
        )
    return parse_force(name, kind, where, data, source, buses, safety, standard)
