"""The metadata records and attachments of a run log (what `bench run` records besides the messages):
experiment and run (`bench.record.messages.ExperimentInfo` / `RunInfo`), bench config, camera
calibration, model parameter sets, simulated truth, the rig's camera frame and limits."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.record.messages import ExperimentInfo, RunInfo
from bench.running.preflight import Preflight
from bench.running.rig_info import RigInfo, robot_of
from common.jsonsafe import json_safe
from drivers.config import DBC_PATH

if TYPE_CHECKING:
    from vision.calibration import Calibration


def calibration_json(cal: Calibration | None) -> dict | None:
    """The calibration as recorded (metadata record and attachment), None without one."""
    if cal is None:
        return None
    return json_safe(cal.to_dict())


def run_metadata(exp, params, *, demo: bool, rig, info: RigInfo, checked: Preflight, seed: int,
                 calibration: dict | None) -> dict[str, Any]:
    """The metadata records of a run of experiment `exp` on `rig` (the log's "experiment", "run", ...)."""
    caps = rig.capabilities
    return {
        "experiment": ExperimentInfo(
            name=exp.name, title=exp.title, paper=exp.paper or "", fixture=exp.fixture_of(params),
            params=params.as_dict(), demo=demo,
            source=exp.source.to_json() if exp.source is not None else None).to_json(),
        "bench_config": config_dict(rig.config),
        "calibration": calibration or {},
        "model_params": robot_of(rig.config),
        "run": RunInfo(seed=seed, sim=caps.mode == "sim", planned_steps=len(checked.steps),
                       estimated_s=checked.duration_s, sim_notes=list(caps.notes)).to_json(),
        "truth": caps.truth() if caps.truth is not None else {},
        "rig": {"camera_frame": dict(info.camera_frame),
                "actuators": {n: {"limits_mm": list(a.limits_mm), "max_speed_mm_s": a.max_speed_mm_s}
                              for n, a in info.actuators.items()}},
    }


def config_dict(cfg) -> dict:
    """The bench config as recorded (``to_dict()``), {} without one."""
    return {} if cfg is None else cfg.to_dict()


def attachments(calibration: dict | None) -> dict[str, Any]:
    """The log's attachments: the DBC and the calibration (`calibration_json` of it), if any."""
    att: dict[str, Any] = {"bench.dbc": Path(DBC_PATH)}
    if calibration:
        att["calibration.json"] = json.dumps(calibration, indent=1).encode()
    return att
