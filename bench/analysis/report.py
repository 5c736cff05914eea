"""Reports: Markdown + PNG plots that mirror the papers' figures, and "paper vs this run".

`write_report(dir)` reads every ``NAME.scores.json`` (and the plot data in
``NAME.series.json``) in `dir`, draws one figure per experiment after the
paper's figure (000 Fig 9–13, 002 Fig 11 and 13, 004 load–deflection), and
writes ``report.md``: a summary table, a "paper vs this run" table for every
published number, every measurement with its limit and verdict, and the plots.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from bench import experiments
from bench.analysis.score import COVERAGE_K, combine, paper_agreement, paper_diff_pct
from bench.experiments import Experiment
from common.errors import BenchError, ConfigError


def load_dir(d: Path) -> list[tuple[dict, dict]]:
    """(scores, series) of every STEM.scores.json in `d`, in the registry's order; a scores dict
    gets its file stem as "label" (the experiment name unless several logs of one experiment)."""
    out = []
    found = {p.name[: -len(".scores.json")]: p for p in d.glob("*.scores.json")}
    order = [n for n in experiments.names() if n in found] + sorted(set(found) - set(experiments.names()))
    for stem in order:
        scores = _read_json(found[stem])
        if not isinstance(scores, dict) or "measurements" not in scores:
            continue
        scores = check_scores(scores, found[stem])
        scores["label"] = stem
        sp = d / f"{stem}.series.json"
        series = _read_json(sp) if sp.exists() else {}
        if not isinstance(series, dict):
            raise ConfigError(f"{sp}: expected a JSON object of plot data; re-run or `bench replay` the log")
        out.append((scores, series))
    return out


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not readable JSON ({exc}); re-run the experiment or score its log "
                          f"again with `bench replay`") from exc


def check_scores(scores, path) -> dict:
    """`scores` (a NAME.scores.json as read) if it has what a report reads, else ConfigError naming
    `path` and the missing piece."""
    how = "re-run the experiment or score its log again with `bench replay`"
    if not isinstance(scores, dict):
        raise ConfigError(f"{path}: expected a JSON object of scores; {how}")
    for k, t in (("experiment", str), ("verdict", str), ("measurements", list)):
        if not isinstance(scores.get(k), t):
            raise ConfigError(f"{path}: no {k!r} ({t.__name__}) in the scores; {how}")
    for i, m in enumerate(scores["measurements"]):
        ok = (isinstance(m, dict) and "value" in m and isinstance(m.get("name"), str)
              and isinstance(m.get("unit"), str) and isinstance(m.get("verdict"), str)
              and (m.get("value") is None or isinstance(m["value"], (int, float)))
              and (m.get("limit") is None or isinstance(m["limit"], dict))
              and (m.get("paper") is None or isinstance(m["paper"], (int, float))))
        if not ok:
            raise ConfigError(f"{path}: measurements[{i}] needs name, value, unit and verdict; {how}")
    if scores.get("fits") is not None and not isinstance(scores["fits"], dict):
        raise ConfigError(f"{path}: 'fits' must be a JSON object; {how}")
    return scores


#: what the "Paper vs this run" table says about its columns
PAPER_TABLE_NOTE = (
    "Every published number an experiment compares with (docs/paper-consistency.md). *this run* is the "
    f"value ± the half-width of its {COVERAGE_K:g}σ interval (≈ 95 %), from its combined standard "
    "uncertainty: the run's own (sensor noise, seeds) and, on the simulated bench, the plant's (its "
    "sensitivity to each tuned reading); *paper* is ± its print rounding. *Agreement*: **agrees** when "
    "the two intervals overlap, **differs** when they do not; **by construction** when the paper's number "
    "is a calibration target or an input of the simulated plant (no evidence: never counted); **paper "
    "inconsistent** only where the paper's own numbers contradict each other. *Reading* names the "
    "reading, metric or protocol the comparison assumes where the paper is ambiguous. The *verdict* is "
    "the measurement's limit, which may compare with something else than the paper: the column before it "
    "says with what (model, paper, plant truth or a calibration target in simulation, a sanity check).")

#: how the report names a measurement's basis
BASIS_TEXT = {"model": "model", "paper": "paper", "truth": "plant truth (sim only)", "sanity": "sanity check",
              "calibration": "plant calibration target (sim only)"}


def _basis(m: dict) -> str:
    if m.get("limit") is None:
        return "—"
    b = BASIS_TEXT.get(str(m.get("basis")), "unspecified")
    return f"{b}, by construction" if m.get("by_construction") else b


def _limit_cell(m: dict) -> str:
    lim = (m.get("limit") or {}).get("text")
    return f"{lim} ({_basis(m)})" if lim else "— (info)"


def agreement_of(m: dict) -> str | None:
    """A scores-file measurement's paper agreement (recomputed for files written before it was stored)."""
    a = m.get("paper_agreement")
    if a is None and m.get("paper") is not None:
        u = (m.get("uncertainty") or {}).get("combined")
        a = paper_agreement(m.get("value"), m.get("paper"), u=u, half_width=m.get("paper_half_width") or 0.0,
                            consistent=m.get("paper_consistent", True) is not False,
                            by_construction=m.get("by_construction") or "")
    return a


