"""The CANopen side of an emulated node: the `canopen` package's `LocalNode` in virtual time.

* Object dictionary from the EDS (`canopen.import_od`), data store, SDO server (expedited and segmented,
  abort codes) and PDO maps are the package's `LocalNode`; EMCY frames its `EmcyProducer`.
* Frames from the host reach the node synchronously, when the host sends them (`SyncListener`, a
  receiver on the python-can virtual channel): the SDO answer is on the bus before the host's
  `send` returns, so the host's SDO client never waits on the wall clock and the run stays a pure
  function of the seed.
* Everything periodic (TPDOs, heartbeat) is sent by the firmware's `service()` on the bench's
  `VirtualClock`; the package's own periodic machinery (`NmtSlave.start_heartbeat`, `send_periodic`,
  threads) is never used.
* SYNC (0x080, the host's): in OPERATIONAL the firmware's ``on_sync(t, due)`` gets it at once, with the
  TPDOs due on it (transmission type n: every n-th SYNC); the TPDOs of transmission type 254 / 255 are
  the firmware's periodic ones (`event_tpdos`).
* NMT: the package's `NmtSlave.on_command` keeps the state; this class adds what the package leaves to the
  application: the boot-up message after a reset, resetting the communication objects, refusing to leave
  PRE-OPERATIONAL (fault injection ``stuck_preop``).
"""

from __future__ import annotations

import queue
import zlib
from pathlib import Path
from typing import Any, cast

import can
import canopen
from can.interfaces import virtual

from drivers.canopen.mapping import variable

NMT_BOOT, NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 0, 4, 5, 127
_HOST_FUNCTIONS = (0x000, 0x080, 0x200, 0x300, 0x400, 0x500, 0x600)  # NMT, SYNC, RPDO 1-4, SDO request
SYNC_ID = 0x080
_OD_CACHE: dict[tuple[str, int], Any] = {}


class _SyncQueue(queue.Queue):
    """A receiver queue on a virtual channel that hands host frames to the nodes at once (never stores)."""

    def __init__(self, listener: SyncListener):
        super().__init__(maxsize=1)
        self.listener = listener

    def put(self, item, block=True, timeout=None):
        self.listener.deliver(item)

    def put_nowait(self, item):
        self.listener.deliver(item)

    def qsize(self) -> int:
        return 0


class SyncListener:
    """One per virtual channel: delivers the host's NMT / RPDO / SDO frames to the emulated CANopen nodes."""

    _by_channel: dict[Any, SyncListener] = {}

    def __init__(self, channel: Any):
        self.channel = channel
        self.slaves: list[CanopenSlave] = []
        self.queue = _SyncQueue(self)
        with virtual.channels_lock:
            virtual.channels.setdefault(channel, []).append(self.queue)

    @classmethod
    def on(cls, channel: Any) -> SyncListener:
        lst = cls._by_channel.get(channel)
        if lst is None or lst.closed:
            lst = cls._by_channel[channel] = cls(channel)
        return lst

    @property
    def closed(self) -> bool:
        return self.queue not in virtual.channels.get(self.channel, [])

    def deliver(self, msg: can.Message) -> None:
        fid = msg.arbitration_id
        if (
            msg.is_error_frame
            or msg.is_remote_frame
            or msg.is_extended_id
            or fid & 0x780 not in _HOST_FUNCTIONS
        ):
            return
        for s in self.slaves:
            if fid in s.net.subscribers:
                s.on_host_frame(msg)

    def close(self) -> None:
        with virtual.channels_lock:
            lst = virtual.channels.get(self.channel, [])
            if self.queue in lst:
                lst.remove(self.queue)
        self._by_channel.pop(self.channel, None)


class _FirmwareBus:
    """The node's `canopen.Network` transmits through the firmware's tx path (fault injection, bus)."""

    def __init__(self, slave: CanopenSlave):
        self.slave = slave
        self.channel_info = "emulated CANopen node"

    def send(self, msg: can.Message, timeout=None) -> None:
        self.slave.transmit(msg.arbitration_id, bytes(msg.data))


