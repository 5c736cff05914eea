"""Calibrate, then score: the demo's fitted parameter set and the re-scores with it.

A lab calibrates the models on the bench before it validates them. After the
demo's fits (`bench.campaigns.campaign.run_fits`, ``fits.json``) this module

1. builds one fitted parameter set per recorded model set ([gccr], [notched],
   [arm]) from those fits only — never from the plant truth. Rule: for every
   parameter-set key that at least one successful fit estimates, take the fit
   with the smallest *block* standard error (`bench.analysis.fit`: the residuals'
   correlation and the model-form misfit in it, so an overconfident s²·(JᵀJ)⁻¹ of
   a fit with a smooth misfit is not picked for it; ties: the order of the fits); keys that
   no fit estimates keep the nominal value (they are not written). Fitted
   quantities that are no input of a recorded set (the cylinder's measured
   series stiffness and backlash, the friction slope dμ/dα) are listed as
   comments, not applied;
2. writes it as a ``--params`` file, ``DIR/fitted-params.toml``;
3. re-scores every log with it through `bench.analysis.replaying.replay_many` (the same
   analysis as the live run and `bench replay`) into ``DIR/fitted/NAME.scores.json`` (and
   ``DIR/fitted/scores.json``, all of them keyed by name, like the live ``DIR/scores.json``);
   the live ``DIR/NAME.scores.json`` files are not touched;
4. renders the "nominal params" vs "fitted params" summary and its explanation.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

#: the parameter sets a log records (and a ``--params`` file can override)
RECORDED_SETS = ("gccr", "notched", "arm")

RULE = ("for each parameter, the successful demo fit with the smallest block standard error (the "
        "residuals' correlation included, docs/paper-consistency.md#5-fit-uncertainties; fits only, never "
        "the "
        "plant truth)")


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def fitted_param_set(fits: list[dict]) -> dict:
    """{"sets": {set: {key: choice}}, "not_applied": [...]} from fits.json entries; a choice is
    {"value", "stderr", "nominal", "experiment", "candidates": [(experiment, value, stderr), ...]}.
    Reads only each fit's value, standard error and starting (nominal) value."""
    cands: dict[tuple[str, str], list[dict]] = {}
    not_applied: list[dict] = []
    for f in fits:
        if "error" in f or not f.get("success", False) or not f.get("identifiable", True):
            continue  # a failed fit, or one whose data do not identify its parameters
        for p in f.get("params", {}).values():
            table, key = p["key"].split(".", 1)
            if not (_finite(p.get("value")) and _finite(p.get("stderr"))):
                continue
            c = {"experiment": f["experiment"], "value": float(p["value"]), "stderr": float(p["stderr"]),
                 "nominal": p.get("initial")}
            if table in RECORDED_SETS:
                cands.setdefault((table, key), []).append(c)
            else:
                not_applied.append({"key": p["key"], **c})
    sets: dict[str, dict[str, dict]] = {s: {} for s in RECORDED_SETS}
    for (table, key), cs in cands.items():
        best = min(cs, key=lambda c: c["stderr"])  # min() keeps the first of equals
        sets[table][key] = {**best, "candidates": [(c["experiment"], c["value"], c["stderr"]) for c in cs]}
    return {"sets": sets, "not_applied": not_applied}


def override_of(fitted: dict) -> dict:
    """The ``--params`` tables {set: {key: value}} of a fitted set."""
    return {s: {k: c["value"] for k, c in kv.items()} for s, kv in fitted["sets"].items()}


