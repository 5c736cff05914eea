"""Measurements with units and limits, and the scores file of a run.

After OpenHTF's measurements: every figure an experiment reports is
declared with its unit and, where the paper gives a bar to clear, a limit with
a marginal band. A value inside the limit passes, inside the marginal band it
is "marginal", outside it fails; a measurement without a limit is
informational ("info") and does not affect the verdict. A NaN value with a
limit fails.

Every limited measurement also declares its *basis*, what it is compared with (`BASES`):

* ``"model"``  — a prediction of the papers' models (or a self-consistency of the model's equations);
* ``"paper"``  — a number the paper published;
* ``"truth"``  — the simulated plant's own truth (simulation only: it does not exist on hardware, so
  it never enters the experiment's verdict; it is reported as the bench's own check);
* ``"sanity"`` — a physical sanity check (a sign, a range, a fit quality);
* ``"calibration"`` — a calibration target of the simulated plant (its tuned readings were chosen to
  give a published number: the check says the plant still gives it; simulation only, never
  evidence and never in the verdict).

A measurement may also carry the paper's published value (`paper`, with its own half-width
`paper_half_width`, e.g. the print rounding) and the reading under which it is compared
(`reading`: which of the paper's ambiguous definitions, which metric, which protocol). Its *paper
agreement* is not a verdict (unless a separate limit with basis "paper" makes one):

* ``"agrees"`` / ``"differs"`` — the run's interval, value ± `COVERAGE_K` × the combined standard
  uncertainty √(u_run² + u_plant²) (`u_run`: this run's, from sensor noise and seeds; `u_plant`:
  the simulated plant's, from its tuned readings), overlaps the paper's interval (paper ±
  `paper_half_width`) or not — no fixed percentage band;
* ``"by construction"`` — the paper's number is a calibration target or an input of the
  simulated plant (`by_construction` says which): never evidence;
* ``"paper inconsistent"`` — only for a genuine internal contradiction of the paper
  (docs/paper-consistency.md, `paper_note` says which);
* ``"no uncertainty"`` — a compared number without an uncertainty is not a comparison.

`Scores.to_json()` writes exactly the `NAME.scores.json` contract::

    {"experiment", "generated_at", "verdict",
     "measurements": [{"name", "value", "unit", "limit", "verdict", "basis", "paper",
                       "paper_agreement", "uncertainty", "reading", ...}, ...],
     "fits": {...}, "truth": {...}}

``verdict`` combines the measurements whose basis is not "truth".
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from common.jsonsafe import json_safe

VERDICTS = ("pass", "marginal", "fail")
#: what a limited measurement is compared with (see the module docstring)
BASES = ("model", "paper", "truth", "sanity", "calibration")
#: bases that never enter an experiment's verdict (simulation only: they do not exist on hardware)
SIM_ONLY_BASES = ("truth", "calibration")
#: coverage factor of the intervals the paper agreement compares (≈ 95 % for a normal error)
COVERAGE_K = 2.0
#: the paper agreements that are comparisons (evidence), and those that are not
AGREEMENTS = ("agrees", "differs", "by construction", "paper inconsistent", "no uncertainty")


@dataclass(frozen=True)
class Limit:
    """Pass band [lo, hi]; marginal band [marginal_lo, marginal_hi] around it (None: open)."""

    lo: float | None = None
    hi: float | None = None
    marginal_lo: float | None = None
    marginal_hi: float | None = None

    def __post_init__(self) -> None:
        for k in ("lo", "hi", "marginal_lo", "marginal_hi"):
            v = getattr(self, k)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v)):
                raise ValueError(f"Limit: {k} must be a number or None, got {v!r}")
        lo, hi, mlo, mhi = self.lo, self.hi, self.marginal_lo, self.marginal_hi
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(f"Limit: lo {lo:g} > hi {hi:g}: an empty pass band")
        if mlo is not None and (lo is None or mlo > lo):
            raise ValueError(f"Limit: marginal_lo {mlo:g} must lie below the pass band's lo "
                             f"({'open' if lo is None else f'{lo:g}'}): the marginal band surrounds "
                             "the pass band")
        if mhi is not None and (hi is None or mhi < hi):
            raise ValueError(f"Limit: marginal_hi {mhi:g} must lie above the pass band's hi "
                             f"({'open' if hi is None else f'{hi:g}'}): the marginal band surrounds "
                             "the pass band")

    @classmethod
    def at_most(cls, hi: float, marginal: float | None = None) -> Limit:
        return cls(hi=hi, marginal_hi=marginal)

    @classmethod
    def at_least(cls, lo: float, marginal: float | None = None) -> Limit:
        return cls(lo=lo, marginal_lo=marginal)

    @classmethod
    def within(cls, target: float, tol: float, marginal_tol: float | None = None) -> Limit:
        """|value − target| ≤ tol passes (≤ marginal_tol is marginal)."""
        m = marginal_tol
        return cls(lo=_r(target - tol), hi=_r(target + tol),
                   marginal_lo=None if m is None else _r(target - m),
                   marginal_hi=None if m is None else _r(target + m))

    def verdict(self, value: float) -> str:
        if value is None or not math.isfinite(value):
            return "fail"
        if (self.lo is None or value >= self.lo) and (self.hi is None or value <= self.hi):
            return "pass"
        mlo = self.marginal_lo if self.marginal_lo is not None else self.lo
        mhi = self.marginal_hi if self.marginal_hi is not None else self.hi
        if (mlo is None or value >= mlo) and (mhi is None or value <= mhi):
            return "marginal"
        return "fail"

    def text(self, unit: str = "") -> str:
        u = f" {unit}" if unit else ""
        parts = []
        if self.lo is not None and self.hi is not None:
            parts.append(f"{_g(self.lo)}…{_g(self.hi)}{u}")
        elif self.hi is not None:
            parts.append(f"≤ {_g(self.hi)}{u}")
        elif self.lo is not None:
            parts.append(f"≥ {_g(self.lo)}{u}")
        marg = []
        if self.marginal_lo is not None:
            marg.append(f"≥ {_g(self.marginal_lo)}")
        if self.marginal_hi is not None:
            marg.append(f"≤ {_g(self.marginal_hi)}")
        if marg:
            parts.append(f"(marginal {' and '.join(marg)}{u})")
        return " ".join(parts)

    def as_dict(self, unit: str = "") -> dict:
        return {"lo": self.lo, "hi": self.hi, "marginal_lo": self.marginal_lo,
                "marginal_hi": self.marginal_hi, "text": self.text(unit)}


def _r(x: float) -> float:
    return float(f"{x:.12g}")


def _g(x: float) -> str:
    return f"{x:.4g}"


@dataclass(frozen=True)
class Measurement:
    name: str
    value: float
    unit: str
    limit: Limit | None = None
    doc: str = ""
    paper: float | None = None  # the published number, for "paper vs this run"
    basis: str | None = None  # what the limit compares with: one of BASES (None: no limit)
    paper_note: str = ""  # a misprint the comparison works around, or why the paper contradicts itself
    paper_consistent: bool = True  # False: a genuine internal contradiction of the paper
    u_run: float | None = None  # standard uncertainty (1σ) of this run: sensor noise, seeds
    u_plant: float | None = None  # simulated bench: the plant's, from its tuned readings (1σ)
    u_note: str = ""  # where the uncertainties come from
    reading: str = ""  # the reading / metric / protocol under which `paper` is compared
    paper_half_width: float = 0.0  # the published number's own half-width (print rounding)
    paper_where: str = ""  # where the paper prints it ("000 Table 3")
    by_construction: str = ""  # why the paper's number is a calibration target / plant input here

    def __post_init__(self) -> None:
        if self.basis is not None and self.basis not in BASES:
            raise ValueError(f"measurement {self.name!r}: basis {self.basis!r} is not one of "
                             f"{', '.join(BASES)}")
        for k in ("u_run", "u_plant"):
            v = getattr(self, k)
            if v is not None and not (isinstance(v, int | float) and not isinstance(v, bool) and v >= 0):
                raise ValueError(f"measurement {self.name!r}: {k} must be a number >= 0 or None, got {v!r}")
        if not self.paper_half_width >= 0:
            raise ValueError(f"measurement {self.name!r}: paper_half_width must be >= 0")

    @property
    def verdict(self) -> str:
        return "info" if self.limit is None else self.limit.verdict(self.value)

    @property
    def u_combined(self) -> float | None:
        """√(u_run² + u_plant²); None when the run has no uncertainty (NaN ones count as missing)."""
        return combined_uncertainty(self.u_run, self.u_plant)

    @property
    def paper_agreement(self) -> str | None:
        """One of `AGREEMENTS` (see the module docstring), or None without a published number."""
        return paper_agreement(self.value, self.paper, u=self.u_combined, half_width=self.paper_half_width,
                               consistent=self.paper_consistent, by_construction=self.by_construction)

    def interval(self) -> tuple[float, float] | None:
        """value ± COVERAGE_K·u_combined (None without an uncertainty)."""
        u = self.u_combined
        if u is None or not math.isfinite(self.value):
            return None
        return self.value - COVERAGE_K * u, self.value + COVERAGE_K * u

    def uncertainty_dict(self) -> dict | None:
        if self.u_run is None and self.u_plant is None:
            return None
        iv = self.interval()
        return {"run": _json_float(self.u_run), "plant": _json_float(self.u_plant),
                "combined": _json_float(self.u_combined), "k": COVERAGE_K,
                "interval": None if iv is None else [_json_float(iv[0]), _json_float(iv[1])],
                "note": self.u_note or None}

    def as_dict(self) -> dict:
        d = {
            "name": self.name,
            "value": _json_float(self.value),
            "unit": self.unit,
            "limit": None if self.limit is None else self.limit.as_dict(self.unit),
            "verdict": self.verdict,
            "basis": self.basis,
            "paper": _json_float(self.paper),
            "paper_agreement": self.paper_agreement,
            "paper_note": self.paper_note or None,
            "doc": self.doc,
        }
        unc = self.uncertainty_dict()
        if unc is not None:
            d["uncertainty"] = unc
        if self.paper is not None:
            d.update(paper_half_width=self.paper_half_width, paper_where=self.paper_where or None,
                     reading=self.reading or None)
        if self.by_construction:
            d["by_construction"] = self.by_construction
        if not self.paper_consistent:
            d["paper_consistent"] = False
        return d


def combined_uncertainty(u_run: float | None, u_plant: float | None) -> float | None:
    """√(u_run² + u_plant²) of the given parts; None when neither is a finite number."""
    parts = [u for u in (u_run, u_plant) if u is not None and math.isfinite(u)]
    return math.sqrt(sum(u * u for u in parts)) if parts else None


def paper_agreement(value: float | None, paper: float | None, *, u: float | None = None,
                    half_width: float = 0.0, consistent: bool = True,
                    by_construction: str = "") -> str | None:
    """The agreement of a run's `value` (combined standard uncertainty `u`) with a published `paper`
    number (± `half_width`): "paper inconsistent" for a genuine contradiction of the paper, "by
    construction" when the paper's number is a calibration target or an input here, "no uncertainty"
    without `u`, else "agrees" when value ± COVERAGE_K·u overlaps paper ± half_width, "differs" when
    not; None without a published number."""
    if paper is None:
        return None
    if not consistent:
        return "paper inconsistent"
    if by_construction:
        return "by construction"
    if value is None or not math.isfinite(value):
        return "differs"
    if u is None or not math.isfinite(u):
        return "no uncertainty"
    return "agrees" if abs(value - paper) <= COVERAGE_K * u + half_width else "differs"


def paper_diff_pct(value: float | None, paper: float | None) -> float | None:
    """(value − paper) / |paper| in %, None when either is missing or the paper's number is 0."""
    if value is None or paper is None or not paper or not math.isfinite(value):
        return None
    return (value - paper) / abs(paper) * 100.0


