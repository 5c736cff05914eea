"""What a plan may know of the bench before and while it runs (`RigInfo`, `ActuatorInfo`), and the
bench config reduced to the devices a plan uses (the simulated bench then emulates only those), or
with swept plant truths and injected faults (`with_sim`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from common.jsonsafe import json_safe
from models.robot import robot_tables


@dataclass(frozen=True)
class ActuatorInfo:
    name: str
    limits_mm: tuple[float, float]
    max_speed_mm_s: float
    position_mm: float = 0.0
    home_speed_mm_s: float | None = None
    #: the axial force the drive can push with (N; it stalls above); inf: not stated
    max_force_n: float = math.inf


@dataclass(frozen=True)
class RigInfo:
    """What a plan and its checks may know about the bench (no live devices)."""

    actuators: Mapping[str, ActuatorInfo]
    loadcells: Mapping[str, float | None]  # name → capacity (N) or None
    tension: float | None | bool = False  # False: no tension sensor; else capacity (N) or None
    camera: bool = False
    imu: bool = False
    sim: bool = False
    config_path: str = "<config>"
    camera_frame: Mapping[str, Any] = field(default_factory=dict)  # base_mm, base_axis_plane, up_plane
    extra: Mapping[str, Any] = field(default_factory=dict)  # fixture geometry etc. from the config
    #: the robot description (`models.robot`: the prototypes with the config's [robot]); {}: not known
    robot: Mapping[str, Any] = field(default_factory=dict)

    @property
    def has_tension(self) -> bool:
        return self.tension is not False


def rig_info(rig, *, sim: bool | None = None) -> RigInfo:
    """What a plan may know of `rig`: device names, limits, capacities, the camera frame."""
    cfg = rig.config
    acts = {}
    for name, act in rig.actuators.items():
        lo, hi = act.limits_mm
        ac = cfg.actuators.get(name) if cfg is not None else None
        try:
            pos = float(act.state.position_mm)
        except Exception:
            pos = lo
        acts[name] = ActuatorInfo(name, (float(lo), float(hi)), float(act.max_speed_mm_s),
                                  pos if np.isfinite(pos) else lo,
                                  ac.home_speed_mm_s if ac is not None else None,
                                  max_force_n=ac.max_force_n if ac is not None else math.inf)
    cells = {name: _capacity(cfg.loadcells.get(name) if cfg is not None else None)
             for name in rig.loadcells}
    tension: Any = False
    if rig.tension is not None:
        tension = _capacity(cfg.tension if cfg is not None else None)
    cam = _camera_frame(cfg.camera) if cfg is not None else {}
    is_sim = (rig.capabilities.mode == "sim") if sim is None else sim
    return RigInfo(actuators=acts, loadcells=cells, tension=tension, camera=rig.camera is not None,
                   imu=rig.imu is not None, sim=is_sim,
                   config_path=str((cfg.path if cfg is not None else None) or "<sim config>"),
                   camera_frame=cam, extra=dict(cfg.sim or {}) if is_sim and cfg is not None else {},
                   robot=robot_of(cfg))


def rig_info_from_config(cfg, *, sim: bool) -> RigInfo:
    """`rig_info` from a bench config alone (before any device is opened)."""
    acts = {n: ActuatorInfo(n, (float(a.travel_mm[0]), float(a.travel_mm[1])), float(a.max_speed_mm_s),
                            float(a.travel_mm[0]), a.home_speed_mm_s, max_force_n=a.max_force_n)
            for n, a in cfg.actuators.items()}
    cells = {n: _capacity(c) for n, c in cfg.loadcells.items()}
    tension: Any = False
    if cfg.tension is not None:
        tension = _capacity(cfg.tension)
    return RigInfo(actuators=acts, loadcells=cells, tension=tension, camera=cfg.camera is not None,
                   imu=cfg.imu is not None, sim=sim, config_path=str(cfg.path or "<sim config>"),
                   camera_frame=_camera_frame(cfg.camera), extra=dict(cfg.sim or {}) if sim else {},
                   robot=robot_of(cfg))


def robot_of(cfg=None) -> dict:
    """The robot description of a bench config (raw TOML tables: the papers' prototypes with the
    config's [robot] overrides, `models.robot`): what plans, the experiments' robot-bound
    parameters and the log's ``model_params`` (the analyses' models) read."""
    return robot_tables(getattr(cfg, "robot", None) or {}, str(getattr(cfg, "path", None) or "<config>"))


def _capacity(sensor_cfg) -> float | None:
    """A force sensor config's overload_n (N), or None when there is none or it is unbounded."""
    cap = sensor_cfg.overload_n if sensor_cfg is not None else None
    return cap if cap is not None and np.isfinite(cap) else None


