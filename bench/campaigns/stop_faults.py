"""The stop-path fault campaign: does every trip stop every drive, whatever the bus does?

One run (`StopRun`: protocol, scenario, trip cause, seed) opens a small simulated bench — one
lead-screw actuator ``a1`` (bench protocol or CiA 402) and one load cell ``lc`` —, homes the
actuator and streams MOVE commands to it (a new one every 50 ms, like a plan with a moving set-point)
through the `Engine` with a `Recorder`, in virtual time. Mid-move the safety layer trips (an overload,
the e-stop button, a load cell gone silent) or the run is aborted (SIGINT / SIGTERM, delivered to the
engine's handlers from the virtual clock) while the scenario's faults act on the host's frames: lost,
delayed (so reordered), duplicated, a silent drive, a cut link. A run passes when

* **travel**: the drive (its firmware, the truth) moves no more than `bound_mm` after the trip: its
  braking distance plus the watchdog's travel — the distance covered until the host has gone through
  its escalation (STOP again, the protocol's next stop, its heartbeat off: one braking time each) and
  the drive's own watchdog on the host heartbeat has acted;
* **stages recorded**: every escalation stage the safety layer took is a ``stop`` fault on /faults,
  and a drive still moving after its braking time was escalated on;
* **at rest in the log**: the log's last state of the drive is later than the trip and says "not
  moving" (a drive whose status is lost: the log says the stop was not confirmed), and the truth
  agrees: the drive is at rest when the log closes, and does not move again afterwards (a late
  command: the bench firmware refuses it; a CiA 402 drive has no command sequence, so there the
  host's supervision must have stopped it again).

`runs(...)` lists a campaign, `run_one` runs one, `summary` sums results up;
``benchmarks/stop_campaign.py`` prints the figures (runs, trips, failures by check, travel / bound,
time from the trip to rest); ``tests/sim/test_stop_campaign.py`` runs a bounded subset in CI. The
module uses only the bench's public surface (``open_bench``, the engine, the recorder,
``rig.sim.inject``, the simulated firmware as the truth), so the same campaign measures any version
of the bench.
"""

from __future__ import annotations

import math
import random
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PROTOCOLS = ("bench", "cia402")
TRIPS = ("overload", "estop", "sensor_lost", "sigint", "sigterm")
#: escalation stages before the host's heartbeat goes off, per protocol (drivers/safety.py)
STAGES_BEFORE_HEARTBEAT_OFF = {"bench": 2, "cia402": 2}
#: the campaign bench's actuator (both protocols)
TRAVEL_MM, MAX_SPEED_MM_S, ACCEL_MM_S2, STATUS_HZ = (0.0, 100.0), 20.0, 100.0, 100.0
#: the drives' watchdog on the host heartbeat (s) and the host's heartbeat rate (Hz)
HOST_TIMEOUT_S, HOST_HEARTBEAT_HZ = 0.5, 10.0
#: margins of the bound: command latency + one motion tick (s), position quantisation + backlash (mm)
LATENCY_S, SLACK_MM = 0.01, 0.5
#: the supervisor's per-stage margin and check period (drivers/safety.py CONFIRM_MARGIN_S, [safety])
STAGE_MARGIN_S, CHECK_PERIOD_S = 0.1, 0.01
#: virtual time observed after the log closed (the drive's truth keeps being sampled)
AFTER_S = 3.0
MOVE_PERIOD_S = 0.05
TARGET_MM = 95.0


@dataclass(frozen=True)
class StopRun:
    """One run of the campaign; `seed` draws the trip time, the speed and the faults' timing."""

    protocol: str
    scenario: str
    trip: str = "overload"
    seed: int = 0

    @property
    def label(self) -> str:
        return f"{self.protocol}/{self.scenario}/{self.trip}/{self.seed}"


