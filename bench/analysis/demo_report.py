"""The demo's report.md, built from the files of its output directory alone.

`bench demo` writes ``DIR/demo.json`` (`write_demo_info`: per experiment the
run info — wall and virtual time, error — and, when the calibration ran, the
re-score of every log) next to the ``NAME.scores.json``, ``fits.json``,
``fitted-params.toml`` and ``fitted/NAME.scores.json`` it already writes.
`write_demo_report(DIR)` rebuilds the report from those files: the demo
parameters and fits-vs-truth preamble (`demo_params_text`, `fits_text` below) and the
"nominal params" vs "fitted params" summary (bench/analysis/calibrate.py). Both
`bench demo` and `bench report DIR` call it, so the two write the same
report.md; nothing is re-run.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from common.errors import BenchError, ConfigError
from common.files import write_text_atomic

DEMO_FILE = "demo.json"
FITS_FILE = "fits.json"
PARAMS_FILE = "fitted-params.toml"
FORMAT = 1
TITLE = "continuum-bench demo report"

_HOW = "re-run `bench demo --out DIR` to write it again"


def is_demo_dir(d: str | Path) -> bool:
    """True if `d` holds any file only `bench demo` writes."""
    d = Path(d)
    return any((d / f).exists() for f in (DEMO_FILE, FITS_FILE, PARAMS_FILE))


def write_demo_info(out_dir: str | Path, results: list[dict], loop: dict | None, *, seed: int | None = None,
                    calibration_error: str | None = None, sim_preset: str | None = None) -> Path:
    """Write DIR/demo.json: `run_campaign`'s results (without the scores, which are in
    NAME.scores.json) and `close_loop`'s re-scores (without their scores: fitted/NAME.scores.json);
    `loop` None = the calibration did not run."""
    out_dir = Path(out_dir)
    runs = []
    for r in results:
        e = {"name": r["name"], "wall_s": float(r["wall_s"])}
        if r.get("virtual_s") is not None:
            e["virtual_s"] = float(r["virtual_s"])
        if "error" in r:
            e["error"] = str(r["error"])
        runs.append(e)
    cal = None
    if loop is not None:
        rescored = []
        for r in loop["results"]:
            e = {"log": Path(r["log"]).name}
            if "scores" in r:
                p = Path(r["path"])
                e.update(name=r["name"], scores=p.relative_to(out_dir).as_posix()
                         if p.is_relative_to(out_dir) else str(p))
            else:
                e["error"] = str(r.get("error", "not re-scored"))
            rescored.append(e)
        cal = {"params": Path(loop["path"]).name, "rescored": rescored}
    info = {"format": FORMAT, "seed": seed, "runs": runs, "calibration": cal,
            "calibration_error": calibration_error}
    if sim_preset is not None:  # part 2 of the demo: a named plant truth (drivers/sim/presets.py)
        info["sim_preset"] = sim_preset
    path = out_dir / DEMO_FILE
    return write_text_atomic(path, json.dumps(info, indent=2, allow_nan=False) + "\n")


@dataclass
class DemoParts:
    """What the demo report is built from, as read back from DIR."""

    dir: Path
    results: list[dict]  # as run_campaign's: name, wall_s, virtual_s, scores | error
    fits: list[dict]  # fits.json
    loop: dict | None  # as close_loop's: fitted, path, results; None = not calibrated

    @property
    def ok(self) -> list[dict]:
        return [r for r in self.results if "scores" in r]

    def preamble(self) -> str:
        return demo_params_text(self.results) + "\n\n" + fits_text(self.fits)

    def summary(self, *, links: bool = False) -> str:
        """The nominal-vs-fitted verdicts (with the explanation); "" when the calibration did not run."""
        from bench.analysis.calibrate import RULE, summary_text

        if self.loop is None:
            return ""
        text = summary_text(self.ok, self.loop, links=links)
        if not links:
            return text
        cal = (f"Verdicts with the nominal parameter sets (models/params/*.toml; the live "
               f"`NAME.scores.json`) and with the set fitted from this demo's logs "
               f"(`{self.loop['path'].name}`, rule: {RULE}; the re-scores are `fitted/NAME.scores.json`).")
        return cal + "\n\n" + text


def _json(path: Path, what: str):
    if not path.exists():
        raise ConfigError(f"{path}: missing ({what}); {_HOW}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not readable JSON ({exc}); {_HOW}") from exc


def _num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _scores(path: Path, what: str) -> dict:
    from bench.analysis.report import check_scores

    return check_scores(_json(path, what), path)


def load_demo(d: str | Path) -> DemoParts:
    """Read a demo output directory back; ConfigError naming the file when a piece is missing or
    corrupt."""
    from bench import experiments
    from bench.analysis.calibrate import fitted_param_set, override_of
    from bench.analysis.replaying import load_override

    d = Path(d)
    info_path = d / DEMO_FILE
    if not info_path.exists():
        raise ConfigError(f"{info_path}: missing, but {d} has files of a `bench demo` run "
                          f"({FITS_FILE}/{PARAMS_FILE}); a demo older than demo.json, or a partial copy: "
                          f"{_HOW}")
    info = _json(info_path, "the demo's run info")
    bad = f"{info_path}: not a bench demo run info file"
    if not isinstance(info, dict) or info.get("format") != FORMAT or not isinstance(info.get("runs"), list):
        raise ConfigError(f"{bad} (expected format {FORMAT} with a 'runs' list); {_HOW}")
    results = []
    for i, r in enumerate(info["runs"]):
        if not (isinstance(r, dict) and isinstance(r.get("name"), str) and _num(r.get("wall_s"))
                and (r.get("virtual_s") is None or _num(r["virtual_s"]))):
            raise ConfigError(f"{bad}: runs[{i}] needs a 'name' and a numeric 'wall_s'; {_HOW}")
        if r["name"] not in experiments.names():
            raise ConfigError(f"{bad}: runs[{i}] names an unknown experiment {r['name']!r}; {_HOW}")
        e = dict(r)
        if "error" not in r:
            e["scores"] = _scores(d / f"{r['name']}.scores.json",
                                  f"the scores of {r['name']}, run by the demo")
        results.append(e)
    fits = _json(d / FITS_FILE, "the demo's fits")
    if not isinstance(fits, list) or not all(isinstance(f, dict) and isinstance(f.get("experiment"), str)
                                             for f in fits):
        raise ConfigError(f"{d / FITS_FILE}: expected a list of fits, each with an 'experiment'; {_HOW}")
    cal = info.get("calibration")
    loop = None
    if cal is not None:
        if not (isinstance(cal, dict) and isinstance(cal.get("params"), str)
                and isinstance(cal.get("rescored"), list)):
            raise ConfigError(f"{bad}: 'calibration' needs 'params' and a 'rescored' list; {_HOW}")
        try:
            fitted = fitted_param_set(fits)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(f"{d / FITS_FILE}: malformed fit ({type(exc).__name__}: {exc}); "
                              f"{_HOW}") from exc
        ppath = d / cal["params"]
        if not ppath.exists():
            raise ConfigError(f"{ppath}: missing (the demo's fitted parameter set); {_HOW}")
        try:
            on_disk = load_override(ppath)
        except ConfigError as exc:
            raise ConfigError(f"{exc}; {_HOW}") from exc
        want = override_of(fitted)
        if {s: kv for s, kv in on_disk.items() if kv} != {s: kv for s, kv in want.items() if kv}:
            raise ConfigError(f"{ppath}: does not hold the set the demo builds from {FITS_FILE} "
                              f"(file {on_disk}, from the fits {want}); {_HOW}")
        rescored = []
        for i, r in enumerate(cal["rescored"]):
            if not (isinstance(r, dict) and isinstance(r.get("log"), str)):
                raise ConfigError(f"{bad}: calibration.rescored[{i}] needs a 'log'; {_HOW}")
            if "error" in r:
                rescored.append({"log": r["log"], "error": str(r["error"])})
                continue
            if not (isinstance(r.get("name"), str) and isinstance(r.get("scores"), str)):
                raise ConfigError(f"{bad}: calibration.rescored[{i}] needs 'name' and 'scores' (or 'error'); "
                                  f"{_HOW}")
            p = d / r["scores"]
            rescored.append({"log": r["log"], "name": r["name"], "path": str(p),
                             "scores": _scores(p, f"the re-score of {r['log']} with {cal['params']}")})
        loop = {"fitted": fitted, "path": ppath, "results": rescored}
    return DemoParts(dir=d, results=results, fits=fits, loop=loop)


def write_demo_report(d: str | Path) -> Path:
    """DIR/report.md of a demo run, from DIR's files (`load_demo`): the preamble and, when the
    calibration ran, the two-verdict summary; else the default summary table."""
    from bench.analysis.report import write_report

    parts = load_demo(d)
    try:
        preamble, summary = parts.preamble(), parts.summary(links=True)
    except BenchError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise ConfigError(f"{d}: the demo's files do not fit together ({type(exc).__name__}: {exc}); "
                          f"{_HOW}") from exc
    for sub in sorted(p for p in Path(d).iterdir() if p.is_dir() and (p / DEMO_FILE).exists()):
        summary += "\n\n" + _preset_part(sub)
    return write_report(d, title=TITLE, preamble=preamble, summary=summary)


def _preset_part(sub: Path) -> str:
    """The labelled part 2 of the demo summary: calibrate-then-score on a sim preset (DIR/<preset>/)."""
    from drivers.sim.presets import preset

    info = _json(sub / DEMO_FILE, "part 2's run info")
    name = info.get("sim_preset", sub.name) if isinstance(info, dict) else sub.name
    try:
        doc = preset(name).doc
    except BenchError:
        doc = "a sim preset"
    parts = load_demo(sub)
    head = (f"### Part 2 — calibrate, then score, on the sim preset `{name}`\n\n"
            f"The GCCR experiments again on a deliberately miscalibrated plant ({doc}); scored with the "
            f"nominal parameter set, then with the set fitted from these logs. Files and full report: "
            f"[{sub.name}/report.md]({sub.name}/report.md).")
    body = parts.summary() if parts.loop is not None else (
        f"The calibration did not run: {info.get('calibration_error') or 'no fits'}.")
    return head + "\n\n" + body


def demo_params_text(results: list[dict]) -> str:
    from bench import experiments  # the registry, by name (tests/test_layers.py BENCH_UPWARD)

    lines = ["### Demo parameters", "",
             "The demo runs every experiment with the shortened `[demo]` parameters of its TOML "
             "(`bench/experiments/*.toml`) so the whole campaign fits in 3 minutes; everything else "
             "is the paper's value. `bench run NAME --sim` runs the full parameter set.", "",
             "| experiment | demo overrides | virtual time (s) | wall time (s) |", "|---|---|---|---|"]
    for r in results:
        exp = experiments.get(r["name"])
        over = ", ".join(f"`{k}={json.dumps(v)}`" for k, v in exp.demo.items()) or "—"
        vt = r.get("virtual_s")
        lines.append(f"| {r['name']} | {over} | {'—' if vt is None else f'{vt:.0f}'} | {r['wall_s']:.1f} |")
    return "\n".join(lines)


def fits_text(fits: list[dict]) -> str:
    lines = ["### Fits vs plant truth (`bench fit`)", "",
             "Least-squares fits of model parameters to the demo's logs (standard errors from the "
             "covariance); the simulated plant's truth is in each log's metadata.", "",
             "| log | model | parameter | fitted | ± stderr | truth | error |",
             "|---|---|---|---|---|---|---|"]
    for f in fits:
        if "error" in f:
            lines.append(f"| {f['experiment']} | {f['model']} | — | fit failed: {f['error']} | | | |")
            continue
        for name, p in f["params"].items():
            t = p.get("truth")
            err = "—" if t is None else (f"{p['error_pct']:+.2f} %" if p.get("error_pct") is not None
                                         else f"{p['error']:+.3g}")
            lines.append(f"| {f['experiment']} | {f['model']} | {name} ({p['key']}) | {p['value']:.5g} | "
                         f"{p['stderr']:.2g} | {'—' if t is None else f'{t:.5g}'} | {err} |")
    return "\n".join(lines)
