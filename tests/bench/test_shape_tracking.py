"""shape-tracking on the simulated bench with the `miscalibrated` plants (GCCR: true EI 0.30 vs the
nominal 0.4565; notched: E 1.4 vs 1.8 GPa, μ 0.25 vs 0.15): the model's inverse alone misses the
targets, vision feedback brings every tip within tolerance — at least 5× closer than open loop —
with every command inside the travel limits; the log re-scores to the same numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.analysis.replaying import replay_log
from bench.experiments._common import RunLog
from bench.experiments.shape_tracking import _gccr_limit_step, _rods_within
from bench.record import open_log
from bench.running.rig_info import ActuatorInfo, RigInfo
from bench.running.runner import run_experiment

CASES = {
    "gccr": {"targets_x_mm": [380.0, 520.0], "targets_y_mm": [30.0, 60.0], "settle_s": 0.2},
    "notched": {"robot": "notched", "targets_lateral_mm": [4.0, 9.0], "settle_s": 0.2},
}


@pytest.fixture(scope="module", params=list(CASES))
def tracked(request, tmp_path_factory):
    """One miscalibrated shape-tracking run per robot, with the simulated plant's own tip (its last
    marker, robot frame mm) recorded after every physics step: [(t_s, tip_mm)]."""
    from drivers.sim.plants.gccr import GccrPlant
    from drivers.sim.plants.notched import NotchedPlant

    robot = request.param
    plant_cls = GccrPlant if robot == "gccr" else NotchedPlant
    seen: list[tuple[float, np.ndarray]] = []
    step = plant_cls.step

    def recording_step(self, t_s, dt_s, positions_mm):
        step(self, t_s, dt_s, positions_mm)
        seen.append((t_s + dt_s, self.markers_robot_m()[-1, :2] * 1000.0))

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plant_cls, "step", recording_step)
        out = run_experiment("shape-tracking", sim=True, seed=5, out_dir=tmp_path_factory.mktemp(robot),
                             overrides=CASES[robot], progress=False, sim_preset="miscalibrated")
    return robot, out, seen


def test_closed_loop_beats_open_loop_on_a_miscalibrated_plant(tracked, tmp_path):
    robot, out, _ = tracked
    m = {x.name: x for x in out.scores.measurements}
    n = len(out.params["targets_x_mm" if robot == "gccr" else "targets_lateral_mm"])
    assert out.scores.verdict == "pass", [(k, v.value, v.verdict) for k, v in m.items()]
    assert m["tip_error_open_loop_mm"].value >= 5 * m["tip_error_closed_loop_mm"].value
    assert m["open_over_closed_loop"].verdict == "pass"
    tol = out.params["tolerance_mm" if robot == "gccr" else "notched_tolerance_mm"]
    for i in range(n):  # every target reached, in the budget
        assert m[f"tip_error_closed_loop@T{i}"].value <= tol
        assert m[f"iterations@T{i}"].value <= out.params["max_iterations"]
        assert np.isfinite(m[f"settling_time@T{i}"].value)
    assert m["commands_outside_travel"].value == 0
    with open_log(out.log_path) as log:
        assert log.metadata["experiment"]["fixture"] == robot
        assert log.metadata["truth"]["fixture"] == robot
        assert log.topics["/camera/annotations"].count == log.topics["/markers"].count
    live = json.loads(out.scores_path.read_text())
    again = json.loads(open(replay_log(out.log_path, tmp_path / "replay")["path"]).read())
    live.pop("generated_at")
    again.pop("generated_at")
    assert again == live


def test_commands_are_shortened_to_stay_in_the_travel():
    from models.gccr import load_gccr_params

    info = RigInfo(actuators={r: ActuatorInfo(r, (0.0, 100.0), 20.0) for r in ("rod_1", "rod_2", "rod_3")},
                   loadcells={})
    p = load_gccr_params()
    pos, clipped = _rods_within(np.array([-5.0, 50.0, 130.0]), info)
    assert clipped and pos.tolist() == [0.0, 50.0, 100.0]
    u = np.array([0.25, 0.0])
    v, short = _gccr_limit_step(u, np.array([0.2, 0.5]), info, p)  # would need 200 mm of rod travel
    from models.gccr_bending import rod_positions_mm

    assert short and np.all(rod_positions_mm(v[0], v[1], p) <= 100.0) and np.all(v != u)


def test_closed_loop_error_holds_against_the_plants_truth(tracked):
    """The loop's error is measured by the camera that closes it: check it against the simulated
    plant's own tip (its last marker, robot frame), recorded at every physics step — independent of
    the camera, its calibration and the marker detector (seed 5: camera vs plant ≤ 0.016 mm, plant
    vs target 0.12 / 0.37 mm GCCR (tol 0.5), 0.006 / 0.051 mm notched (tol 0.05))."""
    robot, out, seen = tracked
    assert seen, "the plant was never stepped"
    times = np.array([t for t, _ in seen])
    tol = out.params["tolerance_mm" if robot == "gccr" else "notched_tolerance_mm"]
    series = out.scores.series["targets"]
    with open_log(out.log_path) as log:
        run = RunLog(log)
        for i, row in enumerate(series):
            last = int(row["iterations"])
            measured = np.asarray(row["tips_mm"][str(last)])
            target = np.asarray(row["target_mm"])
            # the plant's tip at each frame of the last iteration: the last physics step before it
            frames = [r.frame_t_s if np.isfinite(r.frame_t_s) else r.t_s
                      for r in run.markers_with("track", target=i) if int(r.tags["it"]) == last]
            assert frames
            true_tip = np.mean([seen[max(int(np.searchsorted(times, t, side="right")) - 1, 0)][1]
                                for t in frames], axis=0)
            assert np.hypot(*(true_tip - measured)) < 0.03, (i, true_tip, measured)  # the camera agrees
            assert np.hypot(*(true_tip - target)) <= tol + 0.03, (i, true_tip, target)  # the target is met