@dataclass
class StopResult:
    run: StopRun
    t_trip_s: float | None = None
    speed_mm_s: float = 0.0
    v_trip_mm_s: float = 0.0
    travel_mm: float = math.nan
    bound_mm: float = math.nan
    #: truth: virtual s from the trip until the drive is at rest (None: never, within the run)
    rest_after_s: float | None = None
    #: the log: s from the trip to its last state of the drive, and to its first state at rest
    log_after_s: float | None = None
    seen_at_rest_after_s: float | None = None
    escalations: list[str] = field(default_factory=list)
    #: escalation stages taken after the log closed (the supervisor keeps watching a tripped rig)
    escalations_after: list[str] = field(default_factory=list)
    stages_logged: list[str] = field(default_factory=list)
    #: commands the drive's firmware ignored as issued before one it executed (bench protocol)
    stale_commands: int = 0
    #: the drive moved again after the log closed (a late command; see `_check`)
    restarted_after_close: bool = False
    outcome: str = ""
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    def line(self) -> str:
        esc = ",".join(self.escalations) or "-"
        rest = "never" if self.rest_after_s is None else f"{self.rest_after_s:.2f} s"
        head = (f"{self.run.label:38s} travel {self.travel_mm:6.2f}/{self.bound_mm:5.2f} mm  "
                f"rest {rest:>7s}  {esc}")
        return head + ("" if self.ok else "  FAIL: " + "; ".join(self.failures))


# ----------------------------------------------------------------------------------- the bench
def bench_config(protocol: str):
    """The campaign's bench: actuator a1 (node 3) and load cell lc (node 17) on one bus."""
    from drivers.config import parse_config

    act: dict[str, Any] = {"node": 3, "travel_mm": list(TRAVEL_MM), "max_speed_mm_s": MAX_SPEED_MM_S,
                           "max_accel_mm_s2": ACCEL_MM_S2, "home_speed_mm_s": 5.0,
                           "status_rate_hz": STATUS_HZ}
    lc: dict[str, Any] = {"node": 17, "overload_n": 40.0, "rate_hz": 500.0}
    if protocol == "cia402":
        act.update(protocol="cia402", lead_mm=2.0, encoder_counts_per_rev=4096,
                   host_timeout_s=HOST_TIMEOUT_S)
        act["node_id"] = act.pop("node")
        lc.update(protocol="canopen-ai", force_per_count_n=1e-5)
        lc["node_id"] = lc.pop("node")
    elif protocol == "bench":
        lc["gain_n_per_count"] = 1e-4
    else:
        raise ValueError(f"protocol {protocol!r}: one of {PROTOCOLS}")
    data = {"bench": {"name": f"stop-campaign-{protocol}"},
            "safety": {"check_period_s": CHECK_PERIOD_S, "host_heartbeat_hz": HOST_HEARTBEAT_HZ},
            "buses": {"can0": {"interface": "virtual", "channel": "stop-campaign"}},
            "actuators": {"a1": act}, "loadcells": {"lc": lc},
            "sim": {"actuators": {"a1": {"host_timeout_s": HOST_TIMEOUT_S}}} if protocol == "bench" else {}}
    return parse_config(data, source=f"<stop campaign {protocol}>")


def bound_mm(protocol: str, v_mm_s: float) -> float:
    """Braking distance plus the watchdog's travel from speed `v_mm_s`: the escalation's stages
    before the heartbeat goes off (one braking time |v|/a + two status periods + margin each, at the
    drive's top speed: a silent drive's speed is unknown), the heartbeat off, the drive's watchdog
    timeout and one heartbeat period; then the ramp v²/2a."""
    v = abs(v_mm_s)
    stage_s = MAX_SPEED_MM_S / ACCEL_MM_S2 + 2.0 / STATUS_HZ + STAGE_MARGIN_S + CHECK_PERIOD_S
    t_off = (STAGES_BEFORE_HEARTBEAT_OFF[protocol] + 1) * stage_s
    watchdog_s = t_off + HOST_TIMEOUT_S + 1.0 / HOST_HEARTBEAT_HZ + LATENCY_S
    return v * watchdog_s + v * v / (2.0 * ACCEL_MM_S2) + SLACK_MM


