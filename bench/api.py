"""The public API of continuum-bench: what a lab's own experiment imports (docs/api.md).

Everything an experiment file needs is importable from here, and these names keep their meaning
and their import path across versions (new names may be added; a removal is announced in the
changelog one release ahead). Internal modules (``bench.running.*``, ``bench.experiments._*``,
...) may move; import from ``bench.api`` (experiments) and ``bench.testing`` (tests).

* the descriptor: `Experiment`, `Params`, `param`, `FitModel`, `FitParameter`, `Published`;
* plan steps: `Home`, `Move`, `MoveMany`, `Tare`, `Wait`, `WaitSettle`, `Capture`, `CaptureImage`,
  `Mark`, `Prompt`, `RecordTruth`, `Checkpoint` (and their results `CaptureResult`, `ImageResult`),
  `RigInfo`; the operator actions a `Prompt` asks for: `HangLoad`, `HangWeight`, `SetHeight`,
  `EngageSam`, `MountFixture`, `Instruction` (and their base `OperatorAction`);
  a lab's own step type: `Step`, `register_step` and the `StepContext` its handler gets
  (docs/contracts.md "Steps");
* analysis: `RunLog` (the closed log: captures, markers, events, parameters, model parameter sets,
  plant truth: `RunLog.plant_truth(key)`), `Scores`, `Limit`, the helpers `linear_fit`, `rel_error_pct`
  (`truth_value`: kept for experiments written before `plant_truth`; its removal will be announced);
  `Problem` (a fit's residuals); `pyplot`, `save` (plots); the errors `BenchError`, `ConfigError`.
"""

from __future__ import annotations

from bench.analysis.plotting import pyplot, save
from bench.analysis.score import Limit, Measurement, Scores
from bench.experiments._common import CaptureRec, MarkersRec, RunLog, linear_fit, rel_error_pct, truth_value
from bench.experiments._descriptor import (
    Experiment,
    FitModel,
    FitParameter,
    Params,
    ParamSpec,
    Problem,
    Published,
    param,
)
from bench.running.actions import (
    EngageSam,
    HangLoad,
    HangWeight,
    Instruction,
    MountFixture,
    OperatorAction,
    SetHeight,
)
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
    RecordTruth,
    Step,
    Tare,
    Wait,
    WaitSettle,
)
from bench.running.rig_info import ActuatorInfo, RigInfo
from bench.running.steps import StepContext, register_step
from common.errors import BenchError, ConfigError

__all__ = [
    "ActuatorInfo", "BenchError", "Capture", "CaptureImage", "CaptureRec", "CaptureResult", "Checkpoint",
    "ConfigError", "EngageSam", "Experiment", "FitModel", "FitParameter", "HangLoad", "HangWeight", "Home",
    "ImageResult", "Instruction", "Limit", "Mark", "MarkersRec", "Measurement", "MountFixture", "Move",
    "MoveMany", "OperatorAction", "ParamSpec", "Params", "Plan", "Problem", "Prompt", "Published",
    "RecordTruth", "RigInfo", "RunLog", "Scores", "SetHeight", "Step", "StepContext", "Tare", "Wait",
    "WaitSettle", "linear_fit", "param", "pyplot", "register_step", "rel_error_pct", "save", "truth_value",
]