def _agreement(m: dict) -> str:
    a = agreement_of(m)
    note = m.get("paper_note")
    if a == "paper inconsistent":  # the paper contradicts itself here (docs/paper-consistency.md)
        return f"**paper inconsistent**: {note or 'docs/paper-consistency.md'}"
    if a == "by construction":
        text = f"by construction: {m.get('by_construction')}"
    else:
        text = a or "—"
    return f"{text} ({note})" if note else text


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{v:+.1f} %"


def _value_cell(m: dict) -> str:
    u = (m.get("uncertainty") or {}).get("combined")
    v = _fmt(m.get("value"))
    if u is None or v == "—":
        return v
    return f"{v} ± {_fmt(COVERAGE_K * u)}"


def _paper_cell(m: dict) -> str:
    h = m.get("paper_half_width") or 0.0
    p = _fmt(m.get("paper"))
    return f"{p} ± {_fmt(h)}" if h else p


def agreement_counts(runs) -> dict[str, int]:
    """How many compared rows agree, differ, are by construction, paper inconsistent, lack an uncertainty."""
    out: dict[str, int] = {}
    for s, _ in runs:
        for m in s["measurements"]:
            if m.get("paper") is not None:
                a = agreement_of(m) or "—"
                out[a] = out.get(a, 0) + 1
    return out


def truth_check(s: dict) -> str:
    """Combined verdict of the plant-truth comparisons of one scores dict ("—": none, e.g. hardware)."""
    vs = [m["verdict"] for m in s["measurements"] if m.get("basis") == "truth" and m.get("limit")]
    return combine(vs) if vs else "—"


def fits_table(fits: dict) -> list[str]:
    """The fits of a scores file as a Markdown table: fit, quantity, value (nested keys dotted)."""
    rows: list[tuple[str, str, str]] = []

    def walk(fit: str, prefix: str, v) -> None:
        if isinstance(v, dict):
            for k in sorted(v):
                walk(fit, f"{prefix}.{k}" if prefix else str(k), v[k])
        elif isinstance(v, list):
            shown = ", ".join(_fmt(x) for x in v[:6]) + (f", … ({len(v)} values)" if len(v) > 6 else "")
            rows.append((fit, prefix, f"[{shown}]"))
        else:
            rows.append((fit, prefix, _fmt(v)))

    for name in sorted(fits):
        walk(name, "", fits[name])
    if not rows:
        return []
    return ["Fits:", "", "| fit | quantity | value |", "|---|---|---|",
            *(f"| {f} | {q or '—'} | {v} |" for f, q, v in rows)]


def _fmt(v, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, (int, float)):
        s = f"{v:.4g}"
    else:
        s = str(v)
    return f"{s} {unit}".strip()