# ----------------------------------------------------------------------------------- scenarios
def _scenario_faults(name: str, rng: random.Random, t: float) -> list[dict]:
    """The host-frame / drive faults of scenario `name` around a trip at bench time `t` (s)."""
    d = rng.uniform(0.0, 0.04)   # how far before the trip a window opens
    if name == "clean":
        return []
    if name == "stop_lost":
        return [{"kind": "host_drop", "message": "ACT_CMD", "count": 1, "at_s": t}]
    if name == "stop_lost_twice":
        return [{"kind": "host_drop", "message": "ACT_CMD", "count": 2, "at_s": t}]
    if name == "commands_lost":  # every command and the ESTOP broadcast lost (the heartbeat arrives)
        return [{"kind": "host_drop", "message": "ACT_CMD", "at_s": t, "duration_s": 4.0},
                {"kind": "host_drop", "message": "ESTOP", "at_s": t, "duration_s": 4.0}]
    if name == "half_lost":
        return [{"kind": "host_drop", "message": "ACT_CMD", "probability": 0.5, "at_s": t - d,
                 "duration_s": 2.0}]
    if name == "delayed":  # a window of late frames: those sent in it arrive after later ones
        return [{"kind": "host_delay", "message": "ACT_CMD", "delay_s": rng.uniform(0.02, 0.6),
                 "at_s": t - d, "duration_s": rng.uniform(0.01, 0.3)}]
    if name == "delayed_move":  # the MOVE just before the trip arrives after the trip's STOP
        return [{"kind": "host_delay", "message": "ACT_CMD", "delay_s": rng.uniform(0.2, 0.8),
                 "at_s": t - MOVE_PERIOD_S - 0.005, "duration_s": MOVE_PERIOD_S}]
    if name == "duplicated":
        return [{"kind": "host_duplicate", "message": "ACT_CMD", "at_s": t - d, "duration_s": 1.0}]
    if name == "silent_drive":  # the drive's own frames lost, and STOP and ESTOP too
        return [{"kind": "drop", "device": "a1", "at_s": t - d},
                {"kind": "host_drop", "message": "ACT_CMD", "at_s": t, "duration_s": 4.0},
                {"kind": "host_drop", "message": "ESTOP", "at_s": t, "duration_s": 4.0}]
    if name == "cut_link":  # every host frame lost, the heartbeat too
        return [{"kind": "host_drop", "at_s": t, "duration_s": 4.0}]
    raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")


SCENARIOS = ("clean", "stop_lost", "stop_lost_twice", "commands_lost", "half_lost", "delayed",
             "delayed_move", "duplicated", "silent_drive", "cut_link")


def runs(protocols: Iterable[str] = PROTOCOLS, scenarios: Iterable[str] = SCENARIOS,
         trips: Iterable[str] = ("overload",), seeds: Iterable[int] = (0,)) -> list[StopRun]:
    return [StopRun(p, s, t, k) for p in protocols for s in scenarios for t in trips for k in seeds]


