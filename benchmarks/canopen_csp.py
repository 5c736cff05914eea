"""Benchmark of cyclic synchronous position (CSP): the host's SYNC period jitter and a CSP drive's following
error over a move, at 1 kHz and 250 Hz.

One CiA 402 drive (generic EDS, ``mode = "csp"``, homing method 37: position 0 where it is, following error
window 5 mm) moves 40 mm at 10 mm/s (200 mm/s²). Per SYNC rate:

* **virtual time** (the simulated bench, `open_sim_rig`): the SYNC intervals as the drive sees them and the
  drive's following error 0x60F4 at every SYNC. The clock's periods are exact: this is the ideal SYNC, the
  baseline of the following error.
* **wall clock through python-can's udp_multicast interface**: the host `Rig` (threads, `WallClock`) on a
  multicast group of its own, the same emulated drive served in another process on that group, stepped by
  its own 1 kHz loop on the wall clock (a drive on a real bus: host and drive do not share a clock).
  Measured at the drive: the arrival interval of every SYNC, and its following error at every SYNC.
  Baseline of the jitter, same run, same receiver, same time: python-can's own periodic sender
  (`send_periodic`, a thread of its own in the host process) sending a frame at the same period during the
  move.

Printed: jitter |interval − period| p50 / p99 / max (µs) of the bench's SYNC producer and of
`send_periodic` and their ratio; following error max / RMS (µm) over the move in wall clock and with the
ideal SYNC, their ratio, and the ratio to one cycle's travel at the move's speed (v·T). The machine is
shared: wall-clock figures vary with its load (printed).

    python benchmarks/canopen_csp.py [--rates 1000,250]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import random
import sys
import time
import tomllib

_HERE = os.path.dirname(os.path.abspath(__file__))
# `import canopen`: the package, not this directory's canopen.py
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

import can  # noqa: E402
import numpy as np  # noqa: E402

from drivers.config import parse_config  # noqa: E402
from drivers.rig import Rig  # noqa: E402
from drivers.sim.bench import SimBench, open_sim_rig  # noqa: E402

NODE, HOST_NODE = 5, 127
MOVE_MM, SPEED_MM_S = 40.0, 10.0
BASELINE_ID = 0x070  # an unused COB-ID: python-can's periodic sender, the jitter baseline
SERVO_HZ = 1000.0  # the served drive's own loop (wall clock)
#: the following error window (0x6065, and the host's check of 0x60F4): wide, so that the error is measured
#: rather than faulted on (a loaded machine delays SYNCs by tens of ms)
FE_WINDOW_MM = 5.0


def config_text(period_ms: float, bus: str) -> str:
    return f"""
