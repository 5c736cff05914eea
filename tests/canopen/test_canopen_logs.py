"""A CiA 402 log decodes on its own: the start-up and the final quick stop are in it, the PDO mapping each
node was given, and a DBC (attached) from that mapping that `cantools decode` reads to the recorded values."""

from __future__ import annotations

import re
import subprocess
import sys

import cantools
import pytest

from bench.record import open_log
from bench.running.runner import run_experiment
from drivers.config import DRIVERS_DIR, load_config
from drivers.protocol import node_database

CANOPEN = str(DRIVERS_DIR / "bench.cia402.sim.toml")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("co")
    res = run_experiment("spring-calibration", sim=True, config=CANOPEN, seed=7, out_dir=out,
                         overrides={"points": 3, "settle_s": 0.1, "capture_s": 0.1}, progress=False,
                         print_fn=lambda *a: None)
    log = open_log(res.log_path)
    yield log
    log.close()


def frames(log, direction):
    return list(log.can_frames(directions=(direction,)))


def test_the_start_up_and_the_close_are_recorded(run):
    cfg = run.metadata["bench_config"]
    node = cfg["actuators"]["spring"]["node"]
    tx, rx = frames(run, "tx"), frames(run, "rx")
    first_state = next(iter(run.messages("/actuators/spring/state"))).t_s
    nmt_reset = [m for m in tx if m.arbitration_id == 0 and bytes(m.data) == bytes([0x82, node])]
    boot_up = [m for m in rx if m.arbitration_id == 0x700 + node and bytes(m.data) == b"\x00"]
    identity = [m for m in tx if m.arbitration_id == 0x600 + node and m.data[0] == 0x40
                and m.data[1:4] == bytes([0x18, 0x10, 1])]  # SDO upload 0x1018:1
    assert nmt_reset and boot_up and identity
    assert nmt_reset[0].timestamp <= boot_up[0].timestamp <= identity[0].timestamp <= first_state
    # the last command to the drive is the QUICK STOP of the rig's close (controlword 0x0002 in RPDO 1)
    rpdo1 = [m for m in tx if m.arbitration_id == 0x200 + node]
    assert rpdo1[-1].data[0] & 0x0F == 0x02 and rpdo1[-1].data[1] == 0
    events = [m.data.get("text", "") for m in run.messages("/events")]
    assert not any("were not kept" in e for e in events)


def test_the_pdo_mapping_as_read_back_is_recorded(run):
    rec = run.metadata["devices"]["actuators.spring"]
    pdos = {p["name"]: p for p in rec["pdos"]}
    tpdo1 = [(e["index"], e["sub"]) for e in pdos["TPDO1"]["entries"]]
    assert tpdo1 == [(0x6041, 0), (0x6064, 0), (0x6078, 0)]
    assert pdos["TPDO1"]["cob_id"] == 0x180 + rec["node"] and pdos["TPDO1"]["event_timer_ms"] == 10
    assert run.metadata["devices"]["loadcells.spring_cell"]["pdos"][0]["entries"][0]["index"] == 0x9130


def _decode_with_cantools_cli(dbc_path, frames_):
    lines = "".join(f"({m.timestamp:.6f}) can0 {m.arbitration_id:03X}#{bytes(m.data).hex().upper()}\n"
                    for m in frames_)
    out = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(dbc_path)],
                         input=lines, capture_output=True, text=True, timeout=60, check=True).stdout
    decoded = []
    for line in out.splitlines():
        m = re.match(r"\((\d+\.\d+)\) \S+ ([0-9A-F]+)#\S* :: (\w+)\((.*)\)$", line.strip())
        if m is None:
            decoded.append(None)
            continue
        values = dict(re.findall(r"(\w+): ([-\d.e+]+)", m.group(4)))
        decoded.append((float(m.group(1)), m.group(3), {k: float(v) for k, v in values.items()}))
    return decoded


def test_cantools_decode_of_the_log_gives_the_recorded_values(run, tmp_path):
    dbc = tmp_path / "bench-nodes.dbc"
    dbc.write_bytes(run.attachments["bench-nodes.dbc"])
    db = cantools.database.load_file(str(dbc))
    assert not [m.name for m in db.messages if m.name.startswith(("ACT_", "FORCE_"))]  # no bench ids
    cfg = run.metadata["bench_config"]
    act_node, lc_node = cfg["actuators"]["spring"]["node"], cfg["loadcells"]["spring_cell"]["node"]
    pdo_ids = {0x180 + act_node, 0x280 + act_node, 0x180 + lc_node}
    rx = [m for m in frames(run, "rx") if m.arbitration_id in pdo_ids][-400:]
    decoded = _decode_with_cantools_cli(dbc, rx)
    assert all(d is not None for d in decoded)  # every PDO decoded
    start = rx[0].timestamp
    states = {round(m.t_s, 6): m.data for m in run.messages("/actuators/spring/state", start_s=start)}
    forces = {round(m.t_s, 6): m.data for m in run.messages("/loadcells/spring_cell", start_s=start)}
    n_pos = n_force = 0
    for t, name, values in decoded:
        key = round(t, 6)
        if name == "TPDO1_actuator_spring":
            st = states[key]
            assert values["position_mm"] == pytest.approx(st["position_mm"], rel=1e-9, abs=1e-9)
            assert values["current_a"] == pytest.approx(st["current_a"], rel=1e-9, abs=1e-9)
            n_pos += 1
        elif name == "TPDO1_force_spring_cell":
            fs = forces[key]
            assert values["raw_n"] == pytest.approx(fs["raw_n"], rel=1e-9, abs=1e-12)
            n_force += 1
    assert n_pos > 10 and n_force > 10


def test_bench_dbc_describes_the_same_messages_as_the_log(run):
    """`bench dbc --config` writes every device of the config, a log's DBC those of its run: for the
    devices of the run both are the same messages at the same ids, with the same signals."""
    attached = cantools.database.load_string(run.attachments["bench-nodes.dbc"].decode(), strict=True)
    full = node_database(load_config(CANOPEN))
    by_id = {m.frame_id: m for m in full.messages}
    for m in attached.messages:
        assert m.name == by_id[m.frame_id].name
        assert [s.name for s in m.signals] == [s.name for s in by_id[m.frame_id].signals]
        ref = by_id[m.frame_id].signals
        assert [(s.scale, s.offset) for s in m.signals] == [(s.scale, s.offset) for s in ref]
