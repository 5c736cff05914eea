"""Before anything moves: walk a plan, check it against the bench, estimate its duration.

`preflight(plan, info)` iterates the plan generator without a rig (sending
placeholder results back for captures), and returns every step with its
setpoints and estimated start time, plus the problems found: a device the
config does not have (`ConfigError`), a setpoint outside an actuator's travel
or speed limit or a load beyond a sensor's capacity (`LimitError`). The
engine runs it before every real run; `bench run --dry-run` prints it
(bluesky's `check_limits`/`summarize_plan`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from bench.running.plan import Move, Step, signal_device
from bench.running.rig_info import RigInfo
from common.errors import ConfigError, LimitError
from drivers.fixtures import FIXTURES  # one definition for plans, configs and the sim

#: plans with more steps than this are refused (a runaway generator)
MAX_STEPS = 200_000


@dataclass
class PlannedStep:
    index: int
    step: Step
    t_start_s: float
    duration_s: float

    def describe(self) -> str:
        return describe(self.step)


@dataclass
class Preflight:
    steps: list[PlannedStep]
    duration_s: float
    missing: list[str]
    violations: list[str]
    prompts: list[str]
    used: dict[str, set] = field(default_factory=dict)  # actuator / loadcell / tension / camera / imu

    def raise_for_problems(self, experiment: str, config_path: str, *, sim: bool = False) -> None:
        if self.missing:
            raise ConfigError(
                f"experiment {experiment!r} needs device(s) the bench config {config_path} does not have:\n  "
                + "\n  ".join(self.missing)
                + ("\nadd them to the config" if sim else "\nadd them to the config or run with --sim")
            )
        if self.violations:
            more = len(self.violations) - 1
            raise LimitError(
                f"experiment {experiment!r}: the plan violates the bench limits of {config_path} "
                f"(nothing has moved): {self.violations[0]}"
                + (f" (and {more} more violation{'s' if more > 1 else ''}; `--dry-run` lists the steps)"
                   if more else "")
                + "; change the experiment's --param values or the config's limits"
            )

    def listing(self) -> str:
        lines = [f"{'#':>5}  {'t (s)':>9}  {'dur (s)':>8}  step"]
        for p in self.steps:
            lines.append(f"{p.index:>5}  {p.t_start_s:>9.2f}  {p.duration_s:>8.2f}  {p.describe()}")
        return "\n".join(lines)


def describe(step: Step) -> str:
    """One line naming the step and its setpoints (`Step.describe`)."""
    return step.describe()


def placeholder_result(step: Step) -> Any:
    """What a dry run sends back into the plan for a step (`Step.placeholder`)."""
    return step.placeholder()


def iterate(plan, respond: Callable[[Step], Any]) -> Iterable[Step]:
    """Drive a plan generator, sending `respond(step)` back after each step."""
    try:
        step = next(plan)
        n = 0
        while True:
            if not isinstance(step, Step):
                raise TypeError(f"plan yielded {step!r}, not a bench.running.plan step")
            yield step
            n += 1
            if n > MAX_STEPS:
                raise ConfigError(f"plan yields more than {MAX_STEPS} steps; reduce its parameters")
            step = plan.send(respond(step))
    except StopIteration:
        return


class Checker:
    """The state of a pre-run walk that each step's `check(ctx)` reads and updates (it is the
    `bench.running.plan.CheckContext`): the bench (`info`), the planned actuator positions (`pos`),
    the homed actuators, and what was found
    (`missing` devices, limit `violations`, operator `prompts`, the devices `used`)."""

    def __init__(self, info: RigInfo):
        self.info = info
        self.index = 0
        self.pos = {n: a.position_mm for n, a in info.actuators.items()}
        self.homed: set[str] = set()
        self.missing: list[str] = []
        self.violations: list[str] = []
        self.prompts: list[str] = []
        self.used: dict[str, set] = {"actuator": set(), "loadcell": set(), "tension": set(),
                                     "camera": set(), "imu": set()}

    def need(self, ok: bool, what: str, kind: str | None = None, name: str = "") -> bool:
        """Record a device the plan needs: missing when not `ok`, else used (kind, name)."""
        if not ok and what not in self.missing:
            self.missing.append(what)
        if ok and kind is not None:
            self.used[kind].add(name)
        return ok

    def violation(self, text: str) -> None:
        """A limit the current step violates."""
        self.violations.append(f"step {self.index}: {text}")

    def need_actuator(self, name: str) -> bool:
        return self.need(name in self.info.actuators, f"actuator {name!r}", "actuator", name)

    def need_sensor(self, sensor: str) -> bool:
        """A force sensor: "tension" or a load-cell name."""
        if sensor == "tension":
            return self.need(self.info.has_tension, "tension sensor 'tension'", "tension", "tension")
        return self.need(sensor in self.info.loadcells, f"load cell {sensor!r}", "loadcell", sensor)

    def need_signal(self, signal: str) -> None:
        """The device a `Capture`/`WaitSettle` signal reads (a malformed name is a violation)."""
        try:
            kind, name = signal_device(signal)
        except ValueError as exc:
            self.violation(str(exc))
            return
        if kind == "actuator":
            self.need_actuator(name or "")
        elif kind == "loadcell":
            self.need_sensor(name or "")
        elif kind == "tension":
            self.need_sensor("tension")
        elif kind == "imu":
            self.need(self.info.imu, "tip IMU", "imu", "imu")

    def capacity(self, sensor: str) -> float | None:
        if sensor == "tension":
            return self.info.tension if not isinstance(self.info.tension, bool) else None
        return self.info.loadcells[sensor]

    def check_loads(self, loads: Mapping[str, float]) -> None:
        """Expected forces against the sensors' capacities."""
        for sensor, f in loads.items():
            if not self.need_sensor(sensor):
                continue
            cap = self.capacity(sensor)
            if cap is not None and abs(f) > cap:
                self.violation(f"expected load {f:g} N on {sensor!r} exceeds its capacity {cap:g} N")

    def check_move(self, m: Move) -> float:
        """Travel and speed limits and expected loads of one move; its duration (0 without wait)."""
        if not self.need_actuator(m.actuator):
            return 0.0
        a = self.info.actuators[m.actuator]
        lo, hi = a.limits_mm
        if not (math.isfinite(m.position_mm) and lo <= m.position_mm <= hi):
            self.violation(f"Move {m.actuator} → {m.position_mm:g} mm is outside its travel {lo:g}…{hi:g} mm")
        speed = a.max_speed_mm_s if m.speed_mm_s is None else m.speed_mm_s
        if not speed > 0:
            self.violation(f"Move {m.actuator} at {speed:g} mm/s: the speed must be > 0 mm/s "
                           f"(at most {a.max_speed_mm_s:g} mm/s)")
            speed = a.max_speed_mm_s
        elif not speed <= a.max_speed_mm_s * (1 + 1e-9):
            self.violation(f"Move {m.actuator} at {speed:g} mm/s exceeds its speed limit "
                           f"{a.max_speed_mm_s:g} mm/s")
            speed = a.max_speed_mm_s
        self.check_loads(m.expected_loads_n)
        f = m.drive_force_n
        if f is not None and not abs(f) <= a.max_force_n:
            self.violation(f"Move {m.actuator} expects {f:g} N of drive force; the drive stalls above "
                           f"{a.max_force_n:g} N ([actuators.{m.actuator}] max_force_n)")
        d = abs(m.position_mm - self.pos[m.actuator]) / speed if m.wait else 0.0
        if math.isfinite(m.position_mm):
            self.pos[m.actuator] = min(max(m.position_mm, lo), hi)
        return d

    def check_home(self, name: str) -> float:
        """Homing one actuator: its duration from the planned position."""
        if not self.need_actuator(name):
            return 0.0
        a = self.info.actuators[name]
        sp = a.home_speed_mm_s or a.max_speed_mm_s
        d = abs(self.pos[name] - a.limits_mm[0]) / sp + 0.5
        self.pos[name] = a.limits_mm[0]
        self.homed.add(name)
        return d

    def check_fixture(self, fixture: str) -> None:
        if fixture not in FIXTURES:
            self.violation(f"unknown fixture {fixture!r} (known: {', '.join(FIXTURES)})")


def preflight(plan, info: RigInfo) -> Preflight:
    """Walk the plan against `info`; see the module docstring. Each step checks itself
    (`Step.check(ctx)` with a `Checker`) and returns its estimated duration."""
    ctx = Checker(info)
    t = 0.0
    steps: list[PlannedStep] = []
    for i, step in enumerate(iterate(plan, placeholder_result)):
        ctx.index = i
        dur = float(step.check(ctx))
        steps.append(PlannedStep(i, step, t, dur))
        t += dur
    return Preflight(steps, t, ctx.missing, ctx.violations, ctx.prompts, ctx.used)


def check_config_files(cfg, pre: Preflight, *, sim: bool) -> None:
    """The files of the config the real run reads (the camera calibration), checked before the
    run and by a dry run: a ConfigError naming the key and the file."""
    from drivers.config import camera_calibration_problem

    if not sim and pre.used.get("camera"):
        problem = camera_calibration_problem(cfg)
        if problem:
            raise ConfigError(problem)
