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
* ``"sanity"`` — a physical sanity check (a sign, a range, a fit quality).

A measurement may also carry the paper's published value (`paper`) with a relative tolerance: its
*paper agreement* ("agrees" / "differs", or "paper inconsistent" when the paper's numbers contradict
each other, see docs/paper-consistency.md) is shown beside the verdict and is not itself a verdict
unless the measurement's limit has basis "paper".

`Scores.to_json()` writes exactly the `NAME.scores.json` contract::

    {"experiment", "generated_at", "verdict",
     "measurements": [{"name", "value", "unit", "limit", "verdict", "basis", "paper",
                       "paper_agreement", ...}, ...],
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
BASES = ("model", "paper", "truth", "sanity")
#: default relative tolerance of the paper agreement (|value − paper| ≤ 25 % of |paper|)
PAPER_TOLERANCE = 0.25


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
    paper_tolerance: float = PAPER_TOLERANCE  # relative, for the paper agreement
    paper_note: str = ""  # why the paper's number is inconsistent (then paper_consistent is False)
    paper_consistent: bool = True

    def __post_init__(self) -> None:
        if self.basis is not None and self.basis not in BASES:
            raise ValueError(f"measurement {self.name!r}: basis {self.basis!r} is not one of "
                             f"{', '.join(BASES)}")
        if not (self.paper_tolerance > 0):
            raise ValueError(f"measurement {self.name!r}: paper_tolerance must be > 0")

    @property
    def verdict(self) -> str:
        return "info" if self.limit is None else self.limit.verdict(self.value)

    @property
    def paper_agreement(self) -> str | None:
        """"agrees" / "differs" with the published number, "paper inconsistent", or None (no number)."""
        return paper_agreement(self.value, self.paper, self.paper_tolerance, self.paper_consistent)

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "value": _json_float(self.value),
            "unit": self.unit,
            "limit": None if self.limit is None else self.limit.as_dict(self.unit),
            "verdict": self.verdict,
            "basis": self.basis,
            "paper": _json_float(self.paper),
            "paper_agreement": self.paper_agreement,
            "paper_tolerance_pct": None if self.paper is None else self.paper_tolerance * 100.0,
            "paper_note": self.paper_note or None,
            **({} if self.paper_consistent else {"paper_consistent": False}),
            "doc": self.doc,
            **({} if self.paper_consistent else {"paper_consistent": False, "paper_note": self.paper_note}),
        }


def paper_agreement(value: float | None, paper: float | None, tolerance: float = PAPER_TOLERANCE,
                    consistent: bool = True) -> str | None:
    """"agrees" when |value − paper| ≤ tolerance·|paper|, else "differs"; "paper inconsistent" when
    the paper's number contradicts the paper's own data; None without a published number."""
    if paper is None:
        return None
    if not consistent:
        return "paper inconsistent"
    if value is None or not math.isfinite(value):
        return "differs"
    ref = abs(paper)
    tol = tolerance * ref if ref > 0 else tolerance
    return "agrees" if abs(value - paper) <= tol else "differs"


def paper_diff_pct(value: float | None, paper: float | None) -> float | None:
    """(value − paper) / |paper| in %, None when either is missing or the paper's number is 0."""
    if value is None or paper is None or not paper or not math.isfinite(value):
        return None
    return (value - paper) / abs(paper) * 100.0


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
            paper_tolerance: float = PAPER_TOLERANCE, paper_consistent: bool | None = None,
            paper_note: str = "") -> Measurement:
        """Declare a measurement; a limit needs its `basis` (one of BASES); ``paper_consistent=False``
        (or a ``paper_note`` alone) marks the paper's number as contradicting the paper's own data
        (docs/paper-consistency.md), the note says why."""
        if any(m.name == name for m in self.measurements):
            raise ValueError(f"measurement {name!r} declared twice")
        if basis is not None and limit is None:
            raise ValueError(f"measurement {name!r}: a basis without a limit compares with nothing")
        consistent = (not paper_note) if paper_consistent is None else bool(paper_consistent)
        m = Measurement(name, float(value), unit, limit, doc, paper, basis, paper_tolerance, paper_note,
                        consistent)
        self.measurements.append(m)
        return m

    def get(self, name: str) -> Measurement:
        for m in self.measurements:
            if m.name == name:
                return m
        raise KeyError(name)

    @property
    def verdict(self) -> str:
        """The experiment's verdict: every limited measurement except the plant-truth checks; partial
        data (`partial`) make a pass marginal."""
        v = combine(m.verdict for m in self.measurements if m.basis != "truth")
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