def _opt_float(v: Any) -> float | None:
    return None if v is None else float(v)


def _json_float(v: Any) -> float | None:
    """A measurement's number as scores.json holds it: a float, null when absent or not finite."""
    return None if v is None else json_safe(float(v))


def combine(verdicts) -> str:
    """Worst of pass < marginal < fail; "info" ignored; nothing limited → "pass"."""
    worst = 0
    for v in verdicts:
        if v in VERDICTS:
            worst = max(worst, VERDICTS.index(v))
    return VERDICTS[worst]


@dataclass
class Scores:
    """The scored outcome of one run (or a replay of its log)."""

    experiment: str
    measurements: list[Measurement] = field(default_factory=list)
    fits: dict[str, Any] = field(default_factory=dict)
    truth: dict[str, Any] = field(default_factory=dict)
    series: dict[str, Any] = field(default_factory=dict)  # data behind the plots (not in scores.json)
    #: scored from part of the recorded data (a recovered log that lost chunks): what was lost. Such
    #: scores are never a plain pass (the verdict is at best marginal)
    partial: str | None = None

    def add(self, name: str, value: float, unit: str, limit: Limit | None = None, *,
            doc: str = "", paper: float | None = None, basis: str | None = None,
            paper_consistent: bool | None = None, paper_note: str = "", u_run: float | None = None,
            u_plant: float | None = None, u_note: str = "", reading: str = "",
            paper_half_width: float = 0.0, paper_where: str = "", by_construction: str = "") -> Measurement:
        """Declare a measurement; a limit needs its `basis` (one of BASES). ``paper_consistent=False``
        marks the paper's number as contradicting the paper's own data (docs/paper-consistency.md;
        `paper_note` says why — a note alone is a misprint note, not an inconsistency). `u_run`,
        `u_plant`: standard uncertainties (see the module docstring); `reading`: under which reading
        the paper's number is compared; `by_construction`: why that comparison is no evidence."""
        if any(m.name == name for m in self.measurements):
            raise ValueError(f"measurement {name!r} declared twice")
        if basis is not None and limit is None:
            raise ValueError(f"measurement {name!r}: a basis without a limit compares with nothing")
        m = Measurement(name, float(value), unit, limit, doc, paper, basis, paper_note,
                        True if paper_consistent is None else bool(paper_consistent),
                        _opt_float(u_run), _opt_float(u_plant), u_note, reading, float(paper_half_width),
                        paper_where, by_construction)
        self.measurements.append(m)
        return m

    def replace(self, name: str, **changes: Any) -> Measurement:
        """Change fields of the measurement `name` (e.g. attach a published number or an uncertainty
        after the analysis); returns the new measurement."""
        import dataclasses

        for i, m in enumerate(self.measurements):
            if m.name == name:
                self.measurements[i] = dataclasses.replace(m, **changes)
                return self.measurements[i]
        raise KeyError(name)

    def get(self, name: str) -> Measurement:
        for m in self.measurements:
            if m.name == name:
                return m
        raise KeyError(name)

    @property
    def verdict(self) -> str:
        """The experiment's verdict: every limited measurement except the simulation-only checks
        (plant truth, calibration targets); partial data (`partial`) make a pass marginal."""
        v = combine(m.verdict for m in self.measurements if m.basis not in SIM_ONLY_BASES)
        return "marginal" if self.partial and v == "pass" else v

    def verdict_of(self, basis: str) -> str | None:
        """The combined verdict of the measurements compared with `basis` (None: there are none)."""
        vs = [m.verdict for m in self.measurements if m.basis == basis and m.limit is not None]
        return combine(vs) if vs else None

    def as_dict(self, generated_at: str | None = None) -> dict:
        return {
            "experiment": self.experiment,
            "generated_at": generated_at or now_iso(),
            "verdict": self.verdict,
            "measurements": [m.as_dict() for m in self.measurements],
            "fits": json_safe(self.fits),
            "truth": json_safe(self.truth),
            **({"partial": self.partial} if self.partial else {}),
        }

    def to_json(self, generated_at: str | None = None) -> str:
        return json.dumps(self.as_dict(generated_at), indent=2, allow_nan=False, ensure_ascii=False) + "\n"

    def write(self, out_dir: str | Path, generated_at: str | None = None, stem: str | None = None) -> Path:
        """Write STEM.scores.json (and the plot data STEM.series.json); STEM = the experiment."""
        stem = stem or self.experiment
        path = Path(out_dir) / f"{stem}.scores.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        from common.files import write_text_atomic  # a reader never sees half a scores file

        series_path = Path(out_dir) / f"{stem}.series.json"
        write_text_atomic(series_path, json.dumps(json_safe(self.series), allow_nan=False) + "\n")
        write_text_atomic(path, self.to_json(generated_at))
        return path


def now_iso() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


