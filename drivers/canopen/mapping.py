"""Which objects a CANopen node gets in which PDO, planned from its EDS (pure: no bus, no device).

The drivers ask for objects by role (`Want`: index, subindex, the host's field name, required or not);
`plan_pdos` places them in the node's PDOs as its EDS allows them (first fit, in the order asked):

* a PDO's room is what its EDS mapping record has: the number of writable mapping entries
  (``0x1A00:1..n`` / ``0x1600:1..n``; some drives have one or two) and 64 bits;
* an object not in the EDS is *missing*: a required one is an error naming it, an optional one a note;
* a TPDO object the EDS does not allow in a PDO (``PDOMapping=0``) counts as missing; an RPDO object
  that cannot be mapped but can be written goes over SDO at each command (`PdoPlan.sdo`);
* TPDOs are sent on their event timer (``0x1800+n:5``); a TPDO whose communication record has no
  event timer is sent on SYNC (`PdoPlan.sync_tpdos`: every n-th SYNC of the bus's ``sync_period_ms``,
  `CanopenNode.apply_plan`; the node is refused on a bus without SYNC).

The same plan is what the driver writes to the node, what the log records (read back), and what the
DBC of `bench dbc` describes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import canopen
from canopen.objectdictionary import SIGNED_TYPES

from common.errors import ConfigError

MAX_PDO_BITS = 64
_EDS_CACHE: dict[tuple[str, int, int], Any] = {}


@dataclass(frozen=True)
class Want:
    """One object a driver asks for: (index, subindex), its field name on the host, required or not."""

    index: int
    sub: int
    field: str
    required: bool = False
    #: why the bench needs it / what is lost without it (the note or the error says so)
    purpose: str = ""


@dataclass(frozen=True)
class Entry:
    """One mapped object: where it sits in its PDO and how to read its bits."""

    index: int
    sub: int
    field: str
    name: str
    offset: int
    bits: int
    signed: bool


@dataclass
class PdoPlan:
    """Where every wanted object goes (module doc)."""

    #: "TPDO1"... -> entries in PDO order
    tpdos: dict[str, list[Entry]] = field(default_factory=dict)
    rpdos: dict[str, list[Entry]] = field(default_factory=dict)
    #: RPDO objects written over SDO instead (not mappable in this EDS): field -> (index, sub)
    sdo: dict[str, tuple[int, int]] = field(default_factory=dict)
    #: TPDOs without an event timer in the EDS: sent on SYNC
    sync_tpdos: set[str] = field(default_factory=set)
    #: optional objects the node does not have: (want, reason)
    missing: list[tuple[Want, str]] = field(default_factory=list)
    #: required objects the node does not have (the driver refuses the node): (want, reason)
    errors: list[tuple[Want, str]] = field(default_factory=list)

    def fields(self) -> set[str]:
        """The host fields carried by the plan (PDO or SDO)."""
        out = {e.field for es in (*self.tpdos.values(), *self.rpdos.values()) for e in es}
        return out | set(self.sdo)

    def where(self, fld: str) -> str | None:
        """"TPDO1" / "RPDO2" / "SDO" for a field, None when it is not carried."""
        for name, es in (*self.tpdos.items(), *self.rpdos.items()):
            if any(e.field == fld for e in es):
                return name
        return "SDO" if fld in self.sdo else None


def object_name(od, index: int, sub: int) -> str:
    """The EDS name of an object ("Statusword"), or "" when the EDS lacks it."""
    try:
        obj = od[index]
    except KeyError:
        return ""
    if hasattr(obj, "subindices"):
        try:
            return f"{obj.name}: {obj[sub].name}" if sub else obj.name
        except KeyError:
            return ""
    return obj.name


def variable(od, index: int, sub: int):
    """The `ODVariable` of (index, sub), None when the EDS lacks it."""
    try:
        obj = od[index]
        if hasattr(obj, "subindices"):
            return obj[sub]
        return obj if sub == 0 else None
    except KeyError:
        return None


def label(index: int, sub: int) -> str:
    return f"0x{index:04X}" + (f":{sub}" if sub else "")


def _room(od, map_index: int) -> int:
    """Writable mapping entries of a PDO mapping record (0 when the mapping is fixed or absent)."""
    try:
        rec = od[map_index]
    except KeyError:
        return 0
    if not hasattr(rec, "subindices"):
        return 0
    return sum(1 for s, v in rec.subindices.items() if s > 0 and v.writable)


def _has_event_timer(od, com_index: int) -> bool:
    try:
        return bool(od[com_index][5].writable)
    except (KeyError, TypeError):
        return False


def _plan_side(od, wanted: list[Want], com_base: int, map_base: int, prefix: str, *, rx: bool,
               plan: PdoPlan) -> dict[str, list[Entry]]:
    pdos = [n for n in range(1, 513) if com_base + n - 1 in od and map_base + n - 1 in od]
    used: dict[int, list[Entry]] = {n: [] for n in pdos}
    room = {n: _room(od, map_base + n - 1) for n in pdos}
    bits = {n: 0 for n in pdos}
    for w in wanted:
        var = variable(od, w.index, w.sub)
        if var is None:
            (plan.errors if w.required else plan.missing).append((w, "not in the EDS"))
            continue
        if not var.pdo_mappable:
            if rx and var.writable:
                plan.sdo[w.field] = (w.index, w.sub)
                continue
            (plan.errors if w.required else plan.missing).append((w, "not PDO-mappable in the EDS"))
            continue
        size = len(var)
        for n in pdos:
            if len(used[n]) < room[n] and bits[n] + size <= MAX_PDO_BITS:
                used[n].append(Entry(w.index, w.sub, w.field, var.name, bits[n], size,
                                     var.data_type in SIGNED_TYPES))
                bits[n] += size
                break
        else:
            if rx and var.writable:
                plan.sdo[w.field] = (w.index, w.sub)
            else:
                (plan.errors if w.required else plan.missing).append((w, "no room left in its PDOs"))
    return {f"{prefix}{n}": es for n, es in used.items() if es}


def plan_pdos(od: Any, tx: list[Want], rx: list[Want]) -> PdoPlan:
    """Place the wanted TPDO (`tx`) and RPDO (`rx`) objects in the node's PDOs (module doc)."""
    plan = PdoPlan()
    plan.tpdos = _plan_side(od, tx, 0x1800, 0x1A00, "TPDO", rx=False, plan=plan)
    plan.rpdos = _plan_side(od, rx, 0x1400, 0x1600, "RPDO", rx=True, plan=plan)
    plan.sync_tpdos = {name for name in plan.tpdos
                       if not _has_event_timer(od, 0x1800 + int(name[4:]) - 1)}
    return plan


def load_od(eds: Path, node_id: int, where: str):
    """`canopen.import_od` of a vendor EDS (a ConfigError naming the file when it cannot be read).

    Parsed once per (file, modification time, node id): the drivers only read the dictionary."""
    try:
        key = (str(eds), eds.stat().st_mtime_ns, node_id)
        od = _EDS_CACHE.get(key)
        if od is None:
            od = _EDS_CACHE[key] = canopen.import_od(str(eds), node_id)
        return od
    except Exception as exc:  # noqa: BLE001 - the parser raises many types
        raise ConfigError(f"[{where}] eds: {str(eds)!r} cannot be loaded as an EDS: {exc}") from None
