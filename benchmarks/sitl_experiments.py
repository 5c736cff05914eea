"""Every experiment on the served bench (`bench sim serve`) through the hardware path, against `--sim`.

One `bench sim serve` of drivers/bench.sitl.toml (on private addresses, `bench.sitl.addresses`)
stays up as a lab's bench does; each experiment runs twice with its demo parameters:
`bench run NAME --config C` (the hardware path: receive threads, the wall clock, udp_multicast,
MAVLink over UDP, the MJPEG camera, the operator steps through the control channel) and
`bench run NAME --sim --config C` (the in-process simulated bench, virtual time: the baseline).
Printed per experiment: the verdict of each, the measurements whose verdicts differ, the headline
value both ways, the wall time of the served run and its ratio to the log's span (real time runs at
1x: the ratio is the host's overhead), and the same-run baseline's wall time. After a served run
that faulted the drives' latched faults are reset (`bench devices --reset-faults`), as an operator
would before the next run.

    python benchmarks/sitl_experiments.py [--only NAME ...] [--timeout-s 0.5]

`--timeout-s` sets the heartbeat timeouts and the drives' watchdogs (default: the shipped config's);
on a machine shared with other work a longer one keeps its load from tripping the watches.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

from mcap.reader import make_reader  # noqa: E402

from bench.sitl.addresses import private_copy, set_key  # noqa: E402
from bench.sitl.process import BENCH, ServeError, ServeProcess  # noqa: E402

REPO = Path(_HERE).parent
#: the experiment whose plan moves the in-process simulated camera (SIM_CAMERA): the served camera
#: is the config's (docs/sitl.md "Known limits")
NEEDS_ITS_OWN_CAMERA = {"notched-shape"}


def config(tmp: Path, timeout_s: float | None) -> Path:
    text = (REPO / "drivers" / "bench.sitl.toml").read_text()
    if timeout_s is not None:
        text = set_key(text, "safety", "heartbeat_timeout_s", str(timeout_s))
        text = set_key(text, "imu", "heartbeat_timeout_s", str(2 * timeout_s))
        acts = re.findall(r"^\[actuators\.(\w+)\]", text, re.M)
        text += "".join(f"\n[sim.actuators.{a}]\nhost_timeout_s = {timeout_s}\n" for a in acts)
    return private_copy(REPO / "drivers" / "bench.sitl.toml", tmp, text)


def experiments() -> list[str]:
    out = subprocess.run([BENCH, "experiments"], capture_output=True, text=True, check=True).stdout
    return [line.split()[0] for line in out.splitlines()[1:] if line.strip()]


def run(name: str, cfg: Path, out: Path, *extra: str) -> tuple[int, float, dict | None, str]:
    t = time.monotonic()
    r = subprocess.run([BENCH, "run", name, "--config", str(cfg), "--out", str(out), "--no-progress",
                        "--demo-params", *extra], capture_output=True, text=True)
    wall = time.monotonic() - t
    scores = out / f"{name}.scores.json"
    data = json.loads(scores.read_text()) if scores.is_file() else None
    tail = (r.stderr.strip().splitlines() or [""])[-1]
    return r.returncode, wall, data, tail


def span_s(log: Path) -> float:
    with open(log, "rb") as f:
        s = make_reader(f).get_summary().statistics  # type: ignore[union-attr]
    return (s.message_end_time - s.message_start_time) / 1e9  # type: ignore[union-attr]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these experiments (default: every one)")
    ap.add_argument("--timeout-s", type=float, default=None,
                    help="heartbeat timeouts and drive watchdogs (default: the shipped config's)")
    args = ap.parse_args()
    names = args.only or experiments()
    tmp = Path(tempfile.mkdtemp(prefix="bench-sitl-exp-"))
    cfg = config(tmp, args.timeout_s)
    try:
        served = ServeProcess(cfg, ready_s=300)
    except ServeError as exc:
        print(exc)
        return 1
    rows, same = [], 0
    try:
        for name in names:
            code_h, wall_h, hw, tail = run(name, cfg, tmp / "hw" / name)
            code_s, wall_s, sim, _ = run(name, cfg, tmp / "sim" / name, "--sim")
            log = tmp / "hw" / name / f"{name}.mcap"
            span = span_s(log) if log.is_file() else float("nan")
            v_h = hw["verdict"] if hw else f"exit {code_h}"
            v_s = sim["verdict"] if sim else f"exit {code_s}"
            diff = []
            if hw and sim:
                mh = {m["name"]: m for m in hw["measurements"]}
                ms = {m["name"]: m for m in sim["measurements"]}
                diff = [f"{n} {mh[n]['verdict']}/{ms[n]['verdict']}" for n in sorted(mh.keys() & ms.keys())
                        if mh[n]["verdict"] != ms[n]["verdict"]]
            same += v_h == v_s
            if not hw or hw["verdict"] == "fault":  # as the operator would: the drives' latched faults reset
                subprocess.run([BENCH, "devices", "--config", str(cfg), "--reset-faults", "--listen-s", "1"],
                               capture_output=True, text=True)
            rows.append((name, v_h, v_s, wall_h, span, wall_s, diff, "" if hw else tail))
            print(f"{name:20s} served {v_h:9s} sim {v_s:9s} served run {wall_h:6.1f} s wall for "
                  f"{span:6.1f} s of log (x{wall_h / span:.2f}); --sim {wall_s:5.1f} s wall"
                  + (f"; verdicts differ: {', '.join(diff)}" if diff else "")
                  + (f"; {tail}" if not hw else "")
                  + ("  [its plan moves the simulated camera: see docs/sitl.md]"
                     if name in NEEDS_ITS_OWN_CAMERA else ""), flush=True)
    finally:
        served.stop(20)
    print(f"same overall verdict served vs --sim: {same} of {len(rows)} experiments "
          f"(timeouts {'as shipped' if args.timeout_s is None else f'{args.timeout_s:g} s'}; logs in {tmp})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
