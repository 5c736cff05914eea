"""Every device of the simulated bench (drivers/sim, the firmware emulators) through the drivers,
and each injected fault with its expected outcome at the Rig: safe stop, recorded fault, clear
message, bounded virtual time."""

from __future__ import annotations

import dataclasses

import pytest

from common.errors import SafetyFault
from drivers.config import load_sim_config
from drivers.sim.bench import SimOptions, open_sim_rig


def _config(start_mm=2.0):
    """The shipped sim config with no plant mounted and the nuts starting near home (fast homing)."""
    cfg = load_sim_config()
    sim = {"seed": 7, "actuators": {n: {"start_mm": start_mm} for n in cfg.actuators}}
    return dataclasses.replace(cfg, sim=sim)


@pytest.fixture
def sim_rig():
    rigs = []

    def make(seed=7, **kw):
        rig = open_sim_rig(_config(), options=SimOptions(seed=seed, **kw))
        rigs.append(rig)
        return rig

    yield make
    for r in rigs:
        r.close()


def _home_all(rig, names=None):
    acts = [rig.actuators[n] for n in (names or rig.actuators)]
    for a in acts:
        a.enable()
    rig.wait(0.05)
    for a in acts:
        a.home()
    assert rig.wait_until(lambda: all(a.state.homed and a.idle() for a in acts), 10.0)


def test_every_device_works(sim_rig):
    rig = sim_rig()
    events = []
    rig.subscribe(events.append)
    rig.wait(0.3)
    _home_all(rig)
    for a in rig.actuators.values():
        lo, hi = a.limits_mm
        a.move_to(lo + 0.05 * (hi - lo), a.max_speed_mm_s)
    assert rig.wait_until(lambda: all(a.at_target() for a in rig.actuators.values()), 30.0)
    for a in rig.actuators.values():
        lo, hi = a.limits_mm
        assert a.state.position_mm == pytest.approx(lo + 0.05 * (hi - lo), abs=a.config.position_tolerance_mm)
    # force sensors stream at >= 500 Hz and tare
    for s in rig.force_sensors.values():
        t, f = s.history(rig.clock.now() - 1.0)
        assert len(t) >= 495, s.name
        s.tare(200)
        t_tare = rig.clock.now()
        rig.wait(0.4)
        _, f = s.history(t_tare)
        # the tared mean is zero within the noise of the 200-sample tare and the 200-sample check
        assert abs(f.mean()) < 5 * f.std() * (2 / len(f)) ** 0.5 + 2 * s.gain_n_per_count, s.name
    # actuator status at >= 100 Hz
    n_status = sum(1 for e in events if e.topic == "/actuators/rod_1/state"
                   and e.t_s >= rig.clock.now() - 1.0)
    assert n_status >= 99
    # the MAVLink IMU
    assert rig.wait_until(lambda: rig.imu.attitude is not None and rig.imu.raw is not None, 2.0)
    assert rig.imu.last_heartbeat_t is not None
    assert not rig.faults
    stats = rig.bus_stats()["can0"]
    assert stats["protocol_errors"] == 0 and stats["unknown"] == 0


def test_same_seed_same_frames(sim_rig):
    def run(seed):
        rig = sim_rig(seed=seed)
        frames = []
        rig.subscribe(lambda e: frames.append((e.t_s, e.payload.arbitration_id, bytes(e.payload.data)))
                      if e.kind == "can" else None)
        rig.actuators["rod_1"].enable()
        rig.wait(0.5)
        return frames

    a, b, c = run(3), run(3), run(4)
    assert len(a) > 1000
    assert a == b
    assert a != c


def _moving(rig):
    _home_all(rig, ["rod_1"])
    rig.actuators["rod_1"].move_to(500.0, 5.0)
    rig.wait(0.1)


@pytest.mark.parametrize("fault, kw, kind, device, text", [
    ("silent", {"device": "rod_2"}, "heartbeat", "rod_2", "heartbeat lost"),
    ("overload", {"device": "tip", "force_n": 7.0}, "overload", "loadcell:tip", "overload"),
    ("jam", {"device": "rod_1"}, "device", "rod_1", "FOLLOWING_ERROR"),
    ("driver_fault", {"device": "load"}, "device", "load", "DRIVER_FAULT"),
    ("overcurrent", {"device": "rod_1", "load_n": 1000.0}, "device", "rod_1", "OVERCURRENT"),
    ("bus_error", {"op": "recv"}, "bus", "can0", "recv failed"),
    ("imu_link_lost", {}, "heartbeat", "imu", "tip IMU"),
    ("estop", {}, "estop", "estop:can0", "e-stop pressed"),
])
def test_injected_faults_stop_safely(sim_rig, fault, kw, kind, device, text):
    rig = sim_rig()
    events = []
    rig.subscribe(events.append)
    _moving(rig)
    t0 = rig.clock.now()
    rig.sim.inject(fault, **kw)
    with pytest.raises(SafetyFault) as ei:
        rig.wait(10.0)
    f = rig.faults[0]
    assert ei.value is f
    assert (f.kind, f.device) == (kind, device)
    assert text in str(f)
    assert f.t_s - t0 < 3.0  # bounded: the IMU timeout is 2 s, CAN heartbeats 0.5 s
    faults = [e for e in events if e.kind == "fault"]
    assert faults[0].payload == f.as_dict()
    stops = {e.payload["device"] for e in events if e.kind == "command" and e.payload["command"] == "STOP"
             and e.t_s == f.t_s}
    assert stops == set(rig.actuators)
    if fault != "bus_error":
        rig.clock.sleep(1.0)
        assert not rig.actuators["rod_1"].state.moving


def test_bus_error_on_send(sim_rig):
    rig = sim_rig()
    _moving(rig)
    rig.sim.inject("bus_error", op="send")
    with pytest.raises(SafetyFault, match="could not be sent"):
        rig.actuators["rod_1"].move_to(100.0, 5.0)
    assert rig.faults[0].kind == "bus"


@pytest.mark.parametrize("fault, kw, counter", [
    ("malformed", {"device": "tip", "mode": "dlc", "count": 5}, "protocol_errors"),
    ("malformed", {"device": "rod_1", "mode": "range", "count": 5}, "protocol_errors"),
    ("drop", {"device": "tip", "count": 5, "message": "FORCE_DATA"}, "dropped"),
    ("duplicate", {"device": "tip", "count": 5, "message": "FORCE_DATA"}, "duplicates"),
])
def test_bad_frames_counted_not_passed_on(sim_rig, fault, kw, counter):
    rig = sim_rig()
    rig.wait(0.2)
    dev = rig.loadcells["tip"] if kw["device"] == "tip" else rig.actuators["rod_1"]
    states = []
    topic = dev.topic
    rig.subscribe(lambda e: states.append(e.payload) if e.topic == topic else None)
    rig.sim.inject(fault, **kw)
    rig.wait(0.3)
    assert not rig.faults
    if counter == "protocol_errors":
        assert dev.stats.protocol_errors == 5
        if dev is rig.actuators["rod_1"]:
            assert all(-1000 <= s["position_mm"] <= 1000 and s["fault"] == 0 for s in states)
    else:
        assert getattr(dev, counter) == 5
        seqs = [s["seq"] for s in states]
        assert len(seqs) == len(set(seqs)) or len(seqs) > 256  # no sample passed on twice
