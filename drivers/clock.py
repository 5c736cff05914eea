"""The bench clock: one time source for every device, timestamp and log.

* `WallClock`    — real hardware: wall time (seconds since the epoch).
* `VirtualClock` — the simulated bench: virtual time that only moves when the
  engine sleeps; callbacks scheduled with `call_at`/`call_every` run in time
  order (ties in scheduling order), so the same seed gives the same run.
* `LogClock`     — replay: time is set from the log being replayed.

Every clock exposes `now()` (float seconds), `sleep(duration_s)` and `advances`, how its time
passes ("wall" | "virtual" | "log"): a backend picks its scheduling from it
(`drivers.backend.Scheduling.for_clock`), nobody tests a clock's type.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Callable

#: Virtual time starts here (2026-01-01T00:00:00Z), so simulated logs carry
#: plausible, deterministic epoch timestamps.
VIRTUAL_EPOCH_S = 1_767_225_600.0


class Clock:
    """Interface of every bench clock."""

    virtual = False
    #: how time passes: "wall" (by itself), "virtual" (only when advanced), "log" (set from a log)
    advances = "wall"

    def now(self) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def now_ns(self) -> int:
        return int(round(self.now() * 1e9))

    def sleep(self, duration_s: float) -> None:  # pragma: no cover - interface
        raise NotImplementedError


class WallClock(Clock):
    """Wall time for the real bench."""

    def now(self) -> float:
        return time.time()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s)


class VirtualClock(Clock):
    """Deterministic discrete-event clock for the simulated bench.

    `sleep(d)` advances time to `now + d`, running every callback scheduled
    before then, in time order. A callback may schedule further callbacks.
    """

    virtual = True
    advances = "virtual"

    def __init__(self, start_s: float = VIRTUAL_EPOCH_S):
        self._t = float(start_s)
        self._queue: list[tuple[float, int, Callable[[], object]]] = []
        self._seq = itertools.count()

    def now(self) -> float:
        return self._t

    def call_at(self, t_s: float, fn: Callable[[], object]) -> None:
        """Run `fn()` when virtual time reaches `t_s` (immediately-next if in the past)."""
        heapq.heappush(self._queue, (max(float(t_s), self._t), next(self._seq), fn))

    def call_every(
        self, period_s: float, fn: Callable[[], object], *, phase_s: float = 0.0
    ) -> Callable[[], None]:
        """Run `fn()` every `period_s`; returns a function that cancels it."""
        if not period_s > 0:
            raise ValueError(f"call_every: period_s must be > 0, got {period_s}")
        state = {"active": True, "n": 0}
        t0 = self._t + phase_s

        def tick() -> None:
            if not state["active"]:
                return
            fn()
            state["n"] += 1
            # schedule from t0 to avoid accumulating float error
            self.call_at(t0 + state["n"] * period_s, tick)

        self.call_at(t0, tick)

        def cancel() -> None:
            state["active"] = False

        return cancel

    def next_due(self) -> float | None:
        """Time of the next scheduled callback (None: nothing scheduled)."""
        return self._queue[0][0] if self._queue else None

    def advance_to(self, t_s: float) -> None:
        """Run all callbacks due up to and including `t_s`, then set time to `t_s`."""
        while self._queue and self._queue[0][0] <= t_s:
            t, _, fn = heapq.heappop(self._queue)
            self._t = t
            fn()
        if t_s > self._t:
            self._t = float(t_s)

    def sleep(self, duration_s: float) -> None:
        self.advance_to(self._t + max(0.0, float(duration_s)))


class LogClock(Clock):
    """Time of a log being replayed: set by the replayer, never goes backwards."""

    advances = "log"

    def __init__(self, start_s: float = 0.0):
        self._t = float(start_s)

    def now(self) -> float:
        return self._t

    def set(self, t_s: float) -> None:
        if t_s > self._t:
            self._t = float(t_s)

    def sleep(self, duration_s: float) -> None:
        self._t += max(0.0, float(duration_s))
