"""`rig.sim`: the knobs of the simulated bench (docs/contracts.md "Simulated bench")."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from common.errors import ConfigError
from drivers.sim.plant import Plant

if TYPE_CHECKING:
    from drivers.sim.bench import SimBench
    from drivers.sim.sim_camera import SimCamera
    from vision.calibration import Calibration


class SimControl:
    """`rig.sim`: the knobs of the simulated bench (docs/contracts.md)."""

    def __init__(self, bench: SimBench, calibrator: Callable[[], Calibration] | None = None):
        self.bench = bench
        #: () -> the calibration of the simulated camera made as an operator would (set by bench)
        self.calibrator = calibrator

    @property
    def seed(self) -> int:
        return self.bench.seed

    @property
    def fixture(self) -> str | None:
        return self.bench.fixture

    @property
    def plant(self) -> Plant | None:
        return self.bench.plant

    @property
    def notes(self) -> list[str]:
        """The hardware of the config the simulation replaced (IMU, camera), one line each."""
        return list(self.bench.notes)

    def mount(self, fixture, **params) -> None:
        """Mount a fixture ("gccr" | "notched" | "friction" | "cylinder" | "spring"), a Plant, or None."""
        self.bench.mount(fixture, **params)

    def operator(self, action: str, **kw) -> None:
        if self.bench.plant is None:
            raise ConfigError(f"sim operator {action!r}: no fixture mounted (rig.sim.mount(...) first)")
        self.bench.plant.operator(action, **kw)

    def perform(self, action) -> dict:
        """The operator capability of the simulated bench (`drivers.backend.OperatorCapability`):
        the plant does what the operator would (``kind`` + ``params()`` of a bench.running.actions
        value); mounting a fixture mounts its plant (unless it is the one mounted); an instruction
        has nothing to simulate. A plant that does not know the action raises ValueError naming it."""
        kind, params = action.kind, action.params()
        if kind == "mount":
            if self.bench.fixture != params["fixture"]:
                self.mount(params["fixture"])
            return {"automated": True}
        if kind == "instruction":
            return {"automated": True, "note": "nothing to simulate"}
        self.operator(kind, **params)
        return {"automated": True}

    def truth(self) -> dict:
        return self.bench.truth()

    def truth_snapshot(self) -> dict:
        """The truth now with the mounted plant's diagnostics (`Plant.diagnostics`)."""
        plant = self.bench.plant
        return {**self.bench.truth(), "diagnostics": plant.diagnostics() if plant is not None else {}}

    def inject(self, fault: str, **kw):
        """Arm a fault (drivers/sim/faults.py lists the kinds and their options); returns it."""
        return self.bench.faults.inject(fault, **kw)

    @property
    def camera(self) -> SimCamera | None:
        return self.bench.camera

    def camera_calibration(self, *, truth: bool = False) -> Calibration | None:
        """The simulated camera's `vision.Calibration`: with truth=True the exact one, else the one
        made from rendered checkerboard views as an operator would; that procedure is the
        composition root's (`bench.backends.simcal`), passed in as ``calibrator``
        (`bench.backends.compose`)."""
        cam = self.bench.camera
        if cam is None:
            return None
        if truth:
            return cam.model.calibration()
        if self.calibrator is None:
            raise ConfigError("rig.sim.camera_calibration: no calibrator given (open the simulated bench "
                              "with bench.backends.compose.open_bench, "
                              "or pass truth=True for the exact calibration)")
        return self.calibrator()

    @property
    def marker_offset_mm(self) -> float | None:
        """Height of the marker dots above the bending plane (mm): the plant's marker z."""
        plant = self.bench.plant
        if plant is None:
            return None
        pts = np.reshape(np.asarray(plant.markers_robot_m(), dtype=float), (-1, 3))
        return float(pts[:, 2].mean() * 1000.0) if len(pts) else None

    def clear_faults(self) -> None:
        self.bench.faults.clear_all()