def write_report(d: str | Path, *, title: str = "continuum-bench report", preamble: str = "",
                 summary: str = "") -> Path:
    """`summary` (Markdown), when given, replaces the default summary table (e.g. the demo's
    nominal-vs-fitted verdicts, bench/analysis/calibrate.py)."""
    d = Path(d)
    runs = load_dir(d)
    lines = [f"# {title}", ""]
    lines += ["## Summary", ""]
    if summary:
        lines.append(summary)
    else:
        lines += ["| experiment | verdict | pass | marginal | fail | info | plant-truth check (sim only) |",
                  "|---|---|---|---|---|---|---|"]
        for s, _ in runs:
            n = {v: sum(1 for m in s["measurements"] if m["verdict"] == v and m.get("basis") != "truth")
                 for v in ("pass", "marginal", "fail", "info")}
            lines.append(f"| [{s['label']}](#{s['label']}) | **{s['verdict']}** | {n['pass']} | "
                         f"{n['marginal']} | {n['fail']} | {n['info']} | {truth_check(s)} |")
    if preamble:
        lines += ["", preamble]
    counts = agreement_counts(runs)
    tally = ", ".join(f"{n} {a}" for a, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    lines += ["", "## Paper vs this run", "", PAPER_TABLE_NOTE, "",
              f"Rows: {sum(counts.values())} ({tally or 'none'}); evidence are only the rows that agree or "
              "differ.", "",
              "| experiment | figure | paper | this run | unit | difference | agreement | reading "
              "| limit (compared with) | verdict |", "|---|---|---|---|---|---|---|---|---|---|"]
    for s, _ in runs:
        for m in s["measurements"]:
            if m.get("paper") is not None:
                lines.append(f"| {s['label']} | {m['name']} | {_paper_cell(m)} | {_value_cell(m)} | "
                             f"{m['unit']} | {_pct(paper_diff_pct(m.get('value'), m['paper']))} | "
                             f"{_agreement(m)} | {m.get('reading') or '—'} | {_limit_cell(m)} | "
                             f"{m['verdict']} |")
    for s, series in runs:
        name, label = s["experiment"], s["label"]
        exp = descriptor_of(name, series)
        title_ = exp.title if exp is not None else name
        lines += ["", f"## {label}", "", f"{title_} — verdict **{s['verdict']}**.", ""]
        params = series.get("params")
        if params:
            lines += ["Parameters: " + ", ".join(f"`{k}={json.dumps(v)}`" for k, v in params.items()), ""]
        lines += ["| measurement | value | unit | limit | compared with | verdict | paper |",
                  "|---|---|---|---|---|---|---|"]
        for m in s["measurements"]:
            lim = (m.get("limit") or {}).get("text", "")
            lines.append(f"| {m['name']} | {_value_cell(m)} | {m['unit']} | {lim} | {_basis(m)} | "
                         f"{m['verdict']} | {_fmt(m.get('paper'))} |")
        exp = descriptor_of(name, series)
        for table in exp.tables if exp is not None else ():
            lines += ["", *table(s)]
        if s.get("fits"):
            lines += ["", *fits_table(s["fits"])]
        for fn in exp.plots if exp is not None and series else ():
            try:
                files = fn(series, d, label)
            except Exception as exc:  # a plot must never lose the report
                lines += ["", f"(plot failed: {type(exc).__name__}: {exc})"]
                files = []
            for f in files:
                lines += ["", f"![{name}]({Path(f).name})"]
    path = d / "report.md"
    from common.files import write_text_atomic

    write_text_atomic(path, "\n".join(lines) + "\n")
    return path


def descriptor_of(name: str, series: dict | None = None) -> Experiment | None:
    """The descriptor of a scored experiment: registered by name, else the file its series records
    (``experiment_source``); None when neither is found (the report then has no plots or tables)."""
    try:
        return experiments.get(name)
    except BenchError:
        pass
    src = (series or {}).get("experiment_source") or {}
    if src.get("kind") == "file" and Path(str(src.get("ref", ""))).is_file():
        try:
            return experiments.load_file(src["ref"])
        except BenchError:
            return None
    return None
