"""Attach the papers' published numbers to a run's measurements, with the plant's uncertainty.

`attach_published(experiment, run, scores)` runs after the experiment's analysis (in
`Experiment.score`, so live, replayed and re-scored logs agree). For every measurement the
descriptor's ``published`` table names (`bench.api.Published`) and whose condition the run meets:

* the paper's value, its half-width (print rounding), where it is printed, the reading of the
  comparison and any misprint note go onto the measurement; a genuine internal contradiction
  of the paper marks it "paper inconsistent" (docs/paper-consistency.md);
* only beside the paper's robot: a run whose recorded robot description (the log's model_params,
  the set `PAPER_ROBOT` names for the experiment's fixture) is not the paper's prototype gets no
  published number (`bench.experiments._gccr.paper_of`'s rule);
* on the simulated bench the comparison is made only with the plant calibrated to the paper (the
  plant's default truth, `paper_calibrated`): with another plant truth (a sim preset, a sweep
  point) a published number says nothing about the run, and it is not attached. There, a number
  that is a calibration target or an input of the plant is marked "by construction", and the
  plant's standard uncertainty — its sensitivity to each tuned reading, the experiment's
  ``NAME.sensitivity.json`` (`bench.campaigns.sensitivity`) — joins the run's own;
* with ``check`` and the experiment's ``paper_checks`` parameter on, a verdict ``NAME_vs_paper``
  = |value − paper| / |paper| (%) is added: basis "paper", pass while the intervals overlap
  (|value − paper| ≤ 2u + half-width; marginal to 3u); for a by-construction number on the
  simulated bench basis "calibration" (the plant still hits its calibration target within 25 %;
  never in the verdict).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from bench.analysis.score import COVERAGE_K, Limit, Scores, combined_uncertainty

#: the robot description's set (models.robot.ROBOT_SETS) each fixture's paper measured
PAPER_ROBOT = {"gccr": "gccr", "spring": "gccr", "notched": "notched", "friction": "notched",
               "cylinder": "arm"}

#: how closely a calibrated plant must still hit a calibration target (relative), pass / marginal
CALIBRATION_TOLERANCE = (0.25, 0.5)


def sim_plant(run) -> tuple[str | None, dict] | None:
    """(fixture, plant truth) of a run on the simulated bench (its truth records ``plant``), None for
    any other log — a real bench's (no truth), a test rig's or an older log's (a flat truth, no
    plant): those are compared like a real bench's."""
    t = dict(getattr(run, "truth", None) or {})
    if isinstance(t.get("plant"), dict):
        return t.get("fixture"), dict(t["plant"])
    return None


def default_truth(fixture: str) -> dict:
    """The defaults of a plant's truth dataclass (fields with a None default left out)."""
    from drivers.sim.plants import make_plant

    plant: Any = make_plant(fixture)  # every plant keeps its truth dataclass as .t
    t = plant.t
    return {f.name: getattr(t, f.name) for f in dataclasses.fields(t) if f.default is not None}


def paper_calibrated(fixture: str | None, truth: dict) -> bool:
    """True when `truth` is the plant's default truth — the plant calibrated to the paper — on every
    field with a default (numbers within 1e-12 relative)."""
    if not fixture:
        return False
    try:
        want = default_truth(fixture)
    except ValueError:
        return False
    for k, v in want.items():
        have = truth.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            if have != v:
                return False
        elif not (isinstance(have, (int, float)) and math.isclose(float(have), float(v), rel_tol=1e-12,
                                                                    abs_tol=1e-15)):
            return False
    return True


def plant_uncertainty(table: dict | None, name: str) -> float | None:
    """The plant's standard uncertainty of measurement `name` from a sensitivity table: the
    root-sum-square over the tuned readings of half the change between −step and +step (each
    reading's ±step taken as its 1σ range); None when the table has no such row."""
    rows = (table or {}).get("rows") or {}
    row = rows.get(name)
    if not row:
        return None
    total = 0.0
    for r in (table or {}).get("readings", {}):
        lo, hi = row.get("minus", {}).get(r), row.get("plus", {}).get(r)
        if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
            return None
        total += (0.5 * (hi - lo)) ** 2
    return math.sqrt(total)