# ----------------------------------------------------------------------------------- one run
def run_one(run: StopRun, out_dir: Path | None = None) -> StopResult:
    """Execute `run` (see the module docstring) and check it; never raises for a failed check."""
    if out_dir is None:
        with tempfile.TemporaryDirectory(prefix="stop-campaign-") as tmp:
            return run_one(run, Path(tmp))
    from bench.backends.compose import open_bench
    from bench.record import Recorder, open_log
    from bench.running.engine import Engine, RunAborted, SafetyFault  # as the engine names them
    from bench.running.events import record_rig
    from bench.running.plan import Home, Move, Wait

    rng = random.Random(f"{run.label}")
    res = StopResult(run)
    speed = res.speed_mm_s = rng.uniform(8.0, MAX_SPEED_MM_S)
    trip_after_s = rng.uniform(0.6, 2.0)   # into the move: 45 mm or more are left (> any bound)
    rig = open_bench(bench_config(run.protocol), mode="sim", seed=run.seed, fixture="none")
    bench = rig.sim.bench
    fw = bench.fw.actuators["a1"]
    clock = bench.clock
    samples: list[tuple[float, float, float, bool]] = []
    cancel = clock.call_every(0.004, lambda: samples.append((clock.now(), fw.motor_mm, fw.v_mm_s,
                                                              fw.moving)))
    path = out_dir / f"{run.label.replace('/', '-')}.mcap"
    rec = Recorder(path, metadata={"stop_campaign": run.label}, flush_thread=False, fsync_on_close=False)
    detach = record_rig(rig, rec)   # the recorder and the safety subscriber on the rig's bus
    engine = Engine(rig, progress=False, interactive=False)
    armed: dict[str, float] = {}

    def arm() -> None:
        """Arm the trip (and the scenario's faults around it) `trip_after_s` from now."""
        t = clock.now() - bench.t0_s + trip_after_s
        t_fault = t + (0.5 if run.trip == "sensor_lost" else 0.0)   # the heartbeat watch's delay
        armed["t"] = bench.t0_s + t_fault
        for f in _scenario_faults(run.scenario, rng, t_fault):
            rig.sim.inject(f.pop("kind"), **f)
        if run.trip == "overload":
            rig.sim.inject("overload", device="lc", at_s=t)
        elif run.trip == "estop":
            rig.sim.inject("estop", at_s=t)
        elif run.trip == "sensor_lost":
            rig.sim.inject("silent", device="lc", at_s=t)
        else:
            handler = engine.handle_sigint if run.trip == "sigint" else engine.handle_sigterm
            clock.call_at(bench.t0_s + t, handler)

    def plan():
        yield Home(("a1",))
        arm()
        for i in range(int(12.0 / MOVE_PERIOD_S)):
            yield Move("a1", TARGET_MM, speed * (1.0 if i % 2 else 0.95), wait=False)
            yield Wait(MOVE_PERIOD_S)
        yield Move("a1", TARGET_MM, speed)

    try:
        try:
            engine.run(plan(), name="stop-campaign")
            res.outcome = "finished"
        except SafetyFault as exc:
            res.outcome = f"fault {exc.kind}"
        except RunAborted as exc:
            res.outcome = f"aborted {exc.exit_code}"
        except Exception as exc:  # noqa: BLE001 - a failed run is a result
            res.outcome = f"error {type(exc).__name__}"
            res.failures.append(f"run failed: {exc}")
        finally:
            detach()
            rec.close()
        t_closed = clock.now()
        closed_moving = fw.moving
        res.escalations = list(rig.safety.escalations)
        clock.sleep(AFTER_S)   # the truth after the log closed
        res.escalations_after = list(rig.safety.escalations)[len(res.escalations):]
        res.stale_commands = int(getattr(fw, "stale_commands", 0))   # an older firmware has none
    finally:
        cancel()
        rig.close()
    _check(res, open_log(path), samples, t_closed, closed_moving, armed.get("t"))
    return res


