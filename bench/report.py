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
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bench import experiments

PLOTTERS: dict[str, Callable] = {}


def plotter(name: str):
    def deco(fn):
        PLOTTERS[name] = fn
        return fn

    return deco


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def load_dir(d: Path) -> list[tuple[dict, dict]]:
    """(scores, series) of every experiment in `d`, in the registry's order."""
    out = []
    found = {p.name[: -len(".scores.json")]: p for p in d.glob("*.scores.json")}
    order = [n for n in experiments.names() if n in found] + sorted(set(found) - set(experiments.names()))
    for name in order:
        scores = json.loads(found[name].read_text())
        sp = d / f"{name}.series.json"
        series = json.loads(sp.read_text()) if sp.exists() else {}
        out.append((scores, series))
    return out


def _fmt(v, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, (int, float)):
        s = f"{v:.4g}"
    else:
        s = str(v)
    return f"{s} {unit}".strip()


def write_report(d: str | Path, *, title: str = "continuum-bench report", preamble: str = "") -> Path:
    d = Path(d)
    runs = load_dir(d)
    lines = [f"# {title}", ""]
    if preamble:
        lines += [preamble, ""]
    lines += ["## Summary", "", "| experiment | verdict | pass | marginal | fail | info |",
              "|---|---|---|---|---|---|"]
    for s, _ in runs:
        n = {v: sum(1 for m in s["measurements"] if m["verdict"] == v)
             for v in ("pass", "marginal", "fail", "info")}
        lines.append(f"| [{s['experiment']}](#{s['experiment']}) | **{s['verdict']}** | {n['pass']} | "
                     f"{n['marginal']} | {n['fail']} | {n['info']} |")
    lines += ["", "## Paper vs this run", "",
              "Every published number the experiments reproduce (units as in the scores).", "",
              "| experiment | figure | paper | this run | unit | verdict |", "|---|---|---|---|---|---|"]
    for s, _ in runs:
        for m in s["measurements"]:
            if m.get("paper") is not None:
                lines.append(f"| {s['experiment']} | {m['name']} | {_fmt(m['paper'])} | {_fmt(m['value'])} | "
                             f"{m['unit']} | {m['verdict']} |")
    for s, series in runs:
        name = s["experiment"]
        title_ = _title(name)
        lines += ["", f"## {name}", "", f"{title_} — verdict **{s['verdict']}**.", ""]
        params = series.get("params")
        if params:
            lines += ["Parameters: " + ", ".join(f"`{k}={json.dumps(v)}`" for k, v in params.items()), ""]
        lines += ["| measurement | value | unit | limit | verdict | paper |", "|---|---|---|---|---|---|"]
        for m in s["measurements"]:
            lim = (m.get("limit") or {}).get("text", "")
            lines.append(f"| {m['name']} | {_fmt(m['value'])} | {m['unit']} | {lim} | {m['verdict']} | "
                         f"{_fmt(m.get('paper'))} |")
        if s.get("fits"):
            lines += ["", "Fits: `" + json.dumps(s["fits"], sort_keys=True)[:1500] + "`"]
        fn = PLOTTERS.get(name)
        if fn is not None and series:
            try:
                files = fn(series, d)
            except Exception as exc:  # a plot must never lose the report
                lines += ["", f"(plot failed: {type(exc).__name__}: {exc})"]
                files = []
            for f in files:
                lines += ["", f"![{name}]({Path(f).name})"]
    path = d / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _title(name: str) -> str:
    try:
        return experiments.get(name).title
    except Exception:
        return name


def _save(fig, d: Path, fname: str) -> str:
    p = d / fname
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    _plt().close(fig)
    return str(p)


# --------------------------------------------------------------------------- plots


@plotter("spring-calibration")
def _spring(series: dict, d: Path) -> list[str]:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    x = np.asarray(series["extension_mm"], float)
    f = np.asarray(series["force_n"], float)
    up = np.asarray(series["loading"], bool)
    ax.plot(x[up], f[up], "o", label="loading")
    ax.plot(x[~up], f[~up], "s", mfc="none", label="unloading")
    fit = series["fit"]
    xx = np.linspace(0, max(x.max(), 1), 50)
    ax.plot(xx, fit["slope"] * xx / 1000 + fit["intercept"], "-",
            label=f"fit k_s = {fit['slope']:.2f} N/m")
    ax.plot(xx, series["k_model"] * xx / 1000 + fit["intercept"], "--",
            label=f"model {series['k_model']:g} N/m")
    ax.set_xlabel("extension (mm)")
    ax.set_ylabel("force (N)")
    ax.set_title("Tension spring calibration (000 §5.1)")
    ax.legend()
    return [_save(fig, d, "spring-calibration.png")]
