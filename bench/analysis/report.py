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
from bench.analysis.score import PAPER_TOLERANCE, combine, paper_agreement, paper_diff_pct
from common.errors import ConfigError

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
    "Every published number the experiments reproduce (units as in the scores). *Agreement* compares "
    "this run with the paper's number (within the tolerance given in the scores, 25 % unless said "
    "otherwise); *paper inconsistent* marks a published number that contradicts the paper's own data "
    "(docs/paper-consistency.md). The *verdict* is the measurement's limit, which may compare with "
    "something else than the paper: the column before it says with what (model, paper, plant truth "
    "in simulation, or a sanity check).")

#: how the report names a measurement's basis
BASIS_TEXT = {"model": "model", "paper": "paper", "truth": "plant truth (sim only)", "sanity": "sanity check"}


def _basis(m: dict) -> str:
    if m.get("limit") is None:
        return "—"
    return BASIS_TEXT.get(m.get("basis"), "unspecified")


def _limit_cell(m: dict) -> str:
    lim = (m.get("limit") or {}).get("text")
    return f"{lim} ({_basis(m)})" if lim else "— (info)"


def _agreement(m: dict) -> str:
    a = m.get("paper_agreement")
    if a is None:  # scores written before the agreement was recorded
        a = paper_agreement(m.get("value"), m.get("paper"),
                            (m.get("paper_tolerance_pct") or PAPER_TOLERANCE * 100) / 100)
    if m.get("paper_consistent", True) is False:
        a = "paper inconsistent"
    if a == "paper inconsistent":  # the paper contradicts itself here (docs/paper-consistency.md)
        return f"**paper inconsistent**: {m.get('paper_note') or 'docs/paper-consistency.md'}"
    return a or "—"


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{v:+.1f} %"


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
    lines += ["", "## Paper vs this run", "", PAPER_TABLE_NOTE, "",
              "| experiment | figure | paper | this run | unit | difference | agreement "
              "| limit (compared with) | verdict |", "|---|---|---|---|---|---|---|---|---|"]
    for s, _ in runs:
        for m in s["measurements"]:
            if m.get("paper") is not None:
                lines.append(f"| {s['label']} | {m['name']} | {_fmt(m['paper'])} | {_fmt(m['value'])} | "
                             f"{m['unit']} | {_pct(paper_diff_pct(m.get('value'), m['paper']))} | "
                             f"{_agreement(m)} | {_limit_cell(m)} | {m['verdict']} |")
    for s, series in runs:
        name, label = s["experiment"], s["label"]
        title_ = _title(name)
        lines += ["", f"## {label}", "", f"{title_} — verdict **{s['verdict']}**.", ""]
        params = series.get("params")
        if params:
            lines += ["Parameters: " + ", ".join(f"`{k}={json.dumps(v)}`" for k, v in params.items()), ""]
        lines += ["| measurement | value | unit | limit | compared with | verdict | paper |",
                  "|---|---|---|---|---|---|---|"]
        for m in s["measurements"]:
            lim = (m.get("limit") or {}).get("text", "")
            lines.append(f"| {m['name']} | {_fmt(m['value'])} | {m['unit']} | {lim} | {_basis(m)} | "
                         f"{m['verdict']} | {_fmt(m.get('paper'))} |")
        table = TABLES.get(name)
        if table is not None:
            lines += ["", *table(s)]
        if s.get("fits"):
            lines += ["", *fits_table(s["fits"])]
        fn = PLOTTERS.get(name)
        if fn is not None and series:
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


def _paper_table(s: dict, title: str, suffixes: list[tuple[str, str]]) -> list[str]:
    """Table 3/4 of paper 000 rebuilt: per length (and SAM state), paper / this run."""
    ms = {m["name"]: m for m in s["measurements"]}
    cols = [("EE_d", "mm"), ("EE_L075", "%"), ("AE_d", "mm"), ("AE_L075", "%")]
    out = [f"{title} (paper / this run; % of 0.75 m as in the paper, docs/errata.md#000-tables-3-and-4)", "",
           "| length | state | EE_d (mm) | EE_L (%) | AE_d (mm) | AE_L (%) |", "|---|---|---|---|---|---|"]
    tags = sorted({k.split("@", 1)[1] for k in ms if k.startswith("EE_d@")})
    for suf, state in suffixes:
        for tag in tags:
            if suf and not tag.endswith(suf) or not suf and "_" in tag:
                continue
            cells = []
            for c, _ in cols:
                m = ms.get(f"{c}@{tag}")
                cells.append("—" if m is None else f"{_fmt(m.get('paper'))} / {_fmt(m['value'])}")
            out.append(f"| {tag.split('m', 1)[0]} m | {state} | " + " | ".join(cells) + " |")
    return out