def fitted_toml(fitted: dict) -> str:
    """The fitted set as a ``--params`` TOML file, each value with its source as a comment."""
    lines = ["# bench demo: fitted parameter set, built from this demo's own fits (fits.json).",
             f"# Rule: {RULE}.",
             "# Keys not listed keep the nominal value of models/params/*.toml.",
             "# Re-score a log with it: bench replay LOG --params fitted-params.toml"]
    for s in RECORDED_SETS:
        lines += ["", f"[{s}]"]
        kv = fitted["sets"].get(s, {})
        if not kv:
            lines.append(f"# no demo fit estimates a parameter of the {s} set")
        for k, c in sorted(kv.items()):
            others = "; ".join(f"{e} {v:.6g} ± {se:.2g}" for e, v, se in c["candidates"])
            lines.append(f"# from the {c['experiment']} fit (nominal {c['nominal']!r}); candidates: {others}")
            lines.append(f"{k} = {c['value']!r}")
    if fitted["not_applied"]:
        lines += ["", "# Fitted but not applied (no input of a recorded parameter set):"]
        for c in fitted["not_applied"]:
            lines.append(f"#   {c['key']} = {c['value']:.6g} ± {c['stderr']:.2g} ({c['experiment']} fit)")
    return "\n".join(lines) + "\n"


def close_loop(out_dir: Path, results: list[dict], fits: list[dict], *, jobs: int = 2,
               progress: bool = False) -> dict:
    """Write DIR/fitted-params.toml, DIR/fitted/NAME.scores.json for every log that ran and
    DIR/fitted/scores.json.
    Returns {"fitted", "path", "results"} (results as `replay_many`'s)."""
    from bench.analysis.replaying import load_override, replay_many

    out_dir = Path(out_dir)
    fitted = fitted_param_set(fits)
    path = out_dir / "fitted-params.toml"
    from common.files import write_text_atomic

    write_text_atomic(path, fitted_toml(fitted))
    override = load_override(path)  # score with exactly what the file says
    logs = [out_dir / f"{r['name']}.mcap" for r in results if "scores" in r]
    rescored = replay_many(logs, out_dir / "fitted", override, jobs=jobs, progress=progress) if logs else []
    combined = {r["name"]: json.loads(Path(r["path"]).read_text(encoding="utf-8"))  # as written
                for r in rescored if "scores" in r}
    (out_dir / "fitted").mkdir(exist_ok=True)
    write_text_atomic(out_dir / "fitted" / "scores.json", json.dumps(combined, indent=2) + "\n")
    return {"fitted": fitted, "path": path, "results": rescored}


def _by_name(rescored: list[dict]) -> dict[str, dict]:
    """`replay_many` results by log name (an error entry has only "log" and "error")."""
    return {r.get("name") or Path(r["log"]).stem: r for r in rescored}


def _head(experiment: str, ms: list[dict]) -> dict[str, dict]:
    from bench.analysis.replaying import headline

    return {m["name"]: m for m in headline(experiment, ms)}


def _val(m: dict | None) -> str:
    if m is None:
        return "—"
    v = m["value"]
    s = "nan" if v is None else f"{v:.4g}"
    s += f" {m['unit']}" if m["unit"] else ""
    return s + (f" ({m['verdict']})" if m["verdict"] != "info" else "")


def calibrated_from(fitted: dict) -> dict[str, list[str]]:
    """experiment → the set.key values taken from its fit."""
    out: dict[str, list[str]] = {}
    for s, kv in fitted["sets"].items():
        for k, c in sorted(kv.items()):
            out.setdefault(c["experiment"], []).append(f"{s}.{k}")
    return out


