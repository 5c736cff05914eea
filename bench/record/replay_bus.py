"""`ReplayBus`: a python-can bus that serves the frames recorded in a bench log.

Registered as the python-can interface "replay" (entry point `can.interface`), so

    bus = can.Bus(interface="replay", channel="run.mcap")            # every bus, rx frames
    bus = can.Bus(interface="replay", channel="run.mcap#can0", rate=1.0)

lets the drivers run unchanged on a log. Options:

* `bus` (or a `#name` suffix of the channel): which recorded bus(es) to serve
  (default: all); `directions` ("rx",) by default — the frames the host received;
* `rate`: None/0 = as fast as possible (the default); 1.0 = recorded pace, 2.0 = twice
  as fast; pacing uses `pacing_clock` (default `WallClock`; tests inject a
  `VirtualClock`, whose `sleep` advances virtual time: no wall sleeps);
* `start_offset_s`: skip the first seconds of the log; `loop`: start again at the end
  (timestamps keep increasing by the log's span plus one mean frame gap per pass);
* `clock`: a `drivers.clock.LogClock` set to each served frame's timestamp, so devices
  stamp log time.

Served frames carry their recorded timestamp (bit for bit), `channel` = the recorded
bus and `is_rx` = True. `send()` accepts and counts frames (the log cannot answer).
At the end of the log `recv` returns None at once (after at most `timeout`, capped at
50 ms, of pacing-clock sleep) and `finished` is True.
"""

from __future__ import annotations

from collections.abc import Iterator

import can

from bench.record.reader import LogReader, open_log
from common.errors import RecordingError
from drivers.clock import Clock, WallClock


class ReplayBus(can.BusABC):
    def __init__(self, channel, can_filters=None, *, bus: str | list[str] | None = None,
                 directions=("rx",), rate: float | None = None, start_offset_s: float = 0.0,
                 loop: bool = False, clock=None, pacing_clock: Clock | None = None,
                 log: LogReader | None = None, **kwargs):
        path = str(channel)
        if bus is None and "#" in path:
            path, bus = path.rsplit("#", 1)
        if rate is not None and rate < 0:
            raise ValueError(f"ReplayBus: rate must be >= 0 (0 or None = as fast as possible), got {rate}")
        if start_offset_s < 0:
            raise ValueError(f"ReplayBus: start_offset_s must be >= 0, got {start_offset_s}")
        self.log = log if log is not None else open_log(path)
        self._own_log = log is None
        self.buses = [bus] if isinstance(bus, str) else bus
        self.directions = tuple(directions)
        self.rate = rate or None
        self.start_offset_s = float(start_offset_s)
        self.loop = loop
        self.log_clock = clock
        self.pacer = pacing_clock or WallClock()
        self.channel_info = f"replay of {self.log.path}" + (f" bus {bus}" if bus else "")
        self.sent: list[can.Message] = []
        self.sent_count = 0
        self.served = 0
        self.finished = False
        self.passes = 0
        known = {t.strip("/").split("/")[1] for t in self.log.topics if t.startswith("/can/")}
        if self.buses is not None and not set(self.buses) <= known:
            missing = sorted(set(self.buses) - known)
            raise RecordingError(f"{self.log.path}: no recorded CAN bus {', '.join(missing)} "
                                 f"(recorded: {', '.join(sorted(known)) or 'none'})")
        self._first_t: float | None = None
        self._span = 0.0
        self._offset = 0.0  # added to timestamps in loop passes
        self._it = self._frames()
        self._next: can.Message | None = None
        self._t0_log: float | None = None
        self._t0_pace: float = 0.0
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    def _pass(self) -> Iterator[can.Message]:
        it = self.log.can_frames(self.buses, self.directions)
        first = None
        last = None
        n = 0
        for m in it:
            if first is None:
                first = m.timestamp
            if m.timestamp < first + self.start_offset_s:
                continue
            last = m.timestamp
            n += 1
            yield m
        if first is not None and last is not None and n:
            self._first_t = first if self._first_t is None else self._first_t
            gap = (last - first) / max(n - 1, 1)
            self._span = (last - first - self.start_offset_s) + gap

    def _frames(self) -> Iterator[can.Message]:
        while True:
            n = 0
            for m in self._pass():
                n += 1
                if self._offset:
                    m.timestamp += self._offset
                yield m
            self.passes += 1
            if not (self.loop and n):
                return
            self._offset += self._span

    def _peek(self) -> can.Message | None:
        if self._next is None:
            self._next = next(self._it, None)
        return self._next

    def recv(self, timeout: float | None = None) -> can.Message | None:
        while True:
            msg = self._peek()
            if msg is None:
                self.finished = True
                if timeout and not getattr(self.pacer, "virtual", False):
                    self.pacer.sleep(min(timeout, 0.05))
                return None
            if self.rate is not None:
                if self._t0_log is None:
                    self._t0_log, self._t0_pace = msg.timestamp, self.pacer.now()
                due = self._t0_pace + (msg.timestamp - float(self._t0_log)) / self.rate
                delay = due - self.pacer.now()
                if delay > 0:
                    if timeout is not None and delay > timeout:
                        if timeout > 0:
                            self.pacer.sleep(timeout)
                        return None
                    self.pacer.sleep(delay)
            self._next = None
            if not self._matches_filters(msg):
                continue
            self.served += 1
            if self.log_clock is not None:
                self.log_clock.set(msg.timestamp)
            return msg

    def _recv_internal(self, timeout):  # pragma: no cover - recv is overridden
        return self.recv(timeout), True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent_count += 1
        if len(self.sent) < 10_000:
            self.sent.append(msg)

    def shutdown(self) -> None:
        if self._own_log:
            self.log.close()
        super().shutdown()

    @staticmethod
    def _detect_available_configs():
        return []
