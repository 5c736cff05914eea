"""One CAN bus of the served bench: the simulated devices' virtual channel ↔ a real python-can bus.

The simulated bench (`drivers.sim.bench.SimBench`) puts its emulators on a python-can virtual
channel of its own. A `BusBridge` is one more member of that channel and one bus of the real
interface of the config (``udp_multicast``, ``socketcan`` on a ``vcan``, ...): what the emulators
send is sent on the real bus (`flush`), what arrives from the real bus is sent into the channel
(`receive`), where the bench-protocol emulators read it at their next tick and the CANopen nodes
answer at once. Both run on the served bench's one loop thread, so the simulation stays
single-threaded.

The host's frames pass the simulated bench's fault injection on the way in (the same
`FaultyBus` the in-process host bus has: ``host_drop``, ``host_delay``, ``host_duplicate``), and
two faults exist only here: a cut link (nothing passes either way) and lost STOP commands.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import can
from can.interfaces.virtual import VirtualBus


@dataclass
class BridgeStats:
    """Frames through one bridge: devices → wire (`sent`), wire → devices (`received`)."""
    sent: int = 0
    received: int = 0
    send_errors: int = 0
    #: host frames not passed: the link was cut / a STOP was lost (fault injection)
    cut: int = 0
    lost_stops: int = 0
    last_error: str | None = None
    #: wall time of the latest frame each way
    last_sent_s: float | None = None
    last_received_s: float | None = None
    #: time from a host frame's arrival (the real bus's receive timestamp) to its delivery into the
    #: simulated channel, worst case (s)
    max_delivery_delay_s: float = 0.0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class BusBridge:
    """Bridges the simulated channel `channel` of bus `name` to `real` (an open python-can bus).

    `now()` is the simulated bench's clock: a host frame reaches the devices stamped with it (the
    emulators schedule on their own clock; the wire's arrival time is kept in the stats); `wrap(name,
    member)` wraps the channel member for the host side's fault injection (the bench's `wrap_host_bus`);
    `is_stop(msg)` is the node a host frame sends a STOP command to, or None (for lost STOPs).
    """

    def __init__(self, name: str, channel: str, real: can.BusABC, *, now: Callable[[], float],
                 wrap: Callable[[str, can.BusABC], can.BusABC] | None = None,
                 is_stop: Callable[[can.Message], int | None] | None = None):
        self.name = name
        self._now = now
        self.real = real
        self.member = VirtualBus(channel=channel, receive_own_messages=False, preserve_timestamps=True)
        self._inject = wrap(name, self.member) if wrap is not None else self.member
        self._is_stop = is_stop
        self.stats = BridgeStats()
        #: faults of the link itself: cut (both ways) until this wall time; STOP commands to lose, and
        #: to which node (None: any)
        self.cut_until_s = 0.0
        self.lose_stops = 0
        self.lose_stops_node: int | None = None

    def fileno(self) -> int:
        """The real bus's file descriptor (select() on it), -1 if it has none."""
        try:
            return int(self.real.fileno())
        except (AttributeError, NotImplementedError):
            return -1

    @property
    def cut(self) -> bool:
        return time.monotonic() < self.cut_until_s

    def flush(self) -> int:
        """Send what the emulators sent since the last flush on the real bus."""
        q = self.member.queue
        n = 0
        cut = self.cut
        st = self.stats
        while True:
            try:
                msg = q.get_nowait()
            except Exception:  # queue.Empty
                break
            n += 1
            if cut:
                continue
            try:
                self.real.send(msg)
                st.sent += 1
            except (can.CanError, OSError, ValueError) as exc:
                st.send_errors += 1
                st.last_error = f"send 0x{msg.arbitration_id:03X}: {exc}"
        if n and not cut:
            st.last_sent_s = time.time()
        return n

    def receive(self) -> int:
        """Hand every frame waiting on the real bus to the simulated devices (non-blocking)."""
        n = 0
        st = self.stats
        while True:
            try:
                msg = self.real.recv(0.0)
            except (can.CanError, OSError, ValueError) as exc:
                st.last_error = f"recv: {exc}"
                return n
            if msg is None:
                return n
            n += 1
            if self.cut:
                st.cut += 1
                continue
            if self.lose_stops and self._is_stop is not None:
                node = self._is_stop(msg)
                if node is not None and self.lose_stops_node in (None, node):
                    self.lose_stops -= 1
                    st.lost_stops += 1
                    continue
            now = time.time()
            st.received += 1
            st.last_received_s = now
            if msg.timestamp:
                st.max_delivery_delay_s = max(st.max_delivery_delay_s, now - msg.timestamp)
            msg.timestamp = self._now()
            try:
                self._inject.send(msg)
            except (can.CanError, OSError, ValueError) as exc:  # an armed fault of the host's side
                st.last_error = f"deliver 0x{msg.arbitration_id:03X}: {exc}"

    def close(self) -> None:
        self.member.shutdown()
        try:
            self.real.shutdown()
        except Exception:  # noqa: BLE001 - best effort on close
            pass