def object_dictionary(eds: Path, node_id: int):
    """The EDS parsed once per (file, node id); a deep copy per node would be the same objects."""
    key = (str(eds), node_id)
    od = _OD_CACHE.get(key)
    if od is None:
        od = _OD_CACHE[key] = canopen.import_od(str(eds), node_id)
    return od


class CanopenSlave:
    """LocalNode + private Network of one emulated node, owned by its firmware (`fw`)."""

    def __init__(
        self,
        fw,
        node_id: int,
        eds: Path,
        *,
        stuck_preop: bool = False,
        identity: dict[int, int] | None = None,
        sdo_abort: tuple[int, int, int] | None = None,
    ):
        self.fw = fw
        self.node_id = node_id
        self.local = canopen.LocalNode(node_id, object_dictionary(Path(eds), node_id))
        # not a can.BusABC: never connect()ed, the package only sends through it (frames come in by notify)
        self.net = canopen.Network(cast(can.BusABC, _FirmwareBus(self)))
        self.net.add_node(self.local)
        # no threads: the firmware beats. Patched on the instance (LocalNode registers this NmtSlave's
        # on_write for 0x1017 itself, so it cannot be swapped for a subclass)
        self.local.nmt.start_heartbeat = self._heartbeat_time  # type: ignore[method-assign]
        self.local.nmt.stop_heartbeat = lambda: None  # type: ignore[method-assign]
        self.local.nmt._state = NMT_PRE_OPERATIONAL  # powered on (its boot-up went unheard)
        self.net.subscribe(0, self._after_nmt)  # after the package's NmtSlave.on_command
        self.net.subscribe(SYNC_ID, self._on_sync)
        #: SYNCs received in OPERATIONAL, and per TPDO number the SYNCs since it was last sent
        self.syncs = 0
        self._sync_counts: dict[int, int] = {}
        self.stuck_preop = stuck_preop
        self.identity = dict(identity or {})
        self.sdo_abort = sdo_abort
        self.heartbeat_ms = 0
        self.now = 0.0
        self.listener: SyncListener | None = None
        self.sdo_requests = 0
        self.local.add_write_callback(self._on_write)
        self.local.add_read_callback(self._on_read)
        self.on_operational = lambda: None
        self.on_reset = lambda: None
        self.on_left_operational = lambda: None
        self._last_state = NMT_PRE_OPERATIONAL

    # -- wiring
    def attach(self, channel: Any) -> None:
        self.listener = SyncListener.on(channel)
        self.listener.slaves.append(self)

    def detach(self) -> None:
        if self.listener is not None and self in self.listener.slaves:
            self.listener.slaves.remove(self)
            if not self.listener.slaves:
                self.listener.close()

    @property
    def nmt_state(self) -> int:
        return self.local.nmt._state

    def set_state(self, state: int) -> None:
        """The node changes its NMT state by itself (fault injection)."""
        was, self.local.nmt._state, self._last_state = self._last_state, state, state
        if was == NMT_OPERATIONAL and state != NMT_OPERATIONAL:
            self.on_left_operational()

    def transmit(self, cob_id: int, data: bytes) -> None:
        self.fw.tx(
            can.Message(
                arbitration_id=cob_id, data=data, is_extended_id=False, timestamp=self.now, dlc=len(data)
            )
        )

    def on_host_frame(self, msg: can.Message) -> None:
        if self.fw.silent:
            return
        self.now = max(self.now, msg.timestamp)
        if msg.arbitration_id == 0x600 + self.node_id:
            self.sdo_requests += 1
        self.net.notify(msg.arbitration_id, bytearray(msg.data), msg.timestamp)

    # -- NMT
    def _heartbeat_time(self, heartbeat_time_ms: int) -> None:
        """`NmtSlave.start_heartbeat` of the node (same signature): only records the period."""
        self.heartbeat_ms = int(heartbeat_time_ms)

    def _after_nmt(self, can_id: int, data, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        cmd = data[0]
        st = self.local.nmt._state
        was, self._last_state = self._last_state, st
        if was == NMT_OPERATIONAL and st != NMT_OPERATIONAL:
            self.on_left_operational()
        if st == NMT_BOOT:  # RESET NODE / RESET COMMUNICATION
            keep = 0x2000 if cmd == 0x82 else 0x10000
            self.local.data_store = {i: v for i, v in self.local.data_store.items() if i >= keep}
            self.heartbeat_ms = 0
            self.on_reset()
            self.transmit(0x700 + self.node_id, b"\x00")  # boot-up
            self.local.nmt._state = self._last_state = NMT_PRE_OPERATIONAL
        elif st == NMT_OPERATIONAL:
            if self.stuck_preop:
                self.local.nmt._state = self._last_state = NMT_PRE_OPERATIONAL
                return
            self.local.tpdo.read(from_od=False)
            self.local.rpdo.read(from_od=False)
            self._sync_counts = {}
            self.on_operational()

    def boot(self) -> None:
        """Power cycle: data store back to the EDS defaults, boot-up on the next frame, PRE-OPERATIONAL."""
        self.local.data_store = {}
        self.heartbeat_ms = 0
        self.local.nmt._state = self._last_state = NMT_PRE_OPERATIONAL
        self.transmit(0x700 + self.node_id, b"\x00")

    # -- object dictionary hooks
    def _on_write(self, index: int, subindex: int, od, data: bytes, **kw) -> None:
        ab = self.sdo_abort
        if ab is not None and ab[0] == index and ab[1] in (subindex, -1):
            raise canopen.SdoAbortedError(ab[2])
        self.fw.on_object_write(index, subindex, od.decode_raw(data))

    def _on_read(self, index: int, subindex: int, od, **kw):
        if index == 0x1018 and subindex in self.identity:
            return self.identity[subindex]
        value = self.fw.object_value(index, subindex)
        if value is None and od.value is None and od.default is None \
                and subindex not in self.local.data_store.get(index, {}):
            return self.power_on_value(index, subindex, od)  # a real EDS often states no default
        return value

    #: what an emulated node reports for objects its EDS gives no default (a real node has a value)
    POWER_ON = {(0x6075, 0): 1000}  # motor rated current: 1 A (the current actual is in ‰ of it)

    def power_on_value(self, index: int, subindex: int, od):
        """The value of an object the EDS gives no default for: the firmware's power-on value (0 for a
        number, "" for a string), so a simulated node runs from any real EDS."""
        if (index, subindex) in self.POWER_ON:
            return self.POWER_ON[(index, subindex)]
        return "" if od.data_type in (0x09, 0x0A, 0x0B) else (b"" if od.data_type == 0x0F else 0)

    def value(self, index: int, subindex: int = 0, default: Any = None) -> Any:
        """The stored (or EDS default) value of an object, decoded; `default` when the EDS lacks it (the
        firmware's commissioned value: a real drive has one)."""
        try:
            obj = self.local._find_object(index, subindex)
        except canopen.SdoAbortedError:  # no such object / subindex
            if default is None:
                raise
            return default
        return obj.decode_raw(self.local.get_data(index, subindex))

    # -- SYNC
    def _on_sync(self, can_id: int, data, timestamp: float) -> None:
        if self.nmt_state != NMT_OPERATIONAL:
            return
        self.syncs += 1
        due = []
        maps = self.local.tpdo.map
        assert maps is not None  # TPDO builds its maps in __init__
        for num, m in maps.items():
            n = m.trans_type
            if not m.enabled or n is None or not 1 <= n <= 240:
                continue
            c = self._sync_counts.get(num, 0) + 1
            if c >= n:
                due.append(m)
                c = 0
            self._sync_counts[num] = c
        self.fw.on_sync(self.now, due)

    def event_tpdos(self) -> list:
        """The enabled TPDO maps the firmware sends on its own period (transmission type 254 / 255)."""
        maps = self.local.tpdo.map
        assert maps is not None
        return [m for m in maps.values()
                if m.enabled and not (m.trans_type is not None and m.trans_type <= 240)]

    def pdo_frames(self, maps) -> list[tuple[int, bytes]]:
        """(COB-ID, data) of every enabled PDO map of `maps` (a list, or the node's `PdoMaps`), its variables
        filled from `fw.object_value` and encoded by the object dictionary (`ODVariable.encode_raw` for
        byte-aligned mappings, else through `PdoVariable.raw`)."""
        out = []
        value = self.fw.object_value
        for m in (maps.map.values() if hasattr(maps, "map") else maps):
            if not m.enabled:
                continue
            if all(var.offset % 8 == 0 and var.length == len(var.od) for var in m.map):
                data = b"".join(var.od.encode_raw(value(var.index, var.subindex)) for var in m.map)
            else:
                for var in m.map:
                    var.raw = value(var.index, var.subindex)
                data = bytes(m.data)
            out.append((m.cob_id, data))
        return out


def identity_of(name: str, config: Any, od, seed: int) -> dict[int, int]:
    """0x1018 of an emulated node: sub 1..3 from the config (the identity it expects), else the EDS (the
    object's default, else [DeviceInfo]); what neither states (a real EDS rarely gives the serial
    number) is invented from the seed and the device name: the same seed, the same identity."""
    info = od.device_information
    out: dict[int, int] = {}
    stated = {1: config.identity.vendor_id, 2: config.identity.product_code, 3: config.identity.revision}
    from_info = {1: info.vendor_number, 2: info.product_number, 3: info.revision_number, 4: None}
    for sub in (1, 2, 3, 4):
        var = variable(od, 0x1018, sub)
        for value in (stated.get(sub), None if var is None else var.default, from_info[sub]):
            if value is not None:
                out[sub] = int(value)
                break
        else:
            out[sub] = zlib.crc32(f"{seed}:{name}:{sub}".encode())
    return out


class CanopenEmulator:
    """Mixin of the emulated CANopen nodes (`Cia402DriveEmulator`, `CanopenAmplifierEmulator`): their
    `CanopenSlave` built from the device config and the ``[sim.canopen.NAME]`` options, its wiring to
    the bench's bus, and the run-time faults both inject the same way."""

    slave: CanopenSlave
    cfg: Any
    hb_lost: bool

    def _init_slave(self, name: str, node_id: int, config: Any, options: dict | None) -> None:
        o = dict(options or {})
        self.cfg = config
        seed = o.pop("seed", 0)
        ident = {k: o.pop(key) for k, key in ((1, "vendor_id"), (2, "product_code")) if key in o}
        ab = o.pop("sdo_abort", None)
        od = object_dictionary(Path(config.eds), node_id)
        self.slave = CanopenSlave(
            self,
            node_id,
            config.eds,
            stuck_preop=bool(o.pop("stuck_preop", False)),
            identity={**identity_of(name, config, od, seed), **ident},
            sdo_abort=tuple(ab) if ab else None,
        )
        if o:
            raise ValueError(
                f"[sim.canopen.{name}] unknown key(s) {', '.join(sorted(o))}; allowed: sdo_abort, "
                "vendor_id, product_code, stuck_preop"
            )

    # -- wiring (drivers/sim/bench.py: attach_bus from _register, detach from close)
    def attach_bus(self, bus) -> None:
        """Host frames on `bus` reach the node synchronously."""
        self.slave.attach(bus.channel_id)

    def detach(self) -> None:
        self.slave.detach()

    # -- fault injection at run time
    def heartbeat_loss(self, lost: bool = True) -> None:
        self.hb_lost = lost

    def leave_operational(self, state: int = 127) -> None:
        """The node leaves OPERATIONAL by itself (e.g. a vendor error behaviour 0x1029)."""
        self.slave.set_state(state)
