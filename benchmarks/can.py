"""Benchmark of the CAN receive path: sustained decode + dispatch of a saturated bus.

A saturated 1 Mbit/s bus carries about 8,000 standard 8-byte frames/s. This generates
60 s of such traffic for the simulated bench's devices (4 force sensors at 1,500 Hz,
8 actuators' status at 235 Hz, 12 heartbeats at 10 Hz: 8,000 frames/s), encoded with
cantools before the clock starts, then feeds every frame through the drivers' hot path
(`CanLink.dispatch`: bench-clock stamp, dispatch table, cantools decode, DBC range
checks, device handler, state update, ring buffer, safety checks) as fast as possible:

* with no subscriber, and with one subscriber (what a recorder costs the drivers:
  one RigEvent per raw frame and per decoded state);
* the baseline: cantools' bare ``db.decode_message`` over the same frames, same run;
* for information: 10 s of the traffic through a real python-can `virtual` bus and
  `Rig.pump()` (adds python-can's queue and `recv`).

CPU share of one core at 8,000 frames/s = CPU time per frame × 8,000 (target ≤ 25 %).

    python benchmarks/can.py [--seconds 60]
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time

# this file is named can.py: keep its directory off sys.path so `import can` is python-can
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

import can  # noqa: E402
import numpy as np  # noqa: E402

from drivers.backend import HardwareBackend  # noqa: E402
from drivers.can_link import ESTOP_ID, TEMPLATE_MASK, load_dbc  # noqa: E402
from drivers.clock import VIRTUAL_EPOCH_S, VirtualClock  # noqa: E402
from drivers.config import load_sim_config  # noqa: E402
from drivers.rig import Rig  # noqa: E402

FRAMES_PER_S = 8000
FORCE_HZ = 1500.0
STATUS_HZ = 235.0
HB_HZ = 10.0
TARGET_CPU_SHARE = 0.25


class NullBus(can.BusABC):
    """Accepts every frame, receives none (the benchmark feeds dispatch directly)."""

    def __init__(self):
        super().__init__(channel="null")

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):
        return None, False


def make_traffic(seconds: float, cfg, seed: int = 1) -> list[can.Message]:
    """The frames of `seconds` of saturated traffic, in time order, encoded with cantools."""
    db = load_dbc()
    status = db.get_message_by_name("ACT_STATUS")
    force = db.get_message_by_name("FORCE_DATA")
    hb = db.get_message_by_name("HEARTBEAT")
    rng = np.random.default_rng(seed)
    events: list[tuple[float, int, bytes]] = []
    t0 = VIRTUAL_EPOCH_S
    for k, s in enumerate(cfg.force_sensors.values()):
        n = int(seconds * FORCE_HZ)
        counts = (rng.normal(0.0, 2000.0, n) + 100_000 * np.sin(np.arange(n) / 500.0)).astype(int)
        for i in range(n):
            data = force.encode({"force_counts": int(counts[i]), "force_seq": i & 0xFF, "force_overload": 0,
                                 "force_adc_error": 0, "force_tared": 0})
            events.append((t0 + (i + 0.1 * k) / FORCE_HZ, force.frame_id + s.node, data))
    for k, a in enumerate(cfg.actuators.values()):
        n = int(seconds * STATUS_HZ)
        lo, hi = a.travel_mm
        for i in range(n):
            pos = lo + (hi - lo) * (0.5 + 0.4 * np.sin(i / 300.0 + k))
            data = status.encode({"act_position": round(pos, 3), "act_velocity": 1.5, "act_current": 0.4,
                                  "act_enabled": 1, "act_homed": 1, "act_moving": 1, "act_limit_low": 0,
                                  "act_limit_high": 0, "act_fault": 0})
            events.append((t0 + (i + 0.05 * k) / STATUS_HZ, status.frame_id + a.node, data))
    nodes = [d.node for d in cfg.actuators.values()] + [d.node for d in cfg.force_sensors.values()]
    for k, node in enumerate(nodes):
        for i in range(int(seconds * HB_HZ)):
            data = hb.encode({"hb_state": 5, "hb_counter": i & 0xFF})
            events.append((t0 + (i + 0.01 * k) / HB_HZ, hb.frame_id + node, data))
    events.sort(key=lambda e: e[0])
    return [can.Message(timestamp=t, arbitration_id=fid, data=data, is_extended_id=False, is_rx=True)
            for t, fid, data in events]


def open_bench_rig(bus: can.BusABC) -> Rig:
    cfg = load_sim_config()
    cfg = type(cfg)(**{**cfg.__dict__, "imu": None, "camera": None})
    rig = Rig(cfg, backend=HardwareBackend(VirtualClock(), buses={"can0": bus}), schedule_pump=False,
              set_rates=False)
    rig.safety.enabled = False  # no heartbeat checks in the timed loop (they are not per frame)
    return rig


def time_dispatch(frames: list[can.Message], subscriber) -> tuple[float, Rig]:
    rig = open_bench_rig(NullBus())
    if subscriber is not None:
        rig.subscribe(subscriber)
    dispatch = rig.links["can0"].dispatch
    gc.collect()
    t0 = time.process_time()
    for msg in frames:
        dispatch(msg)
    dt = time.process_time() - t0
    return dt, rig


def _close(rig: Rig) -> None:
    rig.close(stop=False)
    for link in rig.links.values():
        link.bus.shutdown()


def time_bare_cantools(frames: list[can.Message]) -> float:
    db = load_dbc()
    decode = db.decode_message
    gc.collect()
    t0 = time.process_time()
    for msg in frames:
        fid = msg.arbitration_id
        decode(ESTOP_ID if fid == ESTOP_ID else fid & TEMPLATE_MASK, msg.data)
    return time.process_time() - t0


def time_virtual_bus(frames: list[can.Message]) -> float:
    channel = f"bench-can-{id(frames)}"
    rx = can.Bus(interface="virtual", channel=channel, rx_queue_size=0)
    rig = open_bench_rig(rx)
    tx = can.Bus(interface="virtual", channel=channel)
    for m in frames:  # fill the receive queue first (python-can deep-copies on send; not timed)
        tx.send(m)
    gc.collect()
    t0 = time.process_time()
    n = rig.pump()
    dt = time.process_time() - t0
    assert n == len(frames), (n, len(frames))
    rig.close(stop=False)
    tx.shutdown()
    rx.shutdown()
    return dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds of bus traffic (default 60)")
    args = ap.parse_args(argv)
    cfg = load_sim_config()
    t_gen = time.perf_counter()
    frames = make_traffic(args.seconds, cfg)
    n = len(frames)
    print(f"traffic: {n} frames = {args.seconds:g} s at {n / args.seconds:.0f} frames/s "
          f"(generated in {time.perf_counter() - t_gen:.1f} s)")

    bare = time_bare_cantools(frames)
    plain, rig = time_dispatch(frames, None)
    stats = rig.links["can0"].stats
    ok_states = (rig.loadcells["tip"].state is not None and stats.protocol_errors == 0
                 and stats.rx == n and not rig.faults)
    _close(rig)
    counter = [0]

    def recorder_like(ev):
        counter[0] += 1

    subscribed, rig = time_dispatch(frames, recorder_like)
    _close(rig)
    vb_n = min(n, int(10 * FRAMES_PER_S))
    vbus = time_virtual_bus(frames[:vb_n])

    def report(label, dt, count):
        per = dt / count
        share = per * FRAMES_PER_S
        print(f"{label:<44} {count / dt:>10,.0f} frames/s  {per * 1e6:6.2f} us/frame  "
              f"CPU at 8,000 frames/s: {share * 100:5.1f} % of one core")
        return share

    print()
    report("cantools db.decode_message (baseline)", bare, n)
    share = report("drivers decode + dispatch", plain, n)
    share_sub = report("drivers decode + dispatch + 1 subscriber", subscribed, n)
    report(f"python-can virtual bus + Rig.pump ({vb_n / FRAMES_PER_S:g} s)", vbus, vb_n)
    print()
    print(f"ratio drivers / bare cantools rate: {bare / plain:.2f} "
          f"(with a subscriber: {bare / subscribed:.2f})")
    print(f"events delivered to the subscriber: {counter[0]} ({counter[0] / n:.2f} per frame)")
    verdict = share <= TARGET_CPU_SHARE and share_sub <= TARGET_CPU_SHARE and ok_states
    print(f"target <= {TARGET_CPU_SHARE * 100:.0f} % of one core at {FRAMES_PER_S} frames/s: "
          f"{'PASS' if verdict else 'FAIL'} ({share * 100:.1f} %, with a subscriber {share_sub * 100:.1f} %)")
    return 0 if verdict else 1


if __name__ == "__main__":
    sys.exit(main())
