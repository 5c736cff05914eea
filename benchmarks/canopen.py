"""Benchmark of the CANopen receive path: three CiA 402 drives at 1 kHz PDO rate plus two
CiA 404 amplifiers at 500 Hz, decoded and dispatched by the drivers (target ≤ 25 % of one core).

Traffic per second: 3 drives × (TPDO 1 + TPDO 2) × 1,000 Hz + 2 amplifiers × TPDO 1 × 500 Hz + 5
heartbeats × 10 Hz = 7,050 frames/s. The host rig is opened against the emulated nodes (start-up: NMT,
SDO configuration, PDO mapping read back), then the frames — encoded with the `canopen` package's own PDO
maps before the clock starts — go through `CanLink.dispatch` as fast as possible (bench-clock stamp, the
raw "can" event, `canopen.Network.notify`, PDO decode, 402 state decode, `ActuatorState` / `ForceState`,
soft-limit and overload checks), with no subscriber and with one (what a recorder costs).

Baseline, same run: the same information on the bench protocol (`drivers/bench.dbc`): three actuators'
ACT_STATUS at 1 kHz and two force sensors' FORCE_DATA at 500 Hz through the same `CanLink.dispatch`
(4,050 frames/s: one status frame per sample instead of two TPDOs). Printed: CPU share of one core of
each, and the ratio CANopen / bench protocol per sample period.

    python benchmarks/canopen.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import sys
import time
import tomllib

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [
    p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE
]  # `import canopen`: the package

import can  # noqa: E402

from drivers.backend import HardwareBackend  # noqa: E402
from drivers.can_link import load_dbc  # noqa: E402
from drivers.clock import VIRTUAL_EPOCH_S, VirtualClock  # noqa: E402
from drivers.config import parse_config  # noqa: E402
from drivers.rig import Rig  # noqa: E402
from drivers.sim.bench import open_sim_rig  # noqa: E402

DRIVE_HZ, AMP_HZ, HB_HZ = 1000.0, 500.0, 10.0
TARGET_CPU_SHARE = 0.25


def _config(protocol: bool) -> str:
    text = '[safety]\nheartbeat_timeout_s = 0.5\n[buses.can0]\ninterface = "virtual"\nchannel = "bm"\n'
    for i in range(3):
        text += (
            f"[actuators.d{i}]\nnode = {i + 1}\ntravel_mm = [0.0, 600.0]\nmax_speed_mm_s = 20.0\n"
            f"max_accel_mm_s2 = 200.0\nstatus_rate_hz = {DRIVE_HZ}\nheartbeat_timeout_s = 0.5\n"
        )
        if protocol:
            text += 'protocol = "cia402"\ncounts_per_mm = 1600\n'
    for i in range(2):
        gain = (
            'protocol = "canopen-ai"\nforce_per_count_n = 1e-5\n' if protocol else "gain_n_per_count = 1e-5\n"
        )
        text += f"[loadcells.a{i}]\nnode = {17 + i}\n{gain}overload_n = 60.0\nrate_hz = {AMP_HZ}\n"
    return text + "[sim]\nseed = 1\n"


def canopen_rig():
    cfg = parse_config(tomllib.loads(_config(True)), source="<benchmark>")
    rig = open_sim_rig(cfg, fixture="none")  # start-up against the emulated nodes
    rig.safety.enabled = False
    return rig


def canopen_traffic(rig, seconds: float) -> list[can.Message]:
    events = []
    t0 = VIRTUAL_EPOCH_S
    for k, a in enumerate(rig.actuators.values()):
        n = int(seconds * DRIVE_HZ)
        for i in range(n):
            t = t0 + (i + 0.1 * k) / DRIVE_HZ
            pos = a.config.counts(300.0 + 200.0 * math.sin(i / 300.0 + k))
            t1, t2 = a.co.tpdo.map[1], a.co.tpdo.map[2]  # the mapping the generic EDS is given
            t2.map[0].raw, t2.map[1].raw = 16000, 0
            events.append((t, t2.cob_id, bytes(t2.data)))
            t1.map[0].raw, t1.map[1].raw, t1.map[2].raw = 0x1637, pos, 120
            events.append((t + 1e-5, t1.cob_id, bytes(t1.data)))
    for k, f in enumerate(rig.loadcells.values()):
        for i in range(int(seconds * AMP_HZ)):
            ft1 = f.co.tpdo.map[1]
            ft1.map[0].raw, ft1.map[1].raw = int(100_000 * math.sin(i / 500.0)) + (i * 7919) % 4001, 0
            events.append((t0 + (i + 0.3 * k) / AMP_HZ, ft1.cob_id, bytes(ft1.data)))
    nodes = [a.node for a in rig.actuators.values()] + [f.node for f in rig.loadcells.values()]
    for k, node in enumerate(nodes):
        for i in range(int(seconds * HB_HZ)):
            events.append((t0 + (i + 0.01 * k) / HB_HZ, 0x700 + node, b"\x05"))
    events.sort(key=lambda e: e[0])
    return [
        can.Message(timestamp=t, arbitration_id=fid, data=d, is_extended_id=False, is_rx=True)
        for t, fid, d in events
    ]


class NullBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="null")

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):
        return None, False


def bench_rig():
    cfg = parse_config(tomllib.loads(_config(False)), source="<benchmark>")
    rig = Rig(cfg, backend=HardwareBackend(VirtualClock(), buses={"can0": NullBus()}), schedule_pump=False,
              set_rates=False)
    rig.safety.enabled = False
    return rig


def bench_traffic(rig, seconds: float) -> list[can.Message]:
    db = load_dbc()
    status, force, hb = (db.get_message_by_name(n) for n in ("ACT_STATUS", "FORCE_DATA", "HEARTBEAT"))
    events = []
    t0 = VIRTUAL_EPOCH_S
    for k, a in enumerate(rig.actuators.values()):
        for i in range(int(seconds * DRIVE_HZ)):
            data = status.encode(
                {
                    "act_position": round(300.0 + 200.0 * math.sin(i / 300.0 + k), 3),
                    "act_velocity": 10.0,
                    "act_current": 0.24,
                    "act_enabled": 1,
                    "act_homed": 1,
                    "act_moving": 1,
                    "act_limit_low": 0,
                    "act_limit_high": 0,
                    "act_fault": 0,
                }
            )
            events.append((t0 + (i + 0.1 * k) / DRIVE_HZ, status.frame_id + a.node, data))
    for k, f in enumerate(rig.loadcells.values()):
        for i in range(int(seconds * AMP_HZ)):
            data = force.encode(
                {
                    "force_counts": int(100_000 * math.sin(i / 500.0)) + (i * 7919) % 4001,
                    "force_seq": i & 0xFF,
                    "force_overload": 0,
                    "force_adc_error": 0,
                    "force_tared": 0,
                }
            )
            events.append((t0 + (i + 0.3 * k) / AMP_HZ, force.frame_id + f.node, data))
    nodes = [a.node for a in rig.actuators.values()] + [f.node for f in rig.loadcells.values()]
    for k, node in enumerate(nodes):
        for i in range(int(seconds * HB_HZ)):
            events.append(
                (
                    t0 + (i + 0.01 * k) / HB_HZ,
                    hb.frame_id + node,
                    hb.encode({"hb_state": 5, "hb_counter": i & 0xFF}),
                )
            )
    events.sort(key=lambda e: e[0])
    return [
        can.Message(timestamp=t, arbitration_id=fid, data=d, is_extended_id=False, is_rx=True)
        for t, fid, d in events
    ]


def time_dispatch(rig, frames, subscriber=None) -> float:
    unsub = rig.subscribe(subscriber) if subscriber is not None else None
    dispatch = rig.links["can0"].dispatch
    gc.collect()
    t0 = time.process_time()
    for msg in frames:
        dispatch(msg)
    dt = time.process_time() - t0
    if unsub is not None:
        unsub()
    return dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="seconds of bus traffic (default 20)")
    args = ap.parse_args(argv)
    s = args.seconds
    co = canopen_rig()
    co_frames = canopen_traffic(co, s)
    bp = bench_rig()
    bp_frames = bench_traffic(bp, s)
    print(
        f"CANopen traffic: {len(co_frames)} frames = {s:g} s at {len(co_frames) / s:.0f} frames/s; "
        f"bench protocol: {len(bp_frames) / s:.0f} frames/s (same samples)"
    )

    def sink(ev):
        pass

    co_plain = time_dispatch(co, co_frames)
    link = co.links["can0"].stats
    ok = (
        link.protocol_errors == 0
        and link.handler_errors == 0
        and link.unknown == 0
        and co.actuators["d0"].state is not None
        and co.loadcells["a0"].state is not None
        and co.actuators["d0"].status_count == int(s * DRIVE_HZ)
    )
    co_sub = time_dispatch(co, co_frames, sink)
    bp_plain = time_dispatch(bp, bp_frames)
    bp_sub = time_dispatch(bp, bp_frames, sink)
    co.close(stop=False)
    bp.close(stop=False)
    bp.links["can0"].bus.shutdown()

    def report(label, dt, n):
        share = dt / s
        print(
            f"{label:<46} {n / dt:>9,.0f} frames/s  {dt / n * 1e6:6.2f} us/frame  "
            f"CPU: {share * 100:5.1f} % of one core"
        )
        return share

    print()
    share = report("CANopen decode + dispatch", co_plain, len(co_frames))
    share_sub = report("CANopen decode + dispatch + 1 subscriber", co_sub, len(co_frames))
    base = report("bench protocol decode + dispatch (baseline)", bp_plain, len(bp_frames))
    base_sub = report("bench protocol + 1 subscriber", bp_sub, len(bp_frames))
    print()
    print(
        f"ratio CANopen / bench protocol CPU for the same samples: {share / base:.2f} "
        f"(with a subscriber: {share_sub / base_sub:.2f})"
    )
    verdict = ok and share <= TARGET_CPU_SHARE and share_sub <= TARGET_CPU_SHARE
    print(
        f"target <= {TARGET_CPU_SHARE * 100:.0f} % of one core: {'PASS' if verdict else 'FAIL'} "
        f"({share * 100:.1f} %, with a subscriber {share_sub * 100:.1f} %; every frame decoded: {ok})"
    )
    return 0 if verdict else 1


if __name__ == "__main__":
    sys.exit(main())