def _camera_frame(camera_cfg) -> dict:
    """The [camera] table's robot frame in the plane (base_mm, base_axis_plane, up_plane), or {}."""
    if camera_cfg is None:
        return {}
    return {"base_mm": list(camera_cfg.base_mm), "base_axis_plane": list(camera_cfg.base_axis_plane),
            "up_plane": list(camera_cfg.up_plane)}


def config_subset(cfg, used: dict[str, set], label: str, fixture: str | None = None,
                  sim_camera: Mapping[str, Any] | None = None):
    """The bench config with only the devices a plan uses (the simulated bench then emulates
    only those: far fewer frames per virtual second)."""
    def edit(raw: dict) -> None:
        sim = raw.setdefault("sim", {})
        # the devices the plan uses and those the [[sim.faults]] name (a fault needs its device)
        named = {f.get("device") for f in sim.get("faults", []) if isinstance(f, dict)}
        keep = {kind: set(used[kind]) for kind in ("actuator", "loadcell", "tension", "camera", "imu")}
        keep["actuator"] |= named & set(raw.get("actuators", {}))
        keep["loadcell"] |= named & set(raw.get("loadcells", {}))
        tension = raw.get("tension")
        if isinstance(tension, dict) and tension.get("name", "tension") in named:
            keep["tension"].add(tension.get("name", "tension"))
        raw["actuators"] = {n: t for n, t in raw.get("actuators", {}).items() if n in keep["actuator"]}
        raw["loadcells"] = {n: t for n, t in raw.get("loadcells", {}).items() if n in keep["loadcell"]}
        for key, kind in (("tension", "tension"), ("camera", "camera"), ("imu", "imu")):
            if not keep[kind]:
                raw.pop(key, None)
        if "tension" not in raw:
            sim.pop("tension", None)
        if not raw["loadcells"]:
            raw.pop("loadcells")
        kept = set(raw["actuators"]) | set(raw.get("loadcells", {})) | (
            {raw["tension"].get("name", "tension")} if isinstance(raw.get("tension"), dict) else set())
        for key in ("actuators", "loadcells", "canopen"):   # the [sim] tables of the devices kept
            if isinstance(sim.get(key), dict):
                sim[key] = {n: t for n, t in sim[key].items() if n in kept}
        if isinstance(sim.get("devices"), list):
            sim["devices"] = [n for n in sim["devices"] if n in kept]
        if fixture is not None:
            sim["fixture"] = fixture
        if sim_camera and "camera" in raw:
            sim.setdefault("camera", {}).update(sim_camera)
        # the simulated actuators start at their home end (not mid-travel, e.g. inside a contact)
        sim_acts = sim.setdefault("actuators", {})
        for n, t in raw["actuators"].items():
            sim_acts.setdefault(n, {}).setdefault("start_mm", float(t["travel_mm"][0]))

    return cfg.variant(f"devices of {label}", edit)


def with_sim(base, plants: dict | None = None, faults=()):
    """The bench config `base` with [sim.plants.FIXTURE] tables updated by `plants` and the
    `faults` (dicts: kind, device, at_s, ...; drivers/sim/faults.py) added to [[sim.faults]]."""
    def edit(raw: dict) -> None:
        sim = raw.setdefault("sim", {})
        tables = sim.setdefault("plants", {})
        for fixture, truth in (plants or {}).items():
            tables.setdefault(fixture, {}).update(json_safe(truth, default=str))
        if faults:
            sim["faults"] = list(sim.get("faults", [])) + [json_safe(dict(f), default=str) for f in faults]

    what = " + ".join(w for w, on in (("plant truth", plants), ("faults", faults)) if on)
    return base.variant(f"+ {what}", edit)