def verdicts_table(nominal: list[dict], rescored: list[dict], fitted: dict, *, links: bool = False) -> str:
    """Markdown: per experiment the verdict with the nominal and with the fitted parameters, the
    headline figures (nominal → fitted) and which fitted values came from its own log; `links`
    makes the names links to the report's sections."""
    by = _by_name(rescored)
    cal = calibrated_from(fitted)
    rows = ["| experiment | nominal params | fitted params | headline: nominal → fitted | calibrates |",
            "|---|---|---|---|---|"]
    for r in nominal:
        if "scores" not in r:
            continue
        s = r["scores"]
        f = by.get(r["name"], {})
        fs = f.get("scores")
        hn = _head(s["experiment"], s["measurements"])
        hf = _head(s["experiment"], fs["measurements"]) if fs else {}
        cells = []
        for name, m in hn.items():
            a, b = _val(m), _val(hf.get(name))
            cells.append(f"{name}={a}" if a == b else f"{name}={a} → {b}")
        if fs:  # other measurements whose verdict the calibration changes
            vf = {m["name"]: m["verdict"] for m in fs["measurements"]}
            other = [f"{m['name']} {m['verdict']} → {vf[m['name']]}" for m in s["measurements"]
                     if m["name"] not in hn and m["name"] in vf and vf[m["name"]] != m["verdict"]]
            if other:
                more = f" (+{len(other) - 4} more)" if len(other) > 4 else ""
                cells.append("verdict changes: " + ", ".join(other[:4]) + more)
        from bench.analysis.replaying import verdict_cause

        causes = {label: verdict_cause(sc, shown=list(hn)) if sc else "" for label, sc in
                  (("nominal", s), ("fitted", fs))}
        same = causes["nominal"].split("=")[0] == causes["fitted"].split("=")[0]
        if causes["nominal"] and same:
            cells.append(causes["nominal"])      # the same measurement both ways: said once, nominal
        else:
            cells += [f"{label} {c}" for label, c in causes.items() if c]
        fv = f"**{fs['verdict']}**" if fs else f"not re-scored: {f.get('error', 'no log')}"
        name = f"[{r['name']}](#{r['name']})" if links else r["name"]
        rows.append(f"| {name} | **{s['verdict']}** | {fv} | {'; '.join(cells)} | "
                    f"{', '.join(cal.get(r['name'], [])) or '—'} |")
    return "\n".join(rows)


def _pairs(nominal: list[dict], rescored: list[dict]):
    """(name, nominal scores, fitted scores) of every experiment scored both ways."""
    by = {n: r.get("scores") for n, r in _by_name(rescored).items()}
    return [(r["name"], r["scores"], by[r["name"]]) for r in nominal if "scores" in r and by.get(r["name"])]


def explanation(nominal: list[dict], rescored: list[dict], fitted: dict) -> str:
    """Two sentences: what the calibration changed, and why the verdicts differ (from the data)."""
    changes = []
    for s, kv in fitted["sets"].items():
        for k, c in kv.items():
            n = c["nominal"]
            rel = (c["value"] - n) / n * 100 if _finite(n) and n else float("nan")
            changes.append((abs(rel) if _finite(rel) else -1.0, f"{s}.{k}", n, c, rel))
    if not changes:
        return "No demo fit estimates a recorded model parameter, so both columns score the nominal sets."
    changes.sort(key=lambda t: -t[0])
    parts = [f"{key} {n:.4g} → {c['value']:.4g} ({rel:+.1f} %, {c['experiment']} fit)"
             for _, key, n, c, rel in changes]
    pairs = _pairs(nominal, rescored)
    moved = [f"{n} {a['verdict']} → {b['verdict']}" for n, a, b in pairs if a["verdict"] != b["verdict"]]
    still = []
    for n, a, b in pairs:
        vb = {m["name"]: m["verdict"] for m in b["measurements"]}
        bad = [m["name"] for m in a["measurements"] if m["verdict"] == "fail" and vb.get(m["name"]) == "fail"]
        if bad:
            still.append(f"{n}: {', '.join(bad[:3])}{' …' if len(bad) > 3 else ''}")
    s1 = ("The fitted column re-scores the same logs with the values this demo calibrated from its own "
          "fits instead of the papers' nominal values (" + "; ".join(parts) + "), so every model "
          "prediction that uses them moves.")
    s2 = (f"Verdicts change where the nominal value was what the model got wrong "
          f"({', '.join(moved) or 'none here'})"
          + (f"; measurements that fail with both sets ({'; '.join(still)}) are not fixed by "
             f"the calibrated values — there the model's form, or a parameter no fit calibrates, differs "
             f"from the bench" if still else "")
          + "; and a log listed under 'calibrates' is scored against values fitted to itself, a "
            "consistency check rather than an independent validation.")
    return s1 + " " + s2


def summary_text(nominal: list[dict], loop: dict, *, links: bool = False) -> str:
    """The verdicts table and its explanation (report.md's summary, the demo's printout)."""
    return (verdicts_table(nominal, loop["results"], loop["fitted"], links=links) + "\n\n"
            + explanation(nominal, loop["results"], loop["fitted"]))