def paper_robot(experiment, run) -> bool:
    """The run's robot (the description its log recorded, not a re-scoring's fitted values) is the
    prototype the experiment's paper measured."""
    from models.robot import is_prototype

    name = PAPER_ROBOT.get(str(getattr(experiment, "fixture", "") or ""))
    if name is None:
        return True
    tables = getattr(run, "model_params_raw", None) or {}
    return is_prototype({name: tables.get(name) or {}}, name)


def attach_published(experiment, run, scores: Scores) -> None:
    """See the module docstring."""
    pubs = dict(getattr(experiment, "published", None) or {})
    if not pubs:
        return
    if not paper_robot(experiment, run):
        scores.series["paper_comparison"] = (
            "not compared with the paper: the bench's robot description is not the paper's prototype")
        return
    params = run.params
    sim = sim_plant(run)
    calibrated = sim is None or paper_calibrated(sim[0] or experiment.fixture, sim[1])
    if not calibrated:
        scores.series["paper_comparison"] = (
            "not compared with the paper: the simulated plant is not the one calibrated to the paper "
            "(its truth differs from the plant's defaults)")
        return
    step = (experiment.sensitivity or {}).get("step")
    checks = bool(params.get("paper_checks", True)) if hasattr(params, "get") else True
    for m in list(scores.measurements):
        pub = pubs.get(m.name)
        if pub is None or not pub.applies(params):
            continue
        changes: dict[str, Any] = dict(paper=pub.value, paper_half_width=pub.half_width,
                                       paper_where=pub.where,
                                       reading=pub.reading or m.reading or f"as measured: {m.doc}",
                                       paper_note=pub.inconsistent or pub.note or m.paper_note)
        if pub.inconsistent:
            changes["paper_consistent"] = False
        if sim is not None:
            if pub.by_construction:
                changes["by_construction"] = pub.by_construction
            up = plant_uncertainty(experiment.sensitivity, m.name)
            if up is not None:
                n = len((experiment.sensitivity or {}).get("readings", {}))
                changes["u_plant"] = up
                changes["u_note"] = "; ".join(x for x in (
                    m.u_note, f"plant: ±{(step or 0) * 100:g} % on each of its {n} tuned readings "
                              f"({experiment.name} sensitivity table)") if x)
        new = scores.replace(m.name, **changes)
        if pub.check and checks and not pub.inconsistent:
            _add_check(scores, new, sim is not None)


def _add_check(s: Scores, m, simulated: bool) -> None:
    p = float(m.paper)
    err = abs(m.value - p) / abs(p) * 100.0 if p and math.isfinite(m.value) else float("nan")
    name = f"{m.name}_vs_paper"
    if m.by_construction and simulated:
        lo, hi = (t * 100 for t in CALIBRATION_TOLERANCE)
        s.add(name, err, "%", Limit.at_most(lo, hi), basis="calibration",
              doc=f"|{m.name} − paper {p:.4g}| / paper: the simulated plant still hits its calibration "
                  f"target ({m.by_construction})")
        return
    u = combined_uncertainty(m.u_run, m.u_plant)
    if u is None or not p:
        return  # no uncertainty, no comparison: the agreement says so
    scale = 100.0 / abs(p)
    s.add(name, err, "%", Limit.at_most((COVERAGE_K * u + m.paper_half_width) * scale,
                                        ((COVERAGE_K + 1) * u + m.paper_half_width) * scale),
          basis="paper", doc=f"|{m.name} − paper {p:.4g}| / paper; passes while the intervals overlap "
                             f"({m.reading or 'as measured'})")
