"""Benchmark of the simulated bench: 60 s of virtual time with the full sim config.

Runs `open_sim_rig` on drivers/bench.sim.toml (8 actuators at 100 Hz, 4 force
sensors at 500 Hz, heartbeats at 10 Hz, the MAVLink IMU at 50+50+1 Hz), homes
every actuator and keeps some moving, with the drivers decoding every frame
(and, with --subscriber, a subscriber receiving every RigEvent, as the recorder
does). Prints the real-time factor (virtual s / wall s), CAN frames/s, and the
ratio to a bare python-can virtual-bus send/recv loop of the same frame count
measured in the same run.

    .venv/bin/python benchmarks/sim.py [--seconds 60] [--devices all|mounted] [--fixture spring]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

# benchmarks/*.py are named like the packages (vision.py, ...): keep this directory off sys.path
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]

import can  # noqa: E402


def bare_virtual_bus(n_frames: int) -> float:
    """Wall seconds for n_frames send + recv on two python-can virtual buses (fresh Message each)."""
    tx = can.Bus(interface="virtual", channel="bench-baseline", preserve_timestamps=True)
    rx = can.Bus(interface="virtual", channel="bench-baseline", preserve_timestamps=True)
    data = bytes(8)
    t0 = time.perf_counter()
    for i in range(n_frames):
        tx.send(can.Message(arbitration_id=0x281, data=data, is_extended_id=False, timestamp=float(i)))
        rx.recv(0.0)
    dt = time.perf_counter() - t0
    tx.shutdown()
    rx.shutdown()
    return dt


def run_sim(seconds: float, devices: str, fixture: str | None, subscriber: bool) -> dict:
    from drivers.sim.bench import SimOptions, open_sim_rig

    opts = SimOptions(seed=1, fixture=fixture or "none", devices=devices)
    rig = open_sim_rig(options=opts)
    events = [0]
    if subscriber:
        def count(ev):
            events[0] += 1
        rig.subscribe(count)
    bench = rig.sim.bench
    t_wall0, t_cpu0 = time.perf_counter(), time.process_time()
    v0 = rig.clock.now()
    rig.wait(0.1)
    names = [n for n, fw in bench.fw.actuators.items() if not fw.quiet]
    for n in names:
        rig.actuators[n].enable()
    rig.wait(0.05)
    for n in names:
        rig.actuators[n].home()
    rig.wait_until(lambda: all(rig.actuators[n].state.homed for n in names), 60.0)
    # keep the actuators busy: back-and-forth moves over a quarter of their travel
    k = 0
    while rig.clock.now() - v0 < seconds:
        for i, n in enumerate(names):
            a = rig.actuators[n]
            if a.idle():
                lo, hi = a.limits_mm
                target = lo + (0.05 + 0.2 * ((k + i) % 2)) * (hi - lo)
                a.move_to(target, 0.5 * a.max_speed_mm_s)
        k += 1
        rig.wait(min(0.5, seconds - (rig.clock.now() - v0)))
    virtual = rig.clock.now() - v0
    wall = time.perf_counter() - t_wall0
    cpu = time.process_time() - t_cpu0
    stats = rig.bus_stats()["can0"]
    out = dict(virtual_s=virtual, wall_s=wall, cpu_s=cpu, frames=stats["rx"] + stats["tx"],
               rx=stats["rx"], tx=stats["tx"], events=events[0], faults=[str(f) for f in rig.faults],
               imu=rig.imu.messages if rig.imu else 0, active=len(names) + sum(
                   not f.quiet for f in bench.fw.forces.values()))
    rig.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="virtual seconds to simulate (default 60)")
    ap.add_argument("--devices", default="all", choices=("all", "mounted"),
                    help="emit every configured device (default) or only the mounted fixture's")
    ap.add_argument("--fixture", default=None, help="fixture to mount (default: none, no plant)")
    ap.add_argument("--subscriber", action="store_true", help="also deliver every RigEvent to a subscriber")
    args = ap.parse_args()
    r = run_sim(args.seconds, args.devices, args.fixture, args.subscriber)
    t_cpu = time.process_time()
    base = bare_virtual_bus(r["frames"])
    base_cpu = time.process_time() - t_cpu
    fps = r["frames"] / r["wall_s"]
    print(f"simulated bench: {r['virtual_s']:.1f} s virtual in {r['wall_s']:.2f} s wall "
          f"({r['cpu_s']:.2f} s CPU), {r['active']} devices emitting (devices={args.devices}, "
          f"fixture={args.fixture or 'none'})")
    print(f"  real-time factor      {r['virtual_s'] / r['wall_s']:8.1f} x wall, "
          f"{r['virtual_s'] / r['cpu_s']:.1f} x CPU   (target >= 20 x; CPU = this process alone)")
    print(f"  CAN frames            {r['frames']:8d}   ({r['rx']} rx + {r['tx']} tx), "
          f"{r['imu']} MAVLink msgs")
    print(f"  frames/s (wall)       {fps:8.0f}")
    if args.subscriber:
        print(f"  RigEvents delivered   {r['events']:8d}")
    print(f"  bare python-can virtual send+recv of {r['frames']} frames: {base:.2f} s "
          f"= {r['frames'] / base:.0f} frames/s")
    print(f"  ratio sim / bare bus  {fps / (r['frames'] / base):8.2f} wall, "
          f"{base_cpu / r['cpu_s']:.2f} CPU   (end-to-end: emulate, send, receive, decode, dispatch)")
    if r["faults"]:
        print(f"  FAULTS: {r['faults']}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
