"""The host's own HEARTBEAT: what the devices' watchdogs supervise (the other direction of
`drivers/safety.py`, which supervises the devices' heartbeats).

The Rig sends HEARTBEAT (0x700 + ``[bench] host_node``, default 127 → 0x77F) with
``hb_state`` OPERATIONAL and ``hb_counter`` +1 mod 256 on every bus at
``[safety] host_heartbeat_hz`` (default 10 Hz; 0 = off), encoded with cantools through
the rig's `Codec` and sent through each `CanLink` (stamped, counted and emitted as a
"can" tx event like every other host frame, so the recorder logs it). An actuator whose
host heartbeat is missing for its timeout while it moves ramps down to rest and latches
fault COMMAND_TIMEOUT (drivers/sim/firmware.py emulates it): a host that dies or a bus
link cut mid-move cannot leave a lead screw running.

Two frames (``[safety] host_heartbeat_format``, per bus, `drivers.device_protocols.host_heartbeat_formats`):
the bench's (above) and the CiA 301 one (0x700 + node, one byte: the NMT state 5, OPERATIONAL), what a
CANopen drive's heartbeat consumer (0x1016) expects; "auto" sends the CiA 301 one on a bus that carries only
CANopen devices.

Scheduling: on a virtual clock a `call_every` task (deterministic: same seed, same
frames); on hardware the rig's supervisor thread (or its `pump`) calls `service(now)`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from typing import cast

import can

from drivers.can_link import CanLink, Codec
from drivers.clock import Clock, VirtualClock

HB_OPERATIONAL = 5

__all__ = ["HB_OPERATIONAL", "HostHeartbeat"]


class HostHeartbeat:
    """HEARTBEAT of node `node` every ``1 / rate_hz`` s on every link (rate 0: never)."""

    def __init__(self, links: Iterable[CanLink], codec: Codec, clock: Clock, node: int, rate_hz: float,
                 formats: Mapping[str, str] | None = None):
        if not 1 <= int(node) <= 127:
            raise ValueError(f"host heartbeat: node id {node} outside 1..127 ([bench] host_node)")
        if not (math.isfinite(rate_hz) and rate_hz >= 0):
            raise ValueError(f"host heartbeat: rate {rate_hz!r} Hz must be finite and >= 0 "
                             "([safety] host_heartbeat_hz)")
        self.links = list(links)
        self.codec = codec
        self.clock = clock
        self.node = int(node)
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz if self.rate_hz > 0 else math.inf
        self.frame_id = codec.frame_id("HEARTBEAT", self.node)
        #: link name -> "bench" | "cia301" (default "bench")
        self.formats = dict(formats or {})
        self.counter = 0
        #: beats sent (each on every link) and send failures (each reported by its link)
        self.sent = 0
        self.failures = 0
        self.last_sent_t: float | None = None
        self._next_t = -math.inf
        self._cancel: Callable[[], None] | None = None
        self.running = False

    @property
    def enabled(self) -> bool:
        return self.rate_hz > 0 and bool(self.links)

    def start_virtual(self) -> None:
        """Beat from the virtual clock (first beat now, then every period)."""
        if not self.enabled or self.running:
            return
        self.running = True
        clock = cast(VirtualClock, self.clock)  # beating from the clock: a virtual one
        self._cancel = clock.call_every(self.period_s, self._beat_if_running)

    def start(self) -> None:
        """Beat from `service(now)` calls (hardware: the supervisor thread or `Rig.pump`)."""
        if self.enabled:
            self.running = True

    def stop(self) -> None:
        """No more beats (rig closed; tests: "the host hung")."""
        self.running = False
        if self._cancel is not None:
            self._cancel()
            self._cancel = None

    def service(self, now: float) -> None:
        """Send a beat when one is due (catching up by at most one beat after a pause)."""
        if not self.running or self._cancel is not None or now < self._next_t:
            return  # not started, or beating from the virtual clock
        late = now - self._next_t > self.period_s
        self._next_t = now + self.period_s if late else self._next_t + self.period_s
        self.beat()

    def _beat_if_running(self) -> None:
        if self.running:
            self.beat()

    def beat(self) -> None:
        """One HEARTBEAT on every link. A failing send is reported by the link (SafetyFault "bus")
        and does not keep the other buses from getting theirs."""
        values = {"hb_state": HB_OPERATIONAL, "hb_counter": self.counter}
        for link in self.links:
            if link.closed:
                continue
            if self.formats.get(link.name) == "cia301":  # CiA 301: one byte, the NMT state
                msg = can.Message(arbitration_id=self.frame_id, data=bytes([HB_OPERATIONAL]),
                                  is_extended_id=False)
            else:
                msg = self.codec.encode("HEARTBEAT", self.node, values)
            try:
                link.send(msg)
            except Exception:  # noqa: BLE001 - already counted and reported through on_bus_error
                self.failures += 1
        self.counter = (self.counter + 1) & 0xFF
        self.sent += 1
        self.last_sent_t = self.clock.now()