TABLES: dict[str, Callable] = {
    "shape-vs-length": lambda s: _paper_table(s, "Table 3", [("", "with SAM")]),
    "sam-effect": lambda s: _paper_table(s, "Table 4", [("_sam", "with SAM"), ("_nosam", "no SAM")]),
}


def _title(name: str) -> str:
    try:
        return experiments.get(name).title
    except Exception:
        return name


def _save(fig, d: Path, fname: str) -> str:
    p = d / fname
    fig.tight_layout()
    from common.files import atomic_write

    with atomic_write(p) as tmp:  # the same suffix: matplotlib picks the format from it
        fig.savefig(tmp, dpi=110, bbox_inches="tight", pad_inches=0.05)
    _plt().close(fig)
    return str(p)


# --------------------------------------------------------------------------- plots

#: the two SAM states of the paper-000 plots: series key, colour, legend text
_SAM_STYLES = (("sam", "C0", "with SAM"), ("nosam", "C3", "without SAM"))


@plotter("spring-calibration")
def _spring(series: dict, d: Path, stem: str) -> list[str]:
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
    return [_save(fig, d, stem + ".png")]


def _ab_mm(points) -> tuple[np.ndarray, np.ndarray]:
    """(x along the base axis, y up) in mm from model (a, b) points in m."""
    p = np.asarray(points, float).reshape(-1, 2)
    return p[:, 1] * 1000, -p[:, 0] * 1000


