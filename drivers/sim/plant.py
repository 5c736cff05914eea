"""The interface between the simulated bench and its physics plants.

A plant is the physical world of one fixture of the bench (the GCCR rig, the
notched rig, the friction rig, the cylinder rig, the spring rig). The
simulated bench (`drivers/sim/bench.py`) steps the mounted plant in virtual
time with the actuators' true positions, and feeds the plant's true forces to
the simulated load cells / tension sensor, its marker points to the simulated
camera and its tip orientation to the MAVLink IMU emulator.

Plants are *physics*, not the scoring models: e.g. the GCCR plant is the
exact elastica with stick-slip friction, never `models.gccr.paper_shape`.

Units at this edge: positions in mm (as the actuators report them), forces in
N; inside plants, SI. Device names are those of the bench config (the sim
config names: actuators rod_1, rod_2, rod_3, load, notched_drive, friction,
cylinder, spring; load cells tip, cylinder_cell, spring_cell; tension sensor tension).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping

import numpy as np


class Plant(ABC):
    """One fixture's physics. Deterministic given its constructor's seed."""

    #: fixture name: "gccr", "notched", "friction", "cylinder", "spring"
    fixture: str = ""
    #: the devices this fixture uses (the other devices go quiet with [sim] devices = "mounted")
    devices: tuple[str, ...] = ()
    #: a slower step rate this plant asks for (Hz; e.g. an expensive quasi-static solve), None: any
    step_hz: float | None = None

    @abstractmethod
    def step(self, t_s: float, dt_s: float, positions_mm: Mapping[str, float]) -> None:
        """Advance the plant to time `t_s` with the actuators' true positions."""

    @abstractmethod
    def forces_n(self) -> dict[str, float]:
        """True force on each force sensor of this fixture, by device name."""

    def actuator_loads_n(self) -> dict[str, float]:
        """Axial load on each actuator (N, by name); drives the simulated motor current."""
        return {}

    def markers_robot_m(self) -> np.ndarray:
        """(N, 3) marker-dot centres in the robot frame (m), ordered base → tip.

        Robot frame: origin at the robot base centre, x along the base axis,
        y up (against gravity), z out of the bending plane toward the camera;
        dots stuck on the robot's surface have z = the robot's radius.
        Empty (0, 3) for fixtures without a camera view.
        """
        return np.zeros((0, 3))

    def centerline_robot_m(self) -> np.ndarray:
        """(M, 2) true centreline (x, y) in the robot frame, for truth checks."""
        return np.zeros((0, 2))

    def tip_rpy_rad(self) -> tuple[float, float, float]:
        """True tip orientation (roll, pitch, yaw) for the IMU emulator."""
        return (0.0, 0.0, 0.0)

    def operator(self, action: str, **kwargs) -> None:
        """Automate a manual step of the operator (e.g. "hang_load", load_n=0.5).

        Raises ValueError naming the action when the plant does not know it.
        """
        raise ValueError(f"plant {self.fixture!r}: unknown operator action {action!r}")

    @abstractmethod
    def truth(self) -> dict:
        """The plant's true parameters (JSON-able, SI), recorded into the log."""

    def diagnostics(self) -> dict:
        """The plant's internal state worth recording at a moment a plan asks for (`RecordTruth`):
        what explains a measurement, e.g. the GCCR's rod–disk friction (JSON-able, SI); {} here."""
        return {}
