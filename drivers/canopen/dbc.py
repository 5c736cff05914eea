"""CANopen nodes in a DBC: their PDOs by their mapping, scaled to the bench's units, never bench.dbc's ids.

A node's *record* (what the log's metadata keeps of it, `CanopenNode.log_record`, or planned from the config
and its EDS for `bench dbc`, `planned_record`) lists its PDOs (COB-ID, transmission, the mapped objects and
their bits) and the factor of every field: positions in mm (``sign / counts_per_mm``), velocities in mm/s,
the current in A (‰ of the rated current), the amplifier's process value in N (``gain_n_per_count``,
``offset_n``: the recorded ``raw_n``). `dbc_messages` makes one cantools message per PDO
(``TPDO1_actuator_<device>``, signals ``statusword``, ``position_mm``...), its heartbeat (1 byte,
the NMT state) and
its EMCY, so `cantools decode` of a CiA 402 log decodes every PDO to the values the drivers recorded.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import cantools
from cantools.database.conversion import BaseConversion

from drivers.canopen.mapping import load_od, plan_pdos
from drivers.canopen.objects import RX_WANTS, TX_WANTS, tx_wants
from drivers.protocol import cia301_heartbeat


def _ident(name: str) -> str:
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return out if out and not out[0].isdigit() else f"_{out}"


def scales(config: Any, rated_current_a: float | None = None) -> dict[str, list]:
    """field -> [signal name, factor, offset, unit]: how the drivers turn each mapped field into units."""
    if config.family == "force":
        return {"process_value": ["raw_n", config.gain_n_per_count, config.offset_n, "N"],
                "ai_status": ["ai_status", 1, 0, ""]}
    mm, mm_s = config.mm_per_count, config.mm_s_per_unit
    rated = rated_current_a or config.rated_current_a or 1.0
    return {
        "statusword": ["statusword", 1, 0, ""],
        "position_actual": ["position_mm", mm, 0, "mm"],
        "current_actual": ["current_a", rated / 1000.0, 0, "A"],
        "velocity_actual": ["velocity_mm_s", mm_s, 0, "mm/s"],
        "digital_inputs": ["digital_inputs", 1, 0, ""],
        "controlword": ["controlword", 1, 0, ""],
        "target_position": ["target_position_mm", mm, 0, "mm"],
        "mode": ["mode", 1, 0, ""],
        "target_velocity": ["target_velocity_mm_s", mm_s, 0, "mm/s"],
        "profile_velocity": ["profile_velocity_mm_s", abs(mm_s), 0, "mm/s"],
    }


def entry_dict(e) -> dict[str, Any]:
    return {"index": e.index, "sub": e.sub, "field": e.field, "name": e.name, "offset": e.offset,
            "bits": e.bits, "signed": e.signed}


def planned_record(config: Any) -> dict[str, Any]:
    """The record of a configured node before it is opened: the PDOs its driver would map (from its EDS),
    at the default COB-IDs (0x180 / 0x200 + 0x100·(n-1) + node)."""
    od = load_od(Path(config.eds), config.node, config.name)
    if config.family == "force":
        plan = plan_pdos(od, tx_wants(config), [])
        rated = None
    else:
        plan = plan_pdos(od, TX_WANTS, RX_WANTS)
        rated = None
        try:
            default = od[0x6075].default
            rated = default / 1000.0 if default else None
        except KeyError:
            pass
    pdos = []
    for side, base in (("TPDO", 0x180), ("RPDO", 0x200)):
        planned = plan.tpdos if side == "TPDO" else plan.rpdos
        for name, entries in planned.items():
            n = int(name[4:])
            pdos.append({"name": name, "cob_id": base + 0x100 * (n - 1) + config.node,
                         "entries": [entry_dict(e) for e in entries]})
    return {"protocol": config.protocol, "bus": config.bus, "node": config.node, "pdos": pdos,
            "scales": scales(config, rated), "planned": True}


def dbc_messages(config: Any, templates: dict, record: dict | None = None) -> list:
    """The DBC messages of one CANopen node: its PDOs (from `record`, else planned), heartbeat and EMCY."""
    rec = record if record is not None else planned_record(config)
    dev = _ident(config.name)
    sc = rec.get("scales") or scales(config)
    out = []
    for pdo in rec["pdos"]:
        signals = []
        for e in pdo["entries"]:
            sig, factor, offset, unit = sc.get(e["field"], [e["field"], 1, 0, ""])
            signals.append(cantools.database.can.Signal(
                sig, e["offset"], e["bits"], "little_endian", bool(e["signed"]),
                conversion=BaseConversion.factory(scale=factor, offset=offset), unit=unit or None,
                comment=f"0x{e['index']:04X}:{e['sub']} {e['name']}"))
        length = max(1, math.ceil(sum(e["bits"] for e in pdo["entries"]) / 8))
        timer = pdo.get("event_timer_ms")
        out.append(cantools.database.can.Message(
            pdo["cob_id"], f"{pdo['name']}_{config.family}_{dev}", length, signals,
            comment=f"{pdo['name']} of {config.family} {config.name!r} (CANopen node {config.node})",
            cycle_time=timer or None, strict=True))
    out.append(cia301_heartbeat(config.node, f"HEARTBEAT_{config.family}_{dev}",
                                f"CiA 301 heartbeat of CANopen node {config.node} ({config.name!r})"))
    out.append(cantools.database.can.Message(0x080 + config.node, f"EMCY_{config.family}_{dev}", 8, [
        cantools.database.can.Signal("error_code", 0, 16),
        cantools.database.can.Signal("error_register", 16, 8),
        cantools.database.can.Signal("manufacturer_error", 24, 40),
    ], comment=f"EMCY of CANopen node {config.node} ({config.name!r})"))
    return out