[bench]
name = "csp-benchmark"
host_node = {HOST_NODE}
[safety]
heartbeat_timeout_s = 0.5
[buses.can0]
{bus}
sync_period_ms = {period_ms}
[actuators.x]
protocol = "cia402"
mode = "csp"
node_id = {NODE}
travel_mm = [0.0, 100.0]
max_speed_mm_s = 20.0
max_accel_mm_s2 = 200.0
lead_mm = 2.0
encoder_counts_per_rev = 4096
homing_method = 37
following_error_mm = {FE_WINDOW_MM}
status_rate_hz = {min(1000.0 / period_ms, 250.0)}
[sim]
seed = 1
"""


def jitter_us(times: list[float], period_s: float) -> tuple[float, float, float]:
    """p50 / p99 / max of |interval − period| (µs)."""
    d = np.abs(np.diff(np.asarray(times)) - period_s) * 1e6
    return float(np.percentile(d, 50)), float(np.percentile(d, 99)), float(d.max())


def fe_um(fe_mm: list[float]) -> tuple[float, float]:
    """max |following error| and RMS (µm)."""
    a = np.asarray(fe_mm) * 1000.0
    return float(np.abs(a).max()), float(math.sqrt(float(np.mean(a * a))))


def move(rig, seconds_after: float = 0.3, during=None) -> None:
    """Enable, home, the move, `seconds_after` at rest; `during()` just before the move starts."""
    a = rig.actuators["x"]
    assert rig.wait_until(lambda: a.state is not None, 2.0), "no status from the drive"
    a.enable()
    assert rig.wait_until(lambda: a.state.enabled, 2.0), f"not enabled: {a.ds402}"
    a.home()
    assert rig.wait_until(lambda: a.state.homed and a.idle(), 5.0), "not homed"
    if during is not None:
        during()
    a.move_to(MOVE_MM, SPEED_MM_S)
    assert rig.wait_until(lambda: a.at_target(0.01), MOVE_MM / SPEED_MM_S + 3.0), "target not reached"
    rig.wait_until(lambda: False, seconds_after)


# ------------------------------------------------------------------ virtual time (the ideal SYNC)
def virtual_run(period_ms: float) -> dict:
    rig = open_sim_rig(parse_config(tomllib.loads(config_text(period_ms, 'interface = "virtual"')),
                                    source="<csp benchmark>"), fixture="none")
    fw = rig.sim.bench.fw.actuators["x"]
    syncs: list[float] = []
    fes: list[float] = []
    on_sync = fw.on_sync

    def probe(t_s, due):
        on_sync(t_s, due)
        syncs.append(t_s)
        if fw.mode == "csp":
            fes.append(fw.following_error_mm)

    fw.on_sync = probe
    try:
        move(rig)
    finally:
        rig.close()
    return {"syncs": syncs, "fe": fes}


# ------------------------------------------------------------------ wall clock over udp_multicast
def serve(text: str, group: str, port: int, seconds: float, ready, out) -> None:
    """The drive in its own process on the multicast group: host frames in as they arrive (stamped on
    arrival), its servo every 1 / SERVO_HZ on the wall clock; at the end: SYNC and baseline arrival times
    and the following error at every SYNC."""
    cfg = parse_config(tomllib.loads(text), source="<csp benchmark drive>")
    bench = SimBench(cfg)
    fw = bench.fw.actuators["x"]
    bus = can.Bus(interface="udp_multicast", channel=group, port=port)
    own = {0x080 + NODE, 0x180 + NODE, 0x280 + NODE, 0x380 + NODE, 0x480 + NODE, 0x580 + NODE, 0x700 + NODE}

    def tx(msg: can.Message) -> None:
        bus.send(msg)

    fw.tx = tx
    syncs: list[float] = []
    base: list[float] = []
    fes: list[float] = []
    step = 1.0 / SERVO_HZ
    t0 = time.time()
    fw.slave.now = t0
    fw.service(t0, 0.0)
    last = t0
    next_t = t0 + step
    end = t0 + seconds
    ready.set()
    while True:
        now = time.time()
        if now >= end:
            break
        msg = bus.recv(timeout=max(0.0, next_t - now))
        t = time.time()
        if msg is not None and msg.arbitration_id not in own:
            msg.timestamp = t
            fid = msg.arbitration_id
            if fid == BASELINE_ID:
                base.append(t)
            elif fid == 0x700 + HOST_NODE and len(msg.data) == 1:
                fw.on_host_heartbeat({"hb_state": msg.data[0]}, t)
            else:
                fw.slave.on_host_frame(msg)
                if fid == 0x080:
                    syncs.append(t)
                    if fw.mode == "csp":
                        fes.append(fw.following_error_mm)
            last = max(last, fw.last_service_s or last)
        if t >= next_t:
            fw.service(t, t - last)
            last = t
            next_t += step
            if next_t < t:
                next_t = t + step
    bus.shutdown()
    out.send({"syncs": syncs, "base": base, "fe": fes})
    out.close()


def wall_run(period_ms: float) -> dict:
    group = f"239.77.{random.randint(1, 254)}.{random.randint(1, 254)}"
    port = random.randint(20000, 60000)
    filters = ", ".join(f"{{can_id = {i}, can_mask = 2047}}" for i in
                        (0x080 + NODE, 0x180 + NODE, 0x280 + NODE, 0x380 + NODE, 0x580 + NODE, 0x700 + NODE))
    text = config_text(period_ms, f'interface = "udp_multicast"\nchannel = "{group}"\nport = {port}\n'
                                  f"can_filters = [{filters}]")
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    rx, txp = ctx.Pipe(duplex=False)
    total = MOVE_MM / SPEED_MM_S + 10.0
    proc = ctx.Process(target=serve, args=(text, group, port, total, ready, txp), daemon=True)
    proc.start()
    try:
        if not ready.wait(60.0):
            raise RuntimeError("the served drive did not start")
        rig = Rig(parse_config(tomllib.loads(text), source="<csp benchmark host>"))
        # baseline: python-can's periodic sender at the same period, to the same receiver, during the move
        bus = can.Bus(interface="udp_multicast", channel=group, port=port)
        frame = can.Message(arbitration_id=BASELINE_ID, data=b"", is_extended_id=False)
        tasks = []
        try:
            move(rig, during=lambda: tasks.append(bus.send_periodic(frame, period_ms / 1000.0)))
            for task in tasks:
                task.stop()
            sync = rig.actuators["x"].net.sync_producer
            skipped = sync.skipped if sync is not None else -1
        finally:
            rig.close()
            bus.shutdown()
        if not rx.poll(total + 30.0):
            raise RuntimeError("the served drive sent no results")
        res = rx.recv()
    finally:
        proc.join(timeout=total + 30.0)
        if proc.is_alive():
            proc.kill()
    res["skipped"] = skipped
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="1000,250", help="SYNC rates (Hz), comma-separated")
    args = ap.parse_args(argv)
    print(f"CSP benchmark: one drive, {MOVE_MM:g} mm at {SPEED_MM_S:g} mm/s, 200 mm/s^2; load "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for hz in (float(r) for r in args.rates.split(",")):
        period_ms = 1000.0 / hz
        T = period_ms / 1000.0
        v = virtual_run(period_ms)
        w = wall_run(period_ms)
        vj, wj, bj = jitter_us(v["syncs"], T), jitter_us(w["syncs"], T), jitter_us(w["base"], T)
        vf, wf = fe_um(v["fe"]), fe_um(w["fe"])
        print(f"\nSYNC {hz:g} Hz ({period_ms:g} ms): {len(w['syncs'])} SYNCs in wall clock "
              f"({w['skipped']} cycles skipped by the producer), {len(w['base'])} baseline frames")
        print(f"  jitter |dt - T| p50 / p99 / max (us): virtual time {vj[0]:.2f} / {vj[1]:.2f} / {vj[2]:.2f}"
              " (exact periods: the ideal SYNC)")
        print(f"    wall clock, udp_multicast: bench SYNC producer {wj[0]:.0f} / {wj[1]:.0f} / {wj[2]:.0f}; "
              f"python-can send_periodic {bj[0]:.0f} / {bj[1]:.0f} / {bj[2]:.0f}; ratio producer / "
              f"send_periodic p99 {wj[1] / max(bj[1], 1e-9):.2f}, max {wj[2] / max(bj[2], 1e-9):.2f}")
        print(f"  following error max / RMS (um): ideal SYNC {vf[0]:.3f} / {vf[1]:.3f}; wall clock "
              f"{wf[0]:.1f} / {wf[1]:.1f}; ratio wall / ideal max {wf[0] / max(vf[0], 1e-9):.0f}, "
              f"RMS {wf[1] / max(vf[1], 1e-9):.0f}; wall max / one cycle's travel "
              f"({SPEED_MM_S * T * 1000:.0f} um) {wf[0] / (SPEED_MM_S * T * 1000):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
