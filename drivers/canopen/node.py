"""What every CANopen device of the rig shares: the `canopen` node, start-up, NMT, heartbeat and EMCY.

Start-up (`CanopenNode.start_up`): NMT RESET COMMUNICATION → boot-up → identity check (0x1018
against the config) → SDO configuration (`configure`, then the PDO mappings saved and read back with the
`canopen` package) → NMT START. Every SDO failure is a `ConfigError` naming the object, why it was written
and the abort code in words. Supervision: the heartbeat consumer (`SafetySupervisor.watch`, bench clock),
NMT state leaving OPERATIONAL (or never reaching it: a node stuck in PRE-OPERATIONAL), a reboot (boot-up
after OPERATIONAL) and EMCY messages (decoded code and error register) trip the safety layer.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, NoReturn

import canopen
from canopen.emcy import EmcyError
from canopen.nmt import NMT_STATES
from canopen.objectdictionary import SIGNED_TYPES

from common.errors import ConfigError, NoAnswer, SafetyFault
from drivers.canopen.mapping import Entry, PdoPlan, Want, label, load_od, object_name, plan_pdos, variable
from drivers.canopen.network import CanopenLink, sdo_error_text
from drivers.node import CanNode

log = logging.getLogger("drivers.canopen")

NMT_OPERATIONAL = 5
NMT_PRE_OPERATIONAL = 127

#: error register bits (CiA 301 0x1001)
ERROR_REGISTER_BITS = (
    "generic",
    "current",
    "voltage",
    "temperature",
    "communication",
    "device profile",
    "reserved",
    "manufacturer",
)
#: CiA 402 / 301 EMCY codes worth a precise name (the rest: the `canopen` package's classes)
EMCY_NAMES = {
    0x2310: "continuous over-current",
    0x3210: "DC link over-voltage",
    0x5000: "device hardware",
    0x5441: "drive disabled by an input",
    0x6320: "parameter error",
    0x7320: "position sensor",
    0x8110: "CAN overrun",
    0x8130: "life guard or heartbeat error (the host's heartbeat was lost)",
    0x8140: "recovered from bus-off",
    0x8611: "following error",
    0x8612: "reference limit (limit switch)",
    0x9000: "external error (e-stop)",
    0xFF00: "device specific",
}


def emcy_text(code: int, register: int) -> str:
    """'EMCY 0x8611 following error, error register 0x21 (generic, device profile)'."""
    desc = EMCY_NAMES.get(code) or EmcyError(code, register, b"", 0.0).get_desc() or "unknown"
    bits = [n for i, n in enumerate(ERROR_REGISTER_BITS) if register >> i & 1]
    return f"EMCY 0x{code:04X} {desc}, error register 0x{register:02X} ({', '.join(bits) or 'none'})"


class CanopenNode(CanNode):
    """Mixin of `Cia402Actuator` and `CanopenForceSensor` (both keep the bench-protocol attributes).

    A `CanNode` without its ``__init__``: `_init_canopen` replaces the HEARTBEAT frame handler with the
    `canopen` node's NMT and EMCY callbacks."""

    node_class: type = canopen.RemoteNode
    where: str = ""
    #: the drive's rated current (A; a CiA 402 drive reads it), the scale of its current actual
    rated_current_a: float | None = None

    def _init_canopen(self, config, link, rig) -> None:
        self._bind(config.name, config, link, rig)
        self.protocol = config.protocol
        self.eds = Path(config.eds)
        self.net = CanopenLink.of(link, rig)
        self.co = self.node_class(self.node, load_od(self.eds, self.node, self.where))
        self.net.add_node(self.co)
        self.co.sdo.RESPONSE_TIMEOUT = config.sdo_timeout_s
        self.last_heartbeat_t: float | None = None
        self.nmt_state: int | None = None
        self.hb_state: int | None = None
        self.started = False
        self.start_t = -1e300
        self.identity: dict[str, int] = {}
        #: the PDO mapping as read back from the node: "TPDO1" -> [(index, subindex), ...]
        self.pdo_mapping: dict[str, list[tuple[int, int]]] = {}
        self.plan: PdoPlan = PdoPlan()
        #: the TPDOs sent on SYNC ("TPDO1", ...; `apply_plan`)
        self.sync_tpdos: set[str] = set()
        #: latest value of every mapped TPDO field
        self.latest: dict[str, Any] = {}
        self.last_emcy: EmcyError | None = None
        self.emcy_count = 0
        self.co.nmt.add_heartbeat_callback(self._on_nmt_heartbeat)
        self.co.emcy.add_callback(self._on_emcy)
        self.net.sync()
        rig.safety.watch(
            self.safety_device,
            self.describe_short(),
            config.heartbeat_timeout_s,
            lambda: self.last_heartbeat_t,
            hint=f"CANopen heartbeat consumer (producer time {config.heartbeat_ms} ms); check "
            "power, wiring, bit rate and the node id",
        )

    # -- names
    def describe_short(self) -> str:
        return f"{self.kind} {self.name!r} (CANopen node {self.node} on bus {self.bus!r})"

    @property
    def hb_state_name(self) -> str:
        return "-" if self.nmt_state is None else NMT_STATES.get(self.nmt_state, str(self.nmt_state))

    # -- SDO with clear errors
    def sdo_write(self, index: int, sub: int | None, value: int, why: str) -> None:
        if self.net.passive:  # replay: the log's node is not there to answer
            return
        try:
            var = self.co.sdo[index] if sub is None else self.co.sdo[index][sub]
            var.raw = int(value)
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            self._sdo_failed("write", index, sub, f"= {value} ({why})", exc)

    def sdo_read(self, index: int, sub: int | None, why: str) -> int:
        try:
            var = self.co.sdo[index] if sub is None else self.co.sdo[index][sub]
            return var.raw
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            self._sdo_failed("read", index, sub, f"({why})", exc)

    def _sdo_failed(self, op: str, index: int, sub: int | None, what: str, exc: BaseException) -> NoReturn:
        obj = f"0x{index:04X}" + ("" if sub is None else f":{sub}")
        try:
            name = self.co.object_dictionary[index].name
        except KeyError:
            name = "not in the EDS"
        if isinstance(exc, KeyError):
            text = f"object {obj} is not in the EDS {self.eds.name}"
        else:
            text = sdo_error_text(exc)
        raise ConfigError(
            f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: SDO {op} {obj} ({name}) {what} "
            f"failed: {text}. Check the object in the drive's manual / EDS ([{self.where}] eds = "
            f"{self.eds.name!r}) and the config keys it comes from"
        ) from None

    def has_object(self, index: int, sub: int | None = None) -> bool:
        od = self.co.object_dictionary
        if index not in od:
            return False
        return sub is None or not hasattr(od[index], "subindices") or sub in od[index]

    def note(self, text: str) -> None:
        """One start-up line: kept for the log (`notes`) and said on the console (logging)."""
        line = f"{self.describe_short()}: {text}"
        self.notes.append(line)
        log.warning("%s", line)

    def writable(self, index: int, sub: int = 0) -> bool:
        var = variable(self.co.object_dictionary, index, sub)
        return var is not None and var.writable

    def write_optional(self, index: int, sub: int | None, value: int, why: str, without: str) -> bool:
        """Write an object the bench uses when the EDS has it; else skip it with a note saying `without`
        (what the bench does instead). Returns whether it was written."""
        s = sub or 0
        if not self.writable(index, s):
            what = "read-only in" if variable(self.co.object_dictionary, index, s) is not None else "not in"
            self.note(f"{label(index, s)} ({why}) {what} the EDS {self.eds.name}: not written; {without}")
            return False
        self.sdo_write(index, sub, value, why)
        return True

    def read_optional(self, index: int, sub: int | None, why: str, without: str) -> int | None:
        """Read an object when the EDS has it (None, with a note, when it lacks it or the read fails)."""
        if not self.has_object(index, sub):
            self.note(f"{label(index, sub or 0)} ({why}) not in the EDS {self.eds.name}; {without}")
            return None
        try:
            return self.sdo_read(index, sub, why)
        except ConfigError as exc:
            self.note(f"{label(index, sub or 0)} ({why}) could not be read ({exc}); {without}")
            return None

    def refuse_missing(self, wants: list[Want]) -> None:
        """ConfigError naming every object the bench cannot run this node without."""
        od = self.co.object_dictionary
        missing = [(w, "not in the EDS") for w in wants if variable(od, w.index, w.sub) is None]
        missing += self.plan.errors
        if missing:
            items = "; ".join(f"{label(w.index, w.sub)} {object_name(od, w.index, w.sub) or w.field} "
                              f"({w.purpose or w.field}): {why}" for w, why in missing)
            raise ConfigError(
                f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: the EDS {self.eds.name!r} "
                f"lacks what the bench cannot run this {self.kind} without: {items}. Check the EDS (the "
                "vendor's current one, or its PDO mapping) and the config keys naming these objects"
            )

    def plan_mapping(self, tx: list[Want], rx: list[Want]) -> PdoPlan:
        """Place the driver's objects in the node's PDOs (`drivers.canopen.mapping`); notes for every
        optional object the EDS lacks, a ConfigError for a required one."""
        self.plan = plan = plan_pdos(self.co.object_dictionary, tx, rx)
        self.refuse_missing([])
        if plan.sync_tpdos and self.config.sync_period_ms is None:
            names = ", ".join(sorted(plan.sync_tpdos))
            raise ConfigError(
                f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: {names} of the EDS "
                f"{self.eds.name!r} has no event timer (0x1800:5): the node sends it only on SYNC, and bus "
                f"{self.bus!r} has none: set [buses.{self.bus}] sync_period_ms (the host's SYNC, 1 … 100 "
                "ms), or use an EDS (or firmware) with TPDO event timers"
            )
        for w, why in plan.missing:
            self.note(f"{label(w.index, w.sub)} ({w.field}) {why} ({self.eds.name}): not mapped; {w.purpose}")
        for fld, (index, sub) in plan.sdo.items():
            self.note(f"{label(index, sub)} ({fld}) is not PDO-mappable in the EDS: written over SDO "
                      "with each command")
        return plan

    def apply_plan(self, rate_hz: float, *, all_on_sync: bool = False) -> None:
        """Describe the planned PDOs locally (saved by `start_up`); unplanned PDOs disabled. TPDOs are sent
        every ``1 / rate_hz`` (event timer, whole ms), or on every n-th SYNC of the bus (transmission type n,
        about `rate_hz`): those without an event timer in the EDS, and all of them with `all_on_sync`."""
        co, n = self.co, self.node
        timer_ms = max(1, int(round(1000.0 / rate_hz)))
        every = self.config.sync_every(rate_hz) if self.config.sync_period_ms is not None else None
        self.sync_tpdos = set()
        for kind, maps, base, planned in (("T", co.tpdo, 0x180, self.plan.tpdos),
                                          ("R", co.rpdo, 0x200, self.plan.rpdos)):
            for num, m in maps.map.items():
                name = f"{kind}PDO{num}"
                entries = planned.get(name, [])
                on_sync = every if kind == "T" and entries and (all_on_sync or name in self.plan.sync_tpdos) \
                    else None
                sync = on_sync is not None
                if sync:
                    self.sync_tpdos.add(name)
                set_map(m, m.predefined_cob_id or base + 0x100 * (num - 1) + n,
                        [(e.index, e.sub) for e in entries], trans_type=255 if on_sync is None else on_sync,
                        event_timer_ms=timer_ms if kind == "T" and not sync else None)
        if self.sync_tpdos and every is not None:
            period_ms = float(self.config.sync_period_ms or 0.0)
            plural = "s" if every > 1 else ""
            self.note(f"{', '.join(sorted(self.sync_tpdos))} sent on SYNC (transmission type {every}: every "
                      f"{every} SYNC{plural} of bus {self.bus!r}, {every * period_ms:g} ms, "
                      f"{1000.0 / (every * period_ms):g} Hz)")

    @property
    def needs_sync(self) -> bool:
        """The node follows the bus's SYNC (its TPDOs are sent on SYNC)."""
        return bool(self.sync_tpdos)

    def configure_sync(self) -> None:
        """A node that follows the SYNC: COB-ID SYNC 0x1005 = 0x080 (a consumer), communication cycle period
        0x1006 = the bus's ``sync_period_ms`` in µs (its SYNC supervision), where the EDS has them."""
        period_ms = self.config.sync_period_ms
        if period_ms is None:
            return
        why = f"[buses.{self.bus}] sync_period_ms"
        self.write_optional(0x1005, None, 0x80, "COB-ID SYNC: a consumer of 0x080",
                            "the node's own COB-ID SYNC applies")
        period_us = int(round(period_ms * 1000.0))
        self.write_optional(0x1006, None, period_us, f"communication cycle period, {why}",
                            "the node does not supervise the SYNC period")

    def _on_tpdo(self, m) -> None:
        """Every TPDO: its fields into `latest`; the one carrying `state_field` completes a sample."""
        slot = self._tpdo_entries.get(m.cob_id)
        if slot is None:
            return
        entries, completes = slot
        latest = self.latest
        for e, var in zip(entries, m.map):
            latest[e.field] = pdo_value(var)
        if completes:
            self.on_sample(m.timestamp)

    state_field = ""

    def on_sample(self, t: float) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    # -- start-up
    def start_up(self) -> None:
        """NMT reset → boot-up → identity → `configure()` → PDO mappings → NMT start (module doc)."""
        if self.net.passive:  # replay: the log holds the start-up; listen with the configured mapping
            self.map_pdos()
            self._index_tpdos()
            self.co.pdo.subscribe()
            self.net.sync()
            self.started = True
            return
        self.co.nmt.send_command(0x82)  # RESET COMMUNICATION
        if not self._wait(lambda: self.co.nmt._state_received == 0, 2.0):
            raise NoAnswer(   # a node that never answered: exit 4 (bench/exit_codes.py), not a config error
                "device",
                f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: no boot-up message after NMT "
                "RESET COMMUNICATION; check power, wiring, the bit rate and the node id", device=self.where)
        self.check_identity()
        self.configure()
        self.map_pdos()
        if self.needs_sync:
            self.configure_sync()
        try:
            self.co.tpdo.save()
            self.co.rpdo.save()
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
            raise ConfigError(
                f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: saving the PDO "
                f"mapping failed: {sdo_error_text(exc)}; does the EDS {self.eds.name!r} allow "
                "mapping these objects?"
            ) from None
        self.verify_pdos()
        self.net.sync()
        self.co.nmt.send_command(0x01)  # START
        self.nmt_state = None  # until its next heartbeat confirms OPERATIONAL
        self.start_t = self.clock.now()
        self.started = True
        if self.needs_sync:
            self.net.sync_for(float(self.config.sync_period_ms) / 1000.0).start()

    def check_identity(self) -> None:
        ident = {"vendor_id": self.sdo_read(0x1018, 1, "identity")}
        for key, sub in (("product_code", 2), ("revision", 3), ("serial", 4)):
            if self.has_object(0x1018, sub):
                value = self.read_optional(0x1018, sub, f"identity {key}", "not checked")
                if value is not None:
                    ident[key] = value
        self.identity = ident
        exp = self.config.identity
        for key in ("vendor_id", "product_code", "revision"):
            want = getattr(exp, key)
            if want is not None and ident.get(key) != want:
                got = ident.get(key)
                got_s = "-" if got is None else f"0x{got:08X}"
                raise ConfigError(
                    f"[{self.where}] CANopen node {self.node} on bus {self.bus!r}: identity 0x1018 {key} is "
                    f"{got_s}, the config expects 0x{want:08X}: another device "
                    f"answers on this node id, or set {key} to the device's value"
                )

    def verify_pdos(self) -> None:
        """Read the PDO mapping back over SDO; a device that changed it is a ConfigError."""
        want = {
            f"{kind}{n}": [(v.index, v.subindex) for v in m.map]
            for kind, maps in (("TPDO", self.co.tpdo), ("RPDO", self.co.rpdo))
            for n, m in maps.map.items()
            if m.enabled
        }
        try:
            for kind, maps in (("TPDO", self.co.tpdo), ("RPDO", self.co.rpdo)):
                for n, m in maps.map.items():
                    if f"{kind}{n}" in want:
                        m.read()
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
            raise ConfigError(
                f"[{self.where}] CANopen node {self.node}: reading the PDO mapping back failed: "
                f"{sdo_error_text(exc)}"
            ) from None
        for key, objs in want.items():
            kind, n = key[:4], int(key[4:])
            m = (self.co.tpdo if kind == "TPDO" else self.co.rpdo).map[n]
            got = [(v.index, v.subindex) for v in m.map]
            if got != objs or not m.enabled:
                raise ConfigError(
                    f"[{self.where}] CANopen node {self.node}: {kind} {n} mapping read back as "
                    f"{[f'0x{i:04X}:{s}' for i, s in got]} (enabled {m.enabled}), written "
                    f"{[f'0x{i:04X}:{s}' for i, s in objs]}: the device does not accept this mapping"
                )
        self.pdo_mapping = want
        self._index_tpdos()

    def _index_tpdos(self) -> None:
        """COB-ID -> the planned entries of each enabled TPDO (what `_on_tpdo` decodes)."""
        self._tpdo_entries: dict[int, tuple[list[Entry], bool]] = {}
        for num, m in self.co.tpdo.map.items():
            entries = self.plan.tpdos.get(f"TPDO{num}")
            if entries and m.enabled:
                completes = any(e.field == self.state_field for e in entries)
                self._tpdo_entries[m.cob_id] = (entries, completes)
                m.callbacks[:] = [self._on_tpdo]

    def _wait(self, pred, timeout_s: float) -> bool:
        """Until pred() (start-up, no receive thread yet): in simulation one poll, no time passes."""
        if pred():
            return True
        if self.clock.virtual:
            self.net.poll()
            return bool(pred())
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if not self.net.threaded:
                self.net.poll()
            if pred():
                return True
            time.sleep(0.001)
        return bool(pred())

    # -- supervision
    def _on_nmt_heartbeat(self, state: int) -> None:
        t = self.co.nmt.timestamp
        prev = self.nmt_state
        self.nmt_state = self.hb_state = state
        self.last_heartbeat_t = t
        self.stats.frames += 1
        if not self.started:
            return
        name = NMT_STATES.get(state, str(state))
        if state == 0 and prev == NMT_OPERATIONAL:
            self.rig.safety.device_fault(
                self.safety_device,
                self.describe_short(),
                "the node rebooted (boot-up after OPERATIONAL); its homing and tare are lost",
            )
            self.on_reboot()
        elif state != NMT_OPERATIONAL and state != 0:
            if (
                prev != NMT_OPERATIONAL
                and t is not None
                and t < self.start_t + 1.5e-3 * self.config.heartbeat_ms
            ):
                return  # a heartbeat sent before our NMT START reached the node (hardware)
            if prev == NMT_OPERATIONAL:
                detail = f"NMT state left OPERATIONAL: now {name}"
            else:
                detail = (
                    f"NMT state {name} after NMT START: the node stays out of OPERATIONAL (a parameter "
                    "it rejects, or a vendor start-up condition; see its manual)"
                )
            self.rig.safety.device_fault(self.safety_device, self.describe_short(), detail)

    def on_reboot(self) -> None:
        self.started = False

    def _on_emcy(self, err: EmcyError) -> None:
        self.stats.frames += 1
        if err.code & 0xFF00 == 0:  # error reset
            return
        self.last_emcy = err
        self.emcy_count += 1
        self.rig.safety.device_fault(
            self.safety_device, self.describe_short(), f"{emcy_text(err.code, err.register)}"
        )

    def require_operational(self, what: str) -> None:
        if self.nmt_state not in (None, NMT_OPERATIONAL) and not self.net.passive:
            raise SafetyFault(
                "device",
                f"{what} to {self.describe_short()} refused: NMT state {self.hb_state_name}, not OPERATIONAL",
                device=self.safety_device,
                t_s=self.clock.now(),
            )

    def log_record(self) -> dict[str, Any]:
        """What the log keeps of this node: identity, EDS, its PDOs as read back (COB-ID, transmission,
        the mapped objects and their bits), the SDO-written commands, the factor of every field and the
        start-up notes; `drivers.canopen.dbc` makes the log's DBC from it."""
        from drivers.canopen.dbc import entry_dict, scales

        fields = {(e.index, e.sub): e.field for es in (*self.plan.tpdos.values(), *self.plan.rpdos.values())
                  for e in es}
        pdos = []
        for kind, maps in (("TPDO", self.co.tpdo), ("RPDO", self.co.rpdo)):
            for num, m in maps.map.items():
                if not m.enabled or not m.map:
                    continue
                entries = [Entry(v.index, v.subindex, fields.get((v.index, v.subindex), v.name), v.name,
                                 v.offset, v.length, v.od.data_type in SIGNED_TYPES) for v in m.map]
                pdos.append({"name": f"{kind}{num}", "cob_id": m.cob_id, "trans_type": m.trans_type,
                             "event_timer_ms": m.event_timer, "entries": [entry_dict(e) for e in entries]})
        return {"protocol": self.protocol, "bus": self.bus, "node": self.node, "eds": self.eds.name,
                "identity": dict(self.identity), "pdos": pdos,
                "sdo": {f: list(obj) for f, obj in self.plan.sdo.items()},
                "scales": scales(self.config, self.rated_current_a),
                "notes": list(self.notes)}

    def device_info(self) -> dict[str, Any]:
        """Extra columns of `bench devices` for a CANopen node."""
        ident = " ".join(f"{k} 0x{v:08X}" for k, v in self.identity.items()) or "-"
        return {
            "nmt_state": self.hb_state_name,
            "identity": ident,
            "eds": str(self.eds),
            "emcy": None
            if self.last_emcy is None
            else emcy_text(self.last_emcy.code, self.last_emcy.register),
        }

    # -- to be provided
    def configure(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def map_pdos(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError


def pdo_value(var) -> Any:
    """A received PDO variable's value, decoded by the `canopen` object dictionary (`ODVariable.decode_raw`
    of `PdoVariable.get_data`): what `PdoVariable.raw` returns, without the debug text it formats on
    every read (the hot path: thousands of TPDOs per second)."""
    return var.od.decode_raw(var.get_data())


def set_map(
    pdo_map, cob_id: int, objects, *, trans_type: int = 255, event_timer_ms: int | None = None
) -> None:
    """Describe one PDO map locally (saved to the device by `canopen`'s `PdoMaps.save`); no objects:
    the PDO is disabled."""
    pdo_map.clear()
    pdo_map.cob_id = cob_id
    if not objects:
        pdo_map.enabled = False
        return
    for index, sub in objects:
        pdo_map.add_variable(index, sub)
    pdo_map.trans_type = trans_type
    if event_timer_ms is not None:
        pdo_map.event_timer = event_timer_ms
    pdo_map.enabled = True
