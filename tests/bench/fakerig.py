"""A small fake Rig (docs/contracts.md) for unit-testing the engine and plans.

Actuators move at their commanded speed in virtual time; a linear spring
between the "spring" actuator and the "spring_cell" load cell gives forces; the
sim control records operator actions. Faults can be scheduled.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from common.errors import LimitError, SafetyFault
from common.events import EventHub
from drivers.clock import VirtualClock


@dataclass
class State:
    t_s: float = 0.0
    position_mm: float = 0.0
    velocity_mm_s: float = 0.0
    current_a: float = 0.0
    enabled: bool = False
    homed: bool = False
    moving: bool = False
    limit_low: bool = False
    limit_high: bool = False
    fault: int = 0


class FakeActuator:
    def __init__(self, rig, name, limits=(0.0, 100.0), max_speed=10.0):
        self.rig, self.name = rig, name
        self.limits_mm = limits
        self.max_speed_mm_s = max_speed
        self.state = State(position_mm=37.0)
        self.target = None
        self.speed = 0.0
        self.commands: list[tuple] = []

    def _cmd(self, command, **sp):
        self.commands.append((command, sp))
        self.rig.emit("command", "/commands", {"device": self.name, "command": command, "setpoints": sp})

    def enable(self):
        self._cmd("enable")
        self.state.enabled = True

    def disable(self):
        self._cmd("disable")
        self.state.enabled = False

    def home(self):
        self._cmd("home")
        self.target, self.speed = self.limits_mm[0], self.max_speed_mm_s
        self._homing = True

    def move_to(self, position_mm, speed_mm_s):
        lo, hi = self.limits_mm
        if not lo <= position_mm <= hi:
            raise LimitError(f"{self.name}: {position_mm} outside {self.limits_mm}")
        self._cmd("move", position_mm=position_mm, speed_mm_s=speed_mm_s)
        self.target, self.speed = position_mm, speed_mm_s

    def jog(self, v):
        raise NotImplementedError

    def stop(self):
        self._cmd("stop")
        self.target = None
        self.state.moving = False

    def tick(self, dt):
        s = self.state
        if self.target is not None:
            d = self.target - s.position_mm
            step = self.speed * dt
            if abs(d) <= step:
                s.position_mm = self.target
                self.target = None
                s.moving = False
                if getattr(self, "_homing", False):
                    s.homed = True
                    self._homing = False
            else:
                s.position_mm += step if d > 0 else -step
                s.moving = True
        s.t_s = self.rig.clock.now()


class FakeForce:
    def __init__(self, fn):
        self.fn = fn
        self.offset = 0.0
        self.tares = 0

    @property
    def force_n(self):
        return self.fn() - self.offset

    def tare(self, n=10):
        self.tares += 1
        self.offset = self.fn()
        return self.offset


@dataclass
class FakeSim:
    rig: FakeRig
    seed: int = 1
    mounted: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    fixture: str | None = None   # as SimControl: nothing mounted yet
    notes: list = field(default_factory=list)

    def mount(self, fixture):
        self.mounted.append(fixture)
        self.fixture = fixture

    def operator(self, action, **kw):
        self.actions.append((action, kw))

    def perform(self, action):
        """The operator capability (as SimControl.perform): record what the plant would do."""
        if action.kind == "mount":
            if self.fixture != action.fixture:
                self.mount(action.fixture)
        else:
            self.operator(action.kind, **action.params())
        return {"automated": True}

    def truth(self):
        return {"seed": 0, "fixture": "spring",   # shaped as the simulated bench's truth
                "plant": {"spring_k_n_per_m": self.rig.spring_k_n_per_m, "preload_n": self.rig.preload_n}}

    def inject(self, fault, **kw):
        raise NotImplementedError


class FakeSafety:
    """The part of `drivers.safety.SafetySupervisor` the engine uses: a trip records the fault and
    stops every actuator (nothing to confirm: the fake actuators stop at once)."""

    def __init__(self, rig):
        self.rig = rig
        self.trips: list[tuple[str, str, str | None]] = []
        self.confirming = False
        self.escalations: list[str] = []
        self.stop_confirmed = True
        self.max_confirm_s = 0.0
        self.confirm_calls = 0

    def confirm_stop(self):
        self.confirm_calls += 1

    def stop_report(self):
        return {"confirmed": True, "unconfirmed": [], "escalations": [], "stop_t": None, "rest_t": None,
                "drives": {}}

    def trip(self, kind, message, *, device=None):
        self.trips.append((kind, message, device))
        fault = SafetyFault(kind, message, device=device, t_s=self.rig.clock.now())
        self.rig.faults.append(fault)
        self.rig.stop_all(message)
        return fault


@dataclass
class FakeConfig:
    path: str = "<fake>"
    actuators: dict = field(default_factory=dict)
    loadcells: dict = field(default_factory=dict)
    tension: object = None
    camera: object = None
    sim: dict = field(default_factory=dict)

    def to_dict(self):
        return {"bench": {"name": "fake"}}


class FakeRig:
    """Devices: actuators spring (0–100 mm), rod_1; load cell spring_cell; tension; no camera."""

    def __init__(self, *, spring_k_n_per_m=43.8, preload_n=0.2, sim=True, noise=0.0):
        self.clock = VirtualClock()
        self.spring_k_n_per_m, self.preload_n = spring_k_n_per_m, preload_n
        self.actuators = {"spring": FakeActuator(self, "spring", (0.0, 100.0), 10.0),
                          "rod_1": FakeActuator(self, "rod_1", (0.0, 600.0), 20.0)}
        self.loadcells = {"spring_cell": FakeForce(self._spring_force)}
        self.tension = FakeForce(lambda: 1.0)
        self.imu = None
        self.camera = None
        self.config = FakeConfig()
        self.sim = FakeSim(self) if sim else None
        self.operator = None  # no [operator] channel: a person at the terminal
        self.faults: list[SafetyFault] = []
        self.safety = FakeSafety(self)
        #: the rig's event stream (the run's bus); a raising subscriber trips safety, as on a Rig
        self.hub = EventHub()
        self.hub.on_error = lambda cb, exc: self.safety.trip("recorder", f"event subscriber raised {exc}",
                                                             device="subscriber")
        self.fault_at: float | None = None
        self.on_wait = None  # hook(rig) called on every wait (tests: simulated SIGINT)
        self.stops: list[str] = []
        self.closed = False

    @property
    def capabilities(self):
        """As a Rig's: the fake sim answers the operator and knows the truth; without it, a person."""
        from drivers.backend import Capabilities

        if self.sim is None:  # the [operator] channel when a test gives one
            return Capabilities(mode="hardware", operator=self.operator)
        return Capabilities(mode="sim", operator=self.sim, truth=self.sim.truth, check_devices_answer=False)

    def _spring_force(self):
        x = self.actuators["spring"].state.position_mm / 1000.0
        return self.preload_n + self.spring_k_n_per_m * x

    def emit(self, kind, topic, payload):
        self.hub.emit(kind, topic, self.clock.now(), payload)

    notes: list = []  # no device start-up notes

    def device_records(self):
        return {}

    def subscribe(self, cb, *, startup=False):
        return self.hub.subscribe(cb)

    def wait(self, duration_s):
        if self.on_wait is not None:
            self.on_wait(self)
        dt = 0.01
        end = self.clock.now() + duration_s
        while self.clock.now() < end - 1e-12:
            step = min(dt, end - self.clock.now())
            self.clock.sleep(step)
            for a in self.actuators.values():
                a.tick(step)
            if self.fault_at is not None and self.clock.now() >= self.fault_at and not self.faults:
                f = SafetyFault("overload", "load cell spring_cell overload (fake)", device="spring_cell",
                                t_s=self.clock.now())
                self.faults.append(f)
                self.stop_all("overload")
                self.emit("fault", "/faults", f)
        if self.faults:
            raise self.faults[0]

    def wait_until(self, pred, timeout_s):
        end = self.clock.now() + timeout_s
        while True:
            if pred():
                return True
            if self.clock.now() >= end:
                return False
            self.wait(0.01)

    def stop_all(self, reason):
        self.stops.append(reason)
        for a in self.actuators.values():
            a.stop()

    def close(self):
        self.closed = True
