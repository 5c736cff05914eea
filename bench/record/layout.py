"""The Foxglove / Lichtblick layout of a bench config (`bench layout`, attached to every log).

`layout_for(cfg)` builds the classic layout JSON (``configById`` + ``layout`` split tree, what
Foxglove's "Import layout" and Lichtblick read) with panels only for what the config has:

* an Image panel on ``/camera/image`` with the ``/camera/markers`` overlay and the
  ``/camera/calibration`` intrinsics (config with a camera);
* a Plot of every load cell and the tension sensor (force_n), one of every actuator's
  position_mm, one of the tip IMU attitude (roll/pitch/yaw, rad);
* a Plot of the measured shape (``/shape/measured`` y_mm against x_mm, camera only);
* RawMessages of ``/events`` (operator prompts and notes appear there) and ``/commands``.

Every topic a panel names is written by a run made with that config (`expected_topics`).
The foxglove-sdk's own `foxglove.layouts` writes the newer Foxglove-only format and is an
optional dependency; this module writes the format both viewers import.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

_COLOURS = ["#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#46f0f0", "#f032e6", "#bcf60c",
            "#fabebe", "#008080"]


def _names(section) -> list[str]:
    return list(section.keys()) if isinstance(section, Mapping) else []


def _cfg_parts(cfg) -> dict:
    """(buses, actuators, loadcells, tension, imu, camera) of a BenchConfig or its raw dict."""
    if isinstance(cfg, Mapping):  # raw TOML tables (e.g. the log's bench_config metadata)
        acts, cells = cfg.get("actuators") or {}, cfg.get("loadcells") or {}
        tension = cfg.get("tension")
        tables = [*acts.values(), *cells.values()]
        buses = {str(t.get("bus", "can0")) for t in tables if isinstance(t, Mapping)}
        if isinstance(tension, Mapping):
            buses.add(str(tension.get("bus", "can0")))
        return {"buses": sorted(buses), "actuators": _names(acts), "loadcells": _names(cells),
                "tension": isinstance(tension, Mapping), "imu": isinstance(cfg.get("imu"), Mapping),
                "camera": isinstance(cfg.get("camera"), Mapping)}
    buses = {a.bus for a in cfg.actuators.values()} | {c.bus for c in cfg.loadcells.values()}
    if cfg.tension is not None:
        buses.add(cfg.tension.bus)
    return {"buses": sorted(buses), "actuators": list(cfg.actuators), "loadcells": list(cfg.loadcells),
            "tension": cfg.tension is not None, "imu": cfg.imu is not None, "camera": cfg.camera is not None}


def expected_topics(cfg, *, captures_images: bool | None = None) -> dict[str, str]:
    """topic -> schema name of every topic a run with `cfg` writes (faults, scores and the
    experiment-specific /capture aside). `captures_images` (default: the config has a camera) adds
    the camera topics, which appear once a plan grabs a frame."""
    from bench.record.topics import schema_for_topic

    p = _cfg_parts(cfg)
    topics = ["/events", "/commands"]
    for bus in p["buses"]:
        topics += [f"/can/{bus}/rx", f"/can/{bus}/tx"]
    topics += [f"/actuators/{n}/state" for n in p["actuators"]]
    topics += [f"/loadcells/{n}" for n in p["loadcells"]]
    if p["tension"]:
        topics.append("/tension")
    if p["imu"]:
        topics += ["/imu/attitude", "/imu/raw"]
    if p["camera"] and (captures_images is None or captures_images):
        topics += ["/camera/image", "/camera/calibration", "/camera/markers", "/markers", "/shape/measured"]
    return {t: schema_for_topic(t) for t in topics}


#: topics any run may write besides its devices' (`expected_topics`): written when a plan captures,
#: a fault trips, a score is recorded or a simulated plant is mounted
RUN_TOPICS = ("/capture", "/faults", "/scores", "/truth")
#: and with a camera: what the vision pipeline writes when its measurement has them (annotation
#: groups, the measurement tools)
RUN_CAMERA_TOPICS = ("/camera/annotations", "/shape/measures")


def run_topics(cfg) -> dict[str, str]:
    """topic -> schema name of every topic a run with `cfg` may write (what a live view advertises
    before the run starts, so a viewer can subscribe to each before its first message)."""
    from bench.record.topics import schema_for_topic

    extra = RUN_TOPICS + (RUN_CAMERA_TOPICS if _cfg_parts(cfg)["camera"] else ())
    return {**expected_topics(cfg), **{t: schema_for_topic(t) for t in extra}}


def _series(path: str, label: str, i: int) -> dict:
    return {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label,
            "color": _COLOURS[i % len(_COLOURS)]}


def _plot(title: str, series: list[dict], **extra) -> dict:
    return {"title": title, "paths": series, "xAxisVal": "timestamp", "showXAxisLabels": True,
            "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
            "showPlotValuesInLegend": True, "isSynced": True, "sidebarDimension": 240, **extra}


def _raw(topic: str) -> dict:
    return {"topicPath": topic, "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "",
            "showFullMessageForDiff": False, "fontSize": 12}


def _split(ids: list, direction: str) -> Any:
    """A balanced split tree of panel ids (or sub-trees) along `direction`."""
    if not ids:
        return None
    if len(ids) == 1:
        return ids[0]
    half = len(ids) // 2
    return {"direction": direction, "first": _split(ids[:half], direction),
            "second": _split(ids[half:], direction), "splitPercentage": round(100 * half / len(ids))}


def layout_for(cfg, *, captures_images: bool | None = None) -> dict:
    """The layout (a JSON-able dict) of a BenchConfig or its raw TOML tables; see the module doc."""
    p = _cfg_parts(cfg)
    topics = expected_topics(cfg, captures_images=captures_images)
    panels: dict[str, dict] = {}
    if "/camera/image" in topics:
        panels["Image!camera"] = {
            "cameraState": {}, "followMode": "follow-pose", "scene": {}, "transforms": {}, "topics": {},
            "layers": {}, "publish": {},
            "imageMode": {"imageTopic": "/camera/image", "calibrationTopic": "/camera/calibration",
                          "annotations": {"/camera/markers": {"visible": True}}, "synchronize": False,
                          "rotation": 0, "flipHorizontal": False, "flipVertical": False}}
    forces = [(f"/loadcells/{n}.force_n", f"{n} load cell") for n in p["loadcells"]]
    if p["tension"]:
        forces.append(("/tension.force_n", "cable tension"))
    if forces:
        panels["Plot!forces"] = _plot("Forces (N)", [_series(v, lab, i) for i, (v, lab) in enumerate(forces)])
    if p["actuators"]:
        panels["Plot!positions"] = _plot("Actuator positions (mm)", [
            _series(f"/actuators/{n}/state.position_mm", n, i) for i, n in enumerate(p["actuators"])])
    if p["imu"]:
        panels["Plot!imu"] = _plot("Tip IMU attitude (rad)", [
            _series(f"/imu/attitude.{a}_rad", a, i) for i, a in enumerate(("roll", "pitch", "yaw"))])
    if "/shape/measured" in topics:
        panels["Plot!shape_measured"] = _plot(
            "Measured shape, plane frame (y_mm vs x_mm)",
            [_series("/shape/measured.points[:].y_mm", "measured", 0)],
            xAxisVal="currentCustom", xAxisPath={"value": "/shape/measured.points[:].x_mm", "enabled": True})
    panels["RawMessages!events"] = _raw("/events")
    panels["RawMessages!commands"] = _raw("/commands")
    views = [k for k in panels if not k.startswith("RawMessages!")]
    plots = [k for k in views if k.startswith("Plot!")]
    top = [k for k in views if not k.startswith("Plot!")]
    left = _split(top + ([_split(plots, "column")] if plots else []), "row")
    right = _split(["RawMessages!events", "RawMessages!commands"], "column")
    tree = {"direction": "row", "first": left, "second": right, "splitPercentage": 75} if left else right
    return {"configById": panels, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1, "messageOrder": "receiveTime"}, "layout": tree}


def panel_ids(node) -> list[str]:
    """The panel ids of a layout tree (in order)."""
    if isinstance(node, str):
        return [node]
    return panel_ids(node["first"]) + panel_ids(node["second"])


def panel_topics(layout: dict) -> set[str]:
    """Every topic a layout's panels name (message paths cut at the topic)."""
    out = set()
    for pid, conf in layout["configById"].items():
        kind = pid.split("!")[0]
        if kind == "Image":
            im = conf["imageMode"]
            out |= {im["imageTopic"], im.get("calibrationTopic"), *im.get("annotations", {})} - {None}
        elif kind == "Plot":
            for s in conf["paths"]:
                out.add(_topic_of(s["value"]))
            if "xAxisPath" in conf:
                out.add(_topic_of(conf["xAxisPath"]["value"]))
        elif kind == "RawMessages":
            out.add(_topic_of(conf["topicPath"]))
    return out


def _topic_of(path: str) -> str:
    """'/a/b.c[:].d' -> '/a/b' (a message path's topic)."""
    return path.split(".", 1)[0].split("[", 1)[0]


def layout_json(cfg, **kw) -> bytes:
    return (json.dumps(layout_for(cfg, **kw), indent=1) + "\n").encode()
