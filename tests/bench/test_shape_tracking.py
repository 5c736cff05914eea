"""shape-tracking on the simulated bench with the `miscalibrated` plants (GCCR: true EI 0.30 vs the
nominal 0.4565; notched: E 1.4 vs 1.8 GPa, μ 0.25 vs 0.15): the model's inverse alone misses the
targets, vision feedback brings every tip within tolerance — at least 5× closer than open loop —
with every command inside the travel limits; the log re-scores to the same numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.analysis.replaying import replay_log
from bench.experiments.shape_tracking import _gccr_limit_step, _rods_within
from bench.record import open_log
from bench.running.preflight import ActuatorInfo, RigInfo
from bench.running.runner import run_experiment

CASES = {
    "gccr": {"targets_x_mm": [380.0, 520.0], "targets_y_mm": [30.0, 60.0], "settle_s": 0.2},
    "notched": {"robot": "notched", "targets_lateral_mm": [4.0, 9.0], "settle_s": 0.2},
}


@pytest.mark.parametrize("robot", list(CASES))
def test_closed_loop_beats_open_loop_on_a_miscalibrated_plant(robot, tmp_path):
    out = run_experiment("shape-tracking", sim=True, seed=5, out_dir=tmp_path, overrides=CASES[robot],
                         progress=False, sim_preset="miscalibrated")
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
