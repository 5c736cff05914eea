"""A trip stops a CiA 402 drive through `bench run`'s path (run_experiment, engine, recorder): the drive
is tracked by the safety layer's stop confirmation, and the log goes on until it is seen at rest."""

from __future__ import annotations

import pytest

from bench.backends.compose import open_bench
from bench.experiments import spring_calibration
from bench.record import open_log
from bench.running.runner import run_experiment
from common.errors import SafetyFault
from drivers.config import DRIVERS_DIR, load_config

CANOPEN = DRIVERS_DIR / "bench.cia402.sim.toml"
ACT = spring_calibration.ACT.split(".")[1]
LOADCELL = spring_calibration.FORCE.split(".")[1]


def test_an_overload_mid_move_ends_the_canopen_log_with_the_drive_seen_at_rest(tmp_path):
    rig = open_bench(load_config(CANOPEN), mode="sim", seed=4)
    tripped = []

    def trip_mid_move(ev):   # the load cell overloads once the homed drive moves past 3 mm
        if (not tripped and ev.kind == "state" and ev.topic == f"/actuators/{ACT}/state"
                and ev.payload["homed"] and ev.payload["moving"] and ev.payload["position_mm"] > 3.0):
            tripped.append(ev.t_s)
            cell = rig.sim.bench.fw.forces[LOADCELL]   # (by the firmware: the sim config names the
            cell.extra_force_n += 1.2 * cell.p.overload_n  # load cell like the actuator)

    rig.subscribe(trip_mid_move)
    try:
        with pytest.raises(SafetyFault, match="overload"):
            run_experiment("spring-calibration", sim=True, rig=rig, out_dir=tmp_path, progress=False,
                           overrides={"points": 4, "settle_s": 0.1, "capture_s": 0.1},
                           print_fn=lambda *a: None)
        assert len(rig.safety._drives) == len(rig.actuators)   # every CiA 402 drive is tracked
    finally:
        rig.close()
    log = open_log(tmp_path / "spring-calibration.mcap")
    assert log.complete
    stop = next(m.data for m in log.messages("/commands")
                if m.data["command"] == "STOP" and m.data.get("reason", "").startswith("safety: overload"))
    states = [m.data for m in log.messages(f"/actuators/{ACT}/state") if m.data["t_s"] > stop["t_s"]]
    assert states and states[0]["moving"]                    # it was moving at the trip ...
    assert not states[-1]["moving"]                          # ... and the log ends with it at rest
    braking_s = abs(states[0]["velocity_mm_s"]) / load_config(CANOPEN).actuators[ACT].max_accel_mm_s2
    assert states[-1]["t_s"] - stop["t_s"] >= braking_s
    (final,) = [m.data for m in log.messages("/events") if m.data["kind"] == "stop_confirmed"]
    assert final["confirmed"] is True and final["drives"][ACT]["moving"] is False
    assert final["rest_t"] - final["stop_t"] == pytest.approx(states[-1]["t_s"] - stop["t_s"], abs=0.05)
