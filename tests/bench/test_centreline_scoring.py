"""The GCCR shape experiments score the vision centreline, not the chord polyline."""

from __future__ import annotations

import numpy as np
import pytest

from bench.experiments import _gccr as g
from bench.experiments._common import MarkersRec
from models.metrics import shape_errors


def _arc_ab(s, radius):
    """A circular arc in the model frame (a sag, b along the base axis), base at 0, tangent +b."""
    return np.column_stack([radius * (1 - np.cos(s / radius)), radius * np.sin(s / radius)])


def _recs(points_ab, frames=1, jitter_mm=0.0, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(frames):
        robot = np.column_stack([points_ab[:, 1], -points_ab[:, 0]]) * 1000.0
        robot = robot + rng.normal(0.0, jitter_mm, robot.shape)
        out.append(MarkersRec(0.0, "shape", {}, robot, robot, 0))
    return out


@pytest.mark.parametrize("n_markers", [4, 5, 8, 16])
@pytest.mark.parametrize("bend_deg", [30.0, 70.0])
def test_centreline_beats_chords_on_a_smooth_arc(n_markers, bend_deg):
    L = 0.6
    radius = L / np.radians(bend_deg)
    true = _arc_ab(np.linspace(0, L, 401), radius)
    markers = _arc_ab(np.linspace(0, L, n_markers + 1)[1:], radius)  # the base is prepended
    recs = _recs(markers)
    chords = g.measured_shape(recs)
    centre = g.measured_centreline(recs, n=101)
    assert chords.shape == (n_markers + 1, 2) and centre.shape == (101, 2)
    # the centreline passes through the markers, base and tip included
    assert np.allclose(centre[0], 0.0) and np.allclose(centre[-1], markers[-1])
    e_chord = shape_errors(true, chords, L)
    e_centre = shape_errors(true, centre, L)
    assert e_centre["AE_d"] < 0.5 * e_chord["AE_d"], (e_centre, e_chord)
    assert e_centre["EE_d"] <= e_chord["EE_d"] + 1e-9
    assert e_centre["max_d"] < e_chord["max_d"]


def test_centreline_of_noisy_frames_and_degenerate_input():
    L, radius = 0.5, 0.5 / np.radians(45.0)
    true = _arc_ab(np.linspace(0, L, 401), radius)
    recs = _recs(_arc_ab(np.linspace(0, L, 9)[1:], radius), frames=4, jitter_mm=0.2, seed=3)
    centre = g.measured_centreline(recs)
    assert shape_errors(true, centre, L)["AE_d"] < shape_errors(true, g.measured_shape(recs), L)["AE_d"]
    assert g.measured_centreline([]).shape == (0, 2)


def test_shape_vs_length_scores_the_centreline(tmp_path):
    """A simulated run: the recorded scores are shape_errors of the model against the centreline
    through the recorded markers; /markers records the plane offset it was measured with."""
    from bench.experiments._common import RunLog
    from bench.record import open_log
    from bench.running.runner import run_experiment
    from models.gccr import exact_shape

    over = {"lengths_m": [0.45], "settle_s": 0.2, "frames": 1, "sam": False, "model": "exact"}
    out = run_experiment("shape-vs-length", sim=True, seed=5, out_dir=tmp_path, overrides=over,
                         progress=False)
    log = open_log(out.log_path)
    msgs = [m.data for m in log.messages("/markers")]
    assert msgs and all(d["plane_offset_mm"] == out.params["marker_offset_mm"] for d in msgs)
    run = RunLog(log)
    recs = run.markers_with("shape", length_m=0.45, sam=False)
    pred = exact_shape(0.45, g.gccr_params(run), tip_load_n=0.0, sam=False, n_points=101).points_m
    want = shape_errors(pred, g.measured_centreline(recs), 0.45)
    chord = shape_errors(pred, g.measured_shape(recs), 0.45)
    got = {m.name: m.value for m in out.scores.measurements}
    assert got["AE_d@0.45m"] == pytest.approx(want["AE_d"] * 1000, rel=1e-12)
    assert got["EE_d@0.45m"] == pytest.approx(want["EE_d"] * 1000, rel=1e-12)
    assert want["AE_d"] != chord["AE_d"]
    assert len(out.scores.series["measured_centreline"][0]) == 101
