"""The simulated bench as a Rig backend (`drivers.backend.Backend`).

The Rig runs on the bench's `VirtualClock` with VIRTUAL scheduling; its buses are the
bench's `SimHostBus`es (wrapped in `FaultyBus` for bus-error injection); the IMU is the
config's (rewritten to a loopback port fed by the emulator); the camera is attached by the
bench (`SimCamera`) once the rig is open. The bench's tick pumps the rig (``pumps_rig``);
``attach`` sets ``rig.sim`` (`SimControl`) and wires the emulators; ``close`` closes the bench.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import can

from drivers.backend import Backend, Capabilities, Scheduling
from drivers.config import BenchConfig, CameraConfig
from drivers.sim.control import SimControl

if TYPE_CHECKING:
    from drivers.rig import Rig
    from drivers.sim.bench import SimBench


class SimBackend(Backend):
    """A Rig backend on a `SimBench`; ``calibrator(rig)`` makes the sim camera's calibration."""

    name = "sim"

    def __init__(self, bench: SimBench, *, calibrator: Callable[[Rig], Any] | None = None):
        super().__init__(bench.clock, buses=bench.host_buses(), scheduling=Scheduling.VIRTUAL, pumps_rig=True)
        self.bench = bench
        self.calibrator = calibrator
        self.control: SimControl | None = None

    def wrap_host_bus(self, name: str, bus: can.BusABC) -> can.BusABC:
        return self.bench.wrap_host_bus(name, bus)

    def camera_backend(self, config: CameraConfig | None) -> None:
        return None  # the rendered camera is attached in `attach`, once the plant can be seen

    def operator_channel(self, config: BenchConfig) -> None:
        return None  # the simulated bench does the operator's steps itself (rig.sim)

    def attach(self, rig: Rig) -> None:
        calibrate = self.calibrator
        self.control = SimControl(self.bench, None if calibrate is None else (lambda: calibrate(rig)))
        rig.sim = self.control
        self.bench.attach(rig)

    def capabilities(self) -> Capabilities:
        """The plants answer the operator and know the truth; the rendered camera calibrates itself
        (when a calibrator was given); virtual time: no real-time answer check of the devices."""
        control = self.control
        if control is None:  # not attached yet
            return Capabilities(mode="sim", check_devices_answer=False)
        cal = control.camera_calibration if control.calibrator is not None and self.bench.camera is not None \
            else None
        return Capabilities(mode="sim", operator=control, truth=control.truth,
                            truth_snapshot=control.truth_snapshot, calibrate_camera=cal,
                            notes=tuple(self.bench.notes), check_devices_answer=False)

    def close(self) -> None:
        self.bench.close()
