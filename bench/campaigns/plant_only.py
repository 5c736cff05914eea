"""An experiment's plan executed on a simulated plant alone: no bus, no camera, no clock.

`run_on_plant(experiment, params, truth)` walks the experiment's plan step by step against
`drivers.sim.plants.make_plant(fixture, truth)` — the same physics the simulated bench steps —
and analyses the result with the experiment's own `analyse`: the markers are the plant's true
marker points, the captured signals its true forces, actuator positions and tip attitude. It is
the noise-free "what does this plant give for this protocol" evaluation the plant-sensitivity
table (`bench.campaigns.sensitivity`) is built from: deterministic, and about a hundred times
faster than a simulated run (no CAN traffic, no rendered images).

Moves: every actuator goes to its target in increments of at most `max_step_mm` (the GCCR plant
re-solves every 2 mm while its rods move, as on the simulated bench), then the plant is stepped
twice at rest (a plant with static friction sees the stop). Operator prompts' actions
(`bench.running.actions`) are done by the plant, as the simulated bench's operator capability does
(`drivers.sim.control`); `RecordTruth` records the plant's truth and diagnostics.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bench.experiments._common import CaptureRec, MarkersRec, RunLog
from bench.running.plan import (
    Capture,
    CaptureImage,
    CaptureResult,
    Home,
    ImageResult,
    Mark,
    Move,
    MoveMany,
    Prompt,
    RecordTruth,
)
from bench.running.preflight import RigInfo
from common.errors import ConfigError


def rig_info_for() -> RigInfo:
    """The simulated bench's RigInfo (drivers/bench.sim.toml: the actuators' travel and speeds the
    plans read)."""
    from bench.running.rig_info import rig_info_from_config
    from drivers.config import load_sim_config

    return rig_info_from_config(load_sim_config(), sim=True)


class PlantOnly:
    """The state of one plant-only execution: the plant, the actuator positions, the records."""

    def __init__(self, plant, max_step_mm: float = 2.0):
        self.plant = plant
        self.max_step_mm = float(max_step_mm)
        self.pos: dict[str, float] = {}
        self.t = 0.0
        self.captures: list[CaptureRec] = []
        self.markers: list[MarkersRec] = []
        self.events: list[dict] = []
        self.truth_updates: list[dict] = []

    def _step(self) -> None:
        self.t += 0.01
        self.plant.step(self.t, 0.01, dict(self.pos))

    def move(self, targets: dict[str, float]) -> None:
        start = {a: self.pos.get(a, 0.0) for a in targets}
        span = max([abs(targets[a] - start[a]) for a in targets] or [0.0])
        n = max(1, int(math.ceil(span / self.max_step_mm)))
        for i in range(1, n + 1):
            for a in targets:
                self.pos[a] = start[a] + (targets[a] - start[a]) * i / n
            self._step()
        self._step()
        self._step()

    def signal(self, name: str) -> float:
        p = self.plant
        if name.startswith("actuator.") and name.endswith(".position_mm"):
            return float(self.pos.get(name.split(".")[1], 0.0))
        if name.startswith("loadcell."):
            return float(p.forces_n().get(name.split(".", 1)[1], 0.0))
        if name.startswith("imu."):
            r, pitch, y = p.tip_rpy_rad()
            return float({"imu.roll": r, "imu.pitch": pitch, "imu.yaw": y}.get(name, 0.0))
        forces = p.forces_n()
        if name in forces:
            return float(forces[name])
        raise ConfigError(f"plant-only run: signal {name!r} is not one the {p.fixture!r} plant gives")

    def capture(self, step: Capture) -> CaptureResult:
        n = step.samples()
        t = np.linspace(0.0, step.duration_s, n)
        vals = {s: np.full(n, self.signal(s)) for s in step.signals}
        self.captures.append(CaptureRec(self.t, step.label, dict(step.tags), t, vals,
                                        {s: float(v[0]) for s, v in vals.items()},
                                        dict.fromkeys(vals, 0.0)))
        return CaptureResult(t, vals)

    def image(self, step: CaptureImage) -> ImageResult:
        m = np.asarray(self.plant.markers_robot_m(), float).reshape(-1, 3)
        robot_mm = m[:, :2] * 1000.0
        self.markers.append(MarkersRec(self.t, step.label, dict(step.tags), robot_mm.copy(), robot_mm.copy(),
                                       0))
        return ImageResult(self.t, robot_mm, robot_mm)

    def run(self, plan) -> None:
        reply: Any = None
        while True:
            try:
                step = plan.send(reply)
            except StopIteration:
                return
            reply = None
            if isinstance(step, Home):
                self.move(dict.fromkeys(step.actuators, 0.0))
            elif isinstance(step, Move):
                self.move({step.actuator: float(step.position_mm)})
            elif isinstance(step, MoveMany):
                self.move({m.actuator: float(m.position_mm) for m in step.moves})
            elif isinstance(step, Prompt):
                kind, kw = step.operator_action.kind, step.operator_action.params()
                if kind not in ("mount", "instruction"):   # the mounted plant is this one
                    self.plant.operator(kind, **dict(kw))
                    self._step()
            elif isinstance(step, RecordTruth):
                self.truth_updates.append({"label": step.label, "tags": dict(step.tags),
                                           "truth": {"fixture": self.plant.fixture,
                                                     "plant": self.plant.truth(),
                                                     "diagnostics": self.plant.diagnostics()}})
            elif isinstance(step, Capture):
                reply = self.capture(step)
            elif isinstance(step, CaptureImage):
                reply = self.image(step)
            elif isinstance(step, Mark):
                self.events.append({"kind": "mark", "event": step.event, **dict(step.data), "t_s": self.t})
            # Wait, WaitSettle, Tare, Checkpoint, Mount: nothing happens to a quasi-static plant


def run_on_plant(experiment, params: Any = None, truth: dict | None = None, *, demo: bool = True,
                 max_step_mm: float = 2.0, seed: int = 0):
    """(scores, plant) of `experiment` (a descriptor) run on its fixture's plant with `truth`.

    `params`: the experiment's parameters (a `Params`, a dict of overrides, or None: the TOML's,
    with its ``[demo]`` table when `demo`)."""
    from bench.running.rig_info import robot_of
    from drivers.sim.plants import make_plant

    if experiment.fixture is None:
        raise ConfigError(f"experiment {experiment.name!r} has no fixture: no plant to run it on")
    if params is None or isinstance(params, dict):
        params = experiment.resolve(params or None, demo=demo)
    plant = make_plant(experiment.fixture, dict(truth or {}), seed=seed)
    ex = PlantOnly(plant, max_step_mm)
    ex.run(experiment.plan(params, rig_info_for()))
    ex.events.append({"kind": "run_end", "t_s": ex.t})
    run = RunLog.from_records(experiment, params.as_dict(), {"fixture": plant.fixture, "plant": plant.truth(),
                                                             "seed": seed},
                              robot_of(), ex.captures, ex.markers, ex.events)
    run.truth_updates = list(ex.truth_updates)
    return experiment.analyse(run), plant
