"""Progress on stderr: tqdm bars on a terminal, plain lines otherwise (logs, CI, pipes).

`progress_bar(total=, desc=, unit=)` returns a tqdm bar when stderr is a terminal; when it is
not, a `PlainProgress` that prints ``bench: DESC: 120/850 step (14 %)`` at every further
tenth of the total (or every `PLAIN_PERIOD_S` of wall time without a known total) and a last
line at `close()`. ``plain=False`` (inner bars of a step): nothing without a terminal.
`RunProgress` is the run's bar over its plan, a subscriber of the run's event stream.
"""

from __future__ import annotations

import sys
import time
from typing import Any

#: without a known total, a plain line at most this often (wall s)
PLAIN_PERIOD_S = 10.0


class PlainProgress:
    """The tqdm subset the bench uses (update, n, total, refresh, set_postfix_str, close), as lines."""

    def __init__(self, total: float | None, desc: str | None, unit: str, file=None):
        self.total = total
        self.desc = desc or ""
        self.unit = unit
        self.n: float = 0
        self.postfix = ""
        self._file = file or sys.stderr
        self._next_fraction = 0.1
        self._next_wall = time.monotonic() + PLAIN_PERIOD_S
        self._closed = False

    def _line(self) -> None:
        pct = f" ({100.0 * self.n / self.total:.0f} %)" if self.total else ""
        total = f"/{self.total:g}" if self.total else ""
        post = f" {self.postfix}" if self.postfix else ""
        print(f"bench: {self.desc}: {self.n:g}{total} {self.unit}{pct}{post}", file=self._file, flush=True)

    def update(self, n: float = 1) -> None:
        self.n += n
        self.refresh()

    def refresh(self) -> None:
        if self.total:
            if self.n / self.total >= self._next_fraction - 1e-12 and self.n < self.total:
                self._line()
                while self._next_fraction <= self.n / self.total + 1e-12:
                    self._next_fraction += 0.1
        elif time.monotonic() >= self._next_wall:
            self._line()
            self._next_wall = time.monotonic() + PLAIN_PERIOD_S

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = s

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._line()


def progress_bar(*, total: float | None = None, desc: str | None = None, unit: str = "it",
                 disable: bool = False, leave: bool = True, plain: bool = True) -> Any:
    """A tqdm bar on a terminal, else plain lines (`plain`) or nothing."""
    from tqdm import tqdm

    if disable:
        return tqdm(total=total, disable=True)
    if sys.stderr.isatty():
        return tqdm(total=total, desc=desc, unit=unit, leave=leave, file=sys.stderr, dynamic_ncols=True)
    if plain:
        return PlainProgress(total, desc, unit)
    return tqdm(total=total, disable=True)


class RunProgress:
    """The bar over a run's plan, as a subscriber of the run's bus (`common.events`): it opens on
    the engine's ``run_start`` event (total: the planned steps), counts ``step`` events, ends at
    the steps done on ``run_end``, and closes on the run's end (however it ended)."""

    def __init__(self) -> None:
        self.bar: Any = None

    def __call__(self, ev: Any) -> None:
        if ev.kind != "message" or ev.topic != "/events":
            return
        kind = ev.payload.get("kind")
        if kind == "run_start":
            self.close()
            self.bar = progress_bar(total=ev.payload.get("planned_steps"),
                                    desc=ev.payload.get("experiment"), unit="step")
        elif self.bar is None:
            return
        elif kind == "step":
            self.bar.update(1)
        elif kind == "run_end":
            self.bar.total = ev.payload.get("steps")  # a data-dependent plan may take fewer steps
            self.bar.refresh()
            self.close()
        elif kind in ("run_aborted", "run_faulted"):
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
