"""The public API of continuum-bench: what a lab's own experiment imports (docs/api.md).

Everything an experiment file needs is importable from here, and these names keep their meaning
and their import path across versions (new names may be added; a removal is announced in the
changelog one release ahead). Internal modules (``bench.running.*``, ``bench.experiments._*``,
...) may move; import from ``bench.api`` (experiments) and ``bench.testing`` (tests).

* the descriptor: `Experiment`, `Params`, `param`, `FitModel`, `FitParameter`;
* plan steps: `Home`, `Move`, `MoveMany`, `Tare`, `Wait`, `WaitSettle`, `Capture`, `CaptureImage`,
  `Mark`, `Prompt`, `Checkpoint` (and their results `CaptureResult`, `ImageResult`), `RigInfo`;
* analysis: `RunLog` (the closed log: captures, markers, events, parameters, model parameter sets,
  plant truth), `Scores`, `Limit`, the helpers `linear_fit`, `rel_error_pct`, `truth_value`;
  `Problem` (a fit's residuals); `pyplot`, `save` (plots).
"""

from __future__ import annotations

from bench.analysis.fit import Problem
from bench.analysis.plotting import pyplot, save
from bench.analysis.score import Limit, Measurement, Scores
from bench.experiments._common import CaptureRec, MarkersRec, RunLog, linear_fit, rel_error_pct, truth_value
from bench.experiments._descriptor import Experiment, FitModel, FitParameter, Params, ParamSpec, param
from bench.running.plan import (
    Capture,
    CaptureImage,
    CaptureResult,
    Checkpoint,
    Home,
    ImageResult,
    Mark,
    Move,
    MoveMany,
    Plan,
    Prompt,
    Step,
    Tare,
    Wait,
    WaitSettle,
)
from bench.running.preflight import ActuatorInfo, RigInfo

__all__ = [
    "ActuatorInfo", "Capture", "CaptureImage", "CaptureRec", "CaptureResult", "Checkpoint", "Experiment",
    "FitModel", "FitParameter", "Home", "ImageResult", "Limit", "Mark", "MarkersRec", "Measurement", "Move",
    "MoveMany", "ParamSpec", "Params", "Plan", "Problem", "Prompt", "RigInfo", "RunLog", "Scores", "Step",
    "Tare", "Wait", "WaitSettle", "linear_fit", "param", "pyplot", "rel_error_pct", "save", "truth_value",
]
