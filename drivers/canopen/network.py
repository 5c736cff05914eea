"""The `canopen` package on a rig's CAN link: one `canopen.Network` per bus, fed by the link's dispatch.

The package is built for its own notifier thread and wall-clock waits. Here it never owns the bus:

* transmit: `canopen.Network.send_message` goes to `LinkAdapter.send` → `CanLink.send` (bench-clock
  timestamp, the "can" tx event: CANopen frames are recorded like every other frame);
* receive: the link hands every frame of a subscribed COB-ID to `Network.notify` (with the bench-clock
  timestamp), from `Rig.pump` (simulation, replay) or the receive thread (hardware) — no notifier;
* SDO waits: each node's `SdoClient.responses` is a `PumpingQueue`. While the rig has no receive thread
  (start-up, the simulation) it drains the link itself until the response is there: in simulation the
  emulated nodes answer synchronously, so the response is in the queue after one poll and no time passes
  (deterministic; a missing answer fails at once, as a virtual-time timeout would). On hardware it waits
  on the wall clock, at most ``sdo_timeout_s``, also when the receive thread fills the queue.

Where the package still waits on the wall clock (not used here): `BaseNode402.state` setter, `op_mode`
setter, `homing()`, `NmtMaster.wait_for_heartbeat/bootup`, PDO `wait_for_reception` — the drivers walk the
402 state machine and wait for boot-up through the rig instead (`rig.wait_until`, bench clock).
"""

from __future__ import annotations

import queue
import time
from typing import Any, cast

import can
import canopen

from drivers.backend import Scheduling
from drivers.canopen.sync import SyncProducer


class LinkAdapter:
    """What `canopen.Network` sees as its bus: sends through the rig's `CanLink`."""

    def __init__(self, link):
        self.link = link
        self.channel_info = f"rig link {link.name!r}"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.link.send(msg)

    def send_periodic(self, *args, **kwargs):  # pragma: no cover - never used by the drivers
        raise NotImplementedError("periodic CANopen frames are sent from the bench clock, not by the bus")

    def shutdown(self) -> None:
        pass


class CanopenLink:
    """The canopen `Network` of one rig link, and the COB-ID registrations on the link."""

    def __init__(self, link, rig):
        self.link = link
        self.rig = rig
        # not a can.BusABC: never connect()ed, the package only sends through it (frames come in by notify)
        self.network = canopen.Network(cast(can.BusABC, LinkAdapter(link)))
        self._registered: set[int] = set()
        #: the bus's SYNC producer (`drivers.canopen.sync`), made by the first node that needs it
        self.sync_producer: SyncProducer | None = None

    @classmethod
    def of(cls, link, rig) -> CanopenLink:
        """The CANopen network of `link` (created on first use)."""
        net = getattr(link, "canopen", None)
        if net is None:
            net = cls(link, rig)
            link.canopen = net
        return net

    def sync_for(self, period_s: float) -> SyncProducer:
        """The bus's SYNC producer (created on first use; ``[buses.NAME] sync_period_ms``)."""
        if self.sync_producer is None:
            self.sync_producer = SyncProducer(self, period_s)
        return self.sync_producer

    def add_node(self, node: canopen.RemoteNode) -> None:
        self.network.add_node(node)
        node.sdo.responses = PumpingQueue(self)
        self.sync()

    def sync(self) -> None:
        """Register every COB-ID the network subscribes to with the link (raw frame handlers)."""
        notify = self.network.notify
        for cob in list(self.network.subscribers):
            if cob not in self._registered:
                self._registered.add(cob)
                self.link.register_raw(cob, lambda msg, t, cob=cob: notify(cob, msg.data, t))

    @property
    def passive(self) -> bool:
        """Replay (the rig's LOG scheduling): the log's nodes are not there to answer, the host sends no
        start-up. Read at each use, from the rig's `scheduling` (the project never tests a clock's type)."""
        return self.rig.scheduling is Scheduling.LOG

    # -- servicing while no receive thread runs
    @property
    def threaded(self) -> bool:
        return self.rig.threads_running

    def poll(self) -> int:
        return self.link.poll()


class PumpingQueue(queue.Queue):
    """`SdoClient.responses` that services the link while nothing else receives (see the module doc)."""

    def __init__(self, net: CanopenLink):
        super().__init__()
        self.net = net

    def get(self, block: bool = True, timeout: float | None = None) -> Any:
        net = self.net
        if net.threaded:
            return super().get(block, timeout)
        clock = net.rig.clock
        deadline = time.monotonic() + (timeout or 0.0)
        while True:
            try:
                return super().get(False)
            except queue.Empty:
                pass
            n = net.poll()
            if self.qsize():
                continue
            if clock.virtual or net.passive or time.monotonic() >= deadline:
                raise queue.Empty
            if n == 0:
                time.sleep(0.0002)


def sdo_error_text(exc: BaseException) -> str:
    """An SDO failure in words: abort code and its meaning, or the timeout."""
    if isinstance(exc, canopen.SdoAbortedError):
        return (
            f"SDO abort 0x{exc.code:08X} ({canopen.sdo.exceptions.SdoAbortedError.CODES.get(exc.code, '?')})"
        )
    if isinstance(exc, canopen.SdoCommunicationError):
        return f"no SDO answer ({exc})"
    return f"{type(exc).__name__}: {exc}"