def _check(res: StopResult, log, samples, t_closed: float, closed_moving: bool,
           t_armed: float | None) -> None:
    run = res.run
    try:
        cmds = [m for m in log.messages("/commands")]
        states = [m.data for m in log.messages("/actuators/a1/state")]
        stops = [m.data for m in log.messages("/faults") if m.data.get("kind") == "stop"]
        events = [m.data for m in log.messages("/events")]
    finally:
        log.close()
    res.stages_logged = [str(f.get("device", "")).removeprefix("stop:") for f in stops]
    # the trip: the host's first STOP after the trip cause was armed
    t_trip = next((m.data["t_s"] for m in cmds if m.data["command"] == "STOP" and t_armed is not None
                   and m.data["t_s"] >= t_armed - 0.6 and m.data.get("reason", "").split(":")[0]
                   in ("safety", "abort")), None)
    if t_trip is None:
        res.failures.append("no STOP for the trip in /commands")
        return
    res.t_trip_s = t_trip
    before = [s for s in samples if s[0] <= t_trip]
    after = [s for s in samples if s[0] >= t_trip]
    x0, v0 = (before[-1][1], before[-1][2]) if before else (samples[0][1], samples[0][2])
    res.v_trip_mm_s = v0
    res.travel_mm = max((abs(s[1] - x0) for s in after), default=0.0)
    res.bound_mm = bound_mm(run.protocol, max(abs(v0), res.speed_mm_s))
    rest = next((s[0] for s in after if not s[3]), None)
    if rest is not None and any(s[3] for s in after if s[0] > rest):
        rest = next((s[0] for s in reversed(after) if s[3]), None)   # moved again: rest after that
    res.rest_after_s = None if rest is None or after[-1][3] else rest - t_trip
    if res.travel_mm > res.bound_mm:
        res.failures.append(f"moved {res.travel_mm:.2f} mm after the trip (bound {res.bound_mm:.2f} mm)")
    if after and after[-1][3]:
        res.failures.append("the drive still moves at the end of the run")
    if closed_moving:
        res.failures.append("the drive was moving when the log closed")
    elif any(s[3] for s in after if s[0] > t_closed):
        # a late command after the log closed: the bench firmware must refuse it (command sequence);
        # a CiA 402 drive has none (QUICK STOP ACTIVE → OPERATION ENABLED, transition 16): the host's
        # supervision of the tripped rig must have stopped it again
        res.restarted_after_close = True
        if not (run.protocol == "cia402" and "reopened" in res.escalations_after):
            res.failures.append("the drive moved again after the log closed")
    # every stage recorded
    for stage in res.escalations:
        if stage not in res.stages_logged:
            res.failures.append(f"escalation stage {stage!r} not recorded on /faults")
    # a drive still moving once its braking time has passed must have been escalated on
    judged = t_trip + abs(v0) / ACCEL_MM_S2 + 2.0 / STATUS_HZ + STAGE_MARGIN_S + 2 * CHECK_PERIOD_S
    if any(s[3] for s in after if s[0] >= judged) and not res.escalations + res.escalations_after:
        res.failures.append("still moving after its braking time, but nothing was escalated")
    # the log ends with the drive at rest, or says the host could not see it at rest (a silent drive)
    late = [s for s in states if s["t_s"] > t_trip]
    res.log_after_s = (states[-1]["t_s"] - t_trip) if states else None
    res.seen_at_rest_after_s = next((s["t_s"] - t_trip for s in late if not s["moving"]), None)
    final = [e for e in events if e.get("kind") in ("stop_escalated", "stop_confirmed")]
    unseen = bool(final) and "a1" in (final[-1].get("unconfirmed") or ())
    if unseen:
        if run.scenario not in SILENT:
            res.failures.append("the log says the stop was not confirmed (the drive was not silent)")
    elif not late:
        res.failures.append("no state of the drive after the trip in the log")
    elif late[-1]["moving"]:
        res.failures.append(f"the log's last state ({late[-1]['t_s'] - t_trip:.3f} s after the trip) "
                            "says moving")


#: scenarios where the drive's status is lost: the host cannot see it at rest
SILENT = ("silent_drive",)


# ----------------------------------------------------------------------------------- figures
def summary(results: list[StopResult]) -> dict[str, Any]:
    """Figures of a campaign: runs, trips, failures (by protocol and check), travel, time to rest."""
    trips = [r for r in results if r.t_trip_s is not None]
    fails = [r for r in results if not r.ok]
    by_check: dict[str, int] = {}
    for r in fails:
        for f in r.failures:
            key = f.split(" (")[0].split(":")[0]
            key = "moved beyond the bound" if key.startswith("moved ") else key
            by_check[key] = by_check.get(key, 0) + 1
    rests = sorted(r.rest_after_s for r in trips if r.rest_after_s is not None)
    seen = sorted(r.seen_at_rest_after_s for r in trips if r.seen_at_rest_after_s is not None)
    ratio = [r.travel_mm / r.bound_mm for r in trips if r.bound_mm > 0]
    return {
        "runs": len(results), "trips": len(trips), "failed": len(fails),
        "failed_by_protocol": {p: sum(1 for r in fails if r.run.protocol == p) for p in PROTOCOLS},
        "runs_by_protocol": {p: sum(1 for r in results if r.run.protocol == p) for p in PROTOCOLS},
        "failed_by_check": by_check,
        "failed_by_scenario": {s: sum(1 for r in fails if r.run.scenario == s) for s in SCENARIOS},
        "max_travel_over_bound": max(ratio, default=math.nan),
        "max_travel_mm": max((r.travel_mm for r in trips), default=math.nan),
        "rest_after_s_median": rests[len(rests) // 2] if rests else math.nan,
        "rest_after_s_max": rests[-1] if rests else math.nan,
        "seen_at_rest_s_median": seen[len(seen) // 2] if seen else math.nan,
        "seen_at_rest_s_max": seen[-1] if seen else math.nan,
        "escalated": sum(1 for r in results if r.escalations),
        "restarted_after_close": sum(1 for r in results if r.restarted_after_close),
    }
