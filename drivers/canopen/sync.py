"""The host's SYNC producer on one CANopen bus (CiA 301: COB-ID 0x080, no counter), and what runs each cycle.

``[buses.NAME] sync_period_ms`` (1 … 100 ms) starts it once the first node that needs it is up: a drive in
cyclic synchronous position, or a node whose TPDOs are sent on SYNC. Each cycle, in this order:

1. the SYNC frame, built and sent by the `canopen` package's own producer (`Network.sync.transmit`,
   through the rig's link: stamped with the bench clock and recorded like every host frame);
2. the cyclic consumers (`add`): every CSP drive sends its next target position (RPDO), which the drive
   takes at the next SYNC.

The clock drives it as it drives the rest of the rig (`drivers.backend.Scheduling`): on the simulated bench a
task of the virtual clock (exact periods, deterministic); on hardware a thread on the wall clock (absolute
deadlines, the rig lock held for the consumers; a cycle more than one period late is skipped and counted);
without threads (POLL) the rig's pump; in replay nothing (the log has the recorded SYNCs). `canopen`'s own
periodic mode (`SyncProducer.start`, python-can's `send_periodic`) is not used: it would send past the
rig's link (not recorded) and cannot run the consumers in step with the SYNC.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, cast

from drivers.backend import Scheduling
from drivers.clock import VirtualClock


class SyncProducer:
    """SYNC every `period_s` on the network of `net` (a `drivers.canopen.network.CanopenLink`)."""

    def __init__(self, net: Any, period_s: float):
        self.net = net
        self.rig = net.rig
        self.period_s = float(period_s)
        self.consumers: list[Callable[[float], None]] = []
        #: SYNCs sent; cycles skipped (hardware: more than a period late); sends or consumers that failed
        self.count = 0
        self.skipped = 0
        self.failures = 0
        #: bench time of the latest SYNC
        self.last_t: float | None = None
        self.running = False
        self._cancel: Callable[[], None] | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._next_t = 0.0

    def add(self, consumer: Callable[[float], None]) -> None:
        """`consumer(t)` after every SYNC (t: the SYNC's bench time)."""
        if consumer not in self.consumers:
            self.consumers.append(consumer)

    def start(self) -> None:
        """Start producing (idempotent; nothing in replay)."""
        if self.running:
            return
        scheduling = self.rig.scheduling
        if scheduling is Scheduling.LOG:
            return
        self.running = True
        if scheduling is Scheduling.VIRTUAL:
            self._cancel = cast(VirtualClock, self.rig.clock).call_every(self.period_s, self._virtual_cycle)
        elif scheduling is Scheduling.THREADS:
            self._thread = threading.Thread(target=self._run, name=f"rig-sync-{self.net.link.name}",
                                            daemon=True)
            self._thread.start()
        else:  # POLL: from the rig's pump
            self._next_t = self.rig.clock.now()
            self.rig.services.append(self.service)

    def stop(self) -> None:
        self.running = False
        self._stop.set()
        if self._cancel is not None:
            self._cancel()
            self._cancel = None
        th = self._thread
        if th is not None and th is not threading.current_thread():
            th.join(timeout=1.0)

    @property
    def _closed(self) -> bool:
        return self.rig.closed or self.net.link.closed

    def cycle(self) -> None:
        """One SYNC, then the consumers (each failure counted; a failing send is reported by the link)."""
        self.run_consumers(self.send_sync())

    def send_sync(self) -> float:
        """The SYNC frame; returns its bench time."""
        t = self.rig.clock.now()
        try:
            self.net.network.sync.transmit()
        except Exception:  # noqa: BLE001 - the link reported it (SafetyFault "bus"); keep the cycle
            self.failures += 1
        self.count += 1
        self.last_t = t
        return t

    def run_consumers(self, t: float) -> None:
        for consumer in self.consumers:
            try:
                consumer(t)
            except Exception:  # noqa: BLE001 - a consumer's send failure is its link's fault report
                self.failures += 1

    def _virtual_cycle(self) -> None:
        if self._closed:
            self.stop()
            return
        self.cycle()

    def service(self, now: float) -> None:
        """POLL scheduling: a cycle when one is due (catching up by at most one)."""
        if not self.running or self._closed or now < self._next_t:
            return
        late = now - self._next_t > self.period_s
        self._next_t = now + self.period_s if late else self._next_t + self.period_s
        self.cycle()

    def _run(self) -> None:
        """Hardware: absolute deadlines on the monotonic clock; the SYNC leaves before the rig lock is
        taken (the link emits its event after sending), the consumers run under it."""
        period = self.period_s
        lock = self.rig._lock
        deadline = time.monotonic()
        while not self._stop.is_set() and not self._closed:
            now = time.monotonic()
            if now < deadline:
                time.sleep(deadline - now)
                continue
            behind = int((now - deadline) / period)
            if behind:  # more than a period late: skip those cycles, keep the phase
                self.skipped += behind
                deadline += behind * period
            t = self.send_sync()
            with lock:
                if self._closed:
                    break
                self.run_consumers(t)
            deadline += period
        self.running = False