@plotter("shape-vs-length")
def _shapes(series: dict, d: Path, stem: str) -> list[str]:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, L in enumerate(series["lengths_m"]):
        c = f"C{i}"
        ax.plot(*_ab_mm(series["predicted"][i]), "-", color=c, label=f"model L={L:.2f} m")
        ax.plot(*_ab_mm(series["measured"][i]), "o", color=c, ms=4, mfc="none", label=f"measured L={L:.2f} m")
        if series.get("measured_centreline"):  # the curve scored (older series: markers only)
            ax.plot(*_ab_mm(series["measured_centreline"][i]), ":", color=c, lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the base axis (mm)")
    ax.set_ylabel("y up (mm)")
    ax.set_title(f"Predicted ({series.get('model', 'paper')} model) and measured shapes (000 Fig 9)")
    ax.legend(fontsize=7, ncol=2)
    files = [_save(fig, d, stem + "-fig9.png")]
    L = np.asarray(series["lengths_m"])
    ee = np.array([e["EE_d"] for e in series["errors"]])
    ae = np.array([e["AE_d"] for e in series["errors"]])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    a1.plot(L, ee * 1000, "o-", color="C0", label="EE_d")
    a1.plot(L, ae * 1000, "s-", color="C1", label="AE_d")
    table3 = _table3()
    if table3:
        tl = np.array(sorted(table3))
        a1.plot(tl, [table3[x][0] * 1000 for x in tl], "o", color="C0", mfc="none", ms=8, ls=":",
                label="EE_d paper (Table 3)")
        a1.plot(tl, [table3[x][2] * 1000 for x in tl], "s", color="C1", mfc="none", ms=8, ls=":",
                label="AE_d paper (Table 3)")
    a1.set_xlabel("robot length (m)")
    a1.set_ylabel("error (mm)")
    a1.set_title("(a) absolute errors")
    a1.legend(fontsize=7)
    a2.plot(L, ee / L * 100, "o-", label="EE_L (÷L)")
    a2.plot(L, ae / L * 100, "s-", label="AE_L (÷L)")
    a2.plot(L, ee / 0.75 * 100, "o--", label="EE_L (÷0.75 m)")
    a2.plot(L, ae / 0.75 * 100, "s--", label="AE_L (÷0.75 m)")
    if table3:
        a2.plot(tl, [table3[x][1] for x in tl], "o", color="k", mfc="none", ms=8, ls=":",
                label="EE_L paper (Table 3)")
        a2.plot(tl, [table3[x][3] for x in tl], "s", color="k", mfc="none", ms=8, ls=":",
                label="AE_L paper (Table 3)")
    a2.set_xlabel("robot length (m)")
    a2.set_ylabel("relative error (%)")
    a2.set_title("(b) relative errors")
    a2.legend(fontsize=7)
    files.append(_save(fig, d, stem + "-fig10.png"))
    return files


def _table3() -> dict:
    """000 Table 3 (length → EE_d m, EE_L %, AE_d m, AE_L %) from the experiment, {} if absent."""
    try:
        return dict(experiments.get("shape-vs-length").module.TABLE3)
    except (KeyError, AttributeError):
        return {}


#: per SAM state: marker, line style and marker size, so coinciding curves stay visible
_SAM_MARKS = {"sam": ("o", "-", 7), "nosam": ("x", "--", 5)}


@plotter("sam-effect")
def _sam(series: dict, d: Path, stem: str) -> list[str]:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    meas = {}
    for key, c, lab in _SAM_STYLES:
        s = series[key]
        mk, ls, ms = _SAM_MARKS[key]
        ax.plot(*_ab_mm(s["predicted"][0]), ls, color=c, lw=2.2 if key == "sam" else 1.2,
                label=f"model {lab}")
        meas[key] = np.column_stack(_ab_mm(s["measured"][0]))
        ax.plot(*_ab_mm(s["measured"][0]), mk, color=c, ms=ms, mfc="none", label=f"measured {lab}")
        if s.get("measured_centreline"):
            ax.plot(*_ab_mm(s["measured_centreline"][0]), ":", color=c, lw=1)
    a, b = meas.get("sam"), meas.get("nosam")
    if a is not None and b is not None and a.shape == b.shape and len(a):
        gap = float(np.max(np.linalg.norm(a - b, axis=1)))
        if gap < 1.0:
            ax.text(0.02, 0.03, f"measured shapes coincide (largest gap {gap:.2f} mm)",
                    transform=ax.transAxes, fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the base axis (mm)")
    ax.set_ylabel("y up (mm)")
    ax.set_title(f"SAM effect at {series['length_m']:.2f} m: CD_p = {series['cd_p_m'] * 1000:.1f} mm, "
                 f"CD_e = {series['cd_e_m'] * 1000:.1f} mm (000 Fig 11)", fontsize=9)
    ax.legend(fontsize=8)
    files = [_save(fig, d, stem + ".png")]
    if series.get("friction_state"):  # the simulated plant's rod–disk contacts
        files.append(_friction_state(series["friction_state"], d, stem))
    return files


def _friction_state(state: dict, d: Path, stem: str) -> str:
    """Sliding and friction state along the robot after growth, with / without the SAM."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for col, (key, _, lab) in enumerate(_SAM_STYLES):
        st = state[key]
        s = np.asarray(st["s_m"]) * 1000
        for i, (c, rod) in enumerate(zip(("C0", "C1", "C2"), ("rod 1 (y = +r/2)", "rod 2 (y = −r)",
                                                               "rod 3 (y = +r/2)"))):
            axes[0, col].plot(s, st["utilisation"][i], color=c, ls="-" if i != 2 else "--", label=rod)
            axes[1, col].plot(s, st["slip_permille"][i], color=c, ls="-" if i != 2 else "--", label=rod)
        for y in (1.0, -1.0):
            axes[0, col].axhline(y, color="k", lw=0.6, ls=":")
        axes[0, col].axhline(st["static_ratio"], color="k", lw=0.6, ls="--")
        axes[0, col].axhline(-st["static_ratio"], color="k", lw=0.6, ls="--")
        mode = "disks ride on the rods" if st["rides"] else "rods slide through the disks"
        axes[0, col].set_title(f"{lab}: {mode}; tip sag {st['tip_sag_m'] * 1000:.1f} mm", fontsize=9)
        axes[0, col].set_ylabel("SAM friction / kinetic limit")
        axes[1, col].set_ylabel("slid strain of the rod (‰)")
        axes[1, col].set_xlabel("arc length from the base (mm)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Simulated plant after growth: rod–disk friction (±1 kinetic, dashed: static limit) "
                 "and sliding along the robot", fontsize=9)
    return _save(fig, d, stem + "-friction.png")


@plotter("stiffness")
def _stiff(series: dict, d: Path, stem: str) -> list[str]:
    plt = _plt()
    L = np.asarray(series["lengths_m"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    for key, c, lab in _SAM_STYLES:
        s = series[key]
        dx = np.asarray(s["dx_m"], float) * 1000
        a1.plot(L, dx, "o", color=c, label=lab)
        ok = np.isfinite(dx) & (L > 0)
        if ok.sum() >= 2:  # a cantilever's tip deflection under a tip load grows as L³ (F L³ / 3EI)
            c3 = float(np.sum(dx[ok] * L[ok] ** 3) / np.sum(L[ok] ** 6))
            ll = np.linspace(0.0, float(L.max()), 60)
            a1.plot(ll, c3 * ll ** 3, "-", color=c, lw=1, label=f"fit ΔX = c·L³ ({lab})")
        k = np.asarray(s["k_r"], float)
        a2.plot(L, k, "o", color=c, label=f"measured {lab}")
        a2.plot(L, np.asarray(s["k_model"], float), "--", color=c, label=f"model {lab}")
    a1.set_xlabel("robot length (m)")
    a1.set_ylabel(f"tip deflection ΔX under {series['load_n']:g} N (mm)")
    a1.set_title("(a) deflection vs length")
    a1.legend(fontsize=8)
    a2.set_xlabel("robot length (m)")
    a2.set_ylabel("k_r = F_cp / ΔX (N/m)")
    a2.set_yscale("log")
    a2.set_title("(b) stiffness vs length (000 Fig 12)")
    a2.legend(fontsize=7)
    return [_save(fig, d, stem + "-fig12.png")]


@plotter("hysteresis")
def _hyst(series: dict, d: Path, stem: str) -> list[str]:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for key, c, lab in _SAM_STYLES:
        s = series[key]
        f = np.asarray(s["load_n"], float)
        dx = np.asarray(s["dx_m"], float) * 1000
        up = np.asarray(s["up"], bool)
        n_up = int(up.sum())
        ax.plot(f[:n_up], dx[:n_up], "o-", color=c, label=f"{lab} loading (k_r = {s['k']:.2f} N/m)")
        ax.plot(f[n_up - 1:], dx[n_up - 1:], "s--", color=c, mfc="none", label=f"{lab} unloading")
    ax.set_xlabel("end load F_cp (N)")
    ax.set_ylabel("tip deflection ΔX (mm)")
    ax.set_title("Loading / unloading at 0.75 m (000 Fig 13)")
    ax.legend(fontsize=7)
    return [_save(fig, d, stem + "-fig13.png")]


@plotter("friction")
def _friction(series: dict, d: Path, stem: str) -> list[str]:
    plt = _plt()
    a = np.asarray(series["alpha_deg"], float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    a1.plot(a, np.asarray(series["mu"], float), "o-", label="μ (eq 47, loading)")
    a1.plot(a, np.asarray(series["mu_unloading"], float), "s", mfc="none", label="μ (unloading)")
    if series.get("mu_truth"):
        a1.plot(a, np.asarray(series["mu_truth"], float), "k--", label="plant truth")
    a1.set_xlabel("cable angle α (deg)")
    a1.set_ylabel("friction coefficient μ")
    a1.legend(fontsize=8)
    a2.plot(a, np.asarray(series["f_n"], float), "o-")
    a2.set_xlabel("cable angle α (deg)")
    a2.set_ylabel("friction force f (N)")
    fig.suptitle("Friction coefficient and force vs angle (002 Fig 11)")
    return [_save(fig, d, stem + "-fig11.png")]


@plotter("notched-shape")
def _notched(series: dict, d: Path, stem: str) -> list[str]:
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8.0, 4.6), gridspec_kw={"width_ratios": [0.7, 1.3]})
    for i, fr in enumerate(series["forces"]):
        c = f"C{i}"
        m = np.asarray(fr["measured"], float) * 1000
        st = np.asarray(fr["static"], float) * 1000
        pc = np.asarray(fr["pcc"], float) * 1000
        a1.plot(st[:, 0], st[:, 1], "-", color=c, label=f"static model {fr['force_n']:.2f} N")
        a1.plot(pc[:, 0], pc[:, 1], ":", color=c)
        a1.plot(m[:, 0], m[:, 1], "o", color=c, mfc="none", ms=4)
        a2.plot(np.arange(len(fr["errors_static_mm"])), fr["errors_static_mm"], "o-", color=c,
                label=f"{fr['force_n']:.2f} N")
    a1.set_aspect("equal")
    a1.set_xlabel("lateral (mm)")
    a1.set_ylabel("axial (mm)")
    a1.set_title("(A) shapes: — static model, ··· PCC, o measured", fontsize=8)
    a1.legend(fontsize=6, loc="lower right", frameon=False)
    a2.set_xlabel("feature point (base → tip)")
    a2.set_ylabel("error vs static model (mm)")
    a2.set_title("(B) feature-point errors", fontsize=9)
    a2.legend(fontsize=7)
    fig.suptitle("Notched robot under drive forces (002 Fig 13)")
    return [_save(fig, d, stem + "-fig13.png")]


@plotter("cylinder-stiffness")
def _cyl(series: dict, d: Path, stem: str) -> list[str]:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for key, m in (("loading", "o"), ("unloading", "s")):
        s = series[key]
        ax.plot(np.asarray(s["x_mm"]) * 1000, s["f_n"], m, mfc="none" if key == "unloading" else None,
                label=key)
    fl = series["fit_loading"]
    x = np.asarray(series["loading"]["x_mm"]) * 1000
    if len(x) and np.isfinite(fl["slope"]):
        ax.plot(x, fl["slope"] * x + fl["intercept"], "-",
                label=f"fit K = {fl['slope']:.3g} N/µm (model {series['k_model']:.3g})")
    ax.set_xlabel("drive position (µm)")
    ax.set_ylabel("force (N)")
    ax.set_title(f"Cylinder load–deflection, backlash {series['backlash_um']:.1f} µm (004)")
    ax.legend(fontsize=8)
    return [_save(fig, d, stem + ".png")]
