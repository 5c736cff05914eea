"""Every injected fault reaches the drivers' safety layer with its expected outcome:
safe stop, a recorded fault (/faults event, rig.faults), a clear message, in bounded time."""

from __future__ import annotations

import numpy as np
import pytest

from common.errors import ConfigError, SafetyFault
from drivers.sim import firmware as fw


def _record_faults(rig):
    events = []
    rig.subscribe(lambda ev: events.append(ev) if ev.kind == "fault" else None)
    return events


def _expect_trip(rig, kind, device, within_s, *, words=()):
    """Let time pass until the safety layer trips; check the outcome."""
    t0 = rig.clock.now()
    with pytest.raises(SafetyFault) as ei:
        rig.wait(within_s)
    f = rig.faults[0]
    assert (f.kind, f.device) == (kind, device), rig.faults
    assert f.t_s - t0 <= within_s
    assert ei.value is f
    msg = str(f)
    for w in words:
        assert w in msg, msg
    return f


def _stopped(rig, name="a1"):
    """The actuator's firmware came to rest and the host saw a STOP or a fault."""
    rig.sim.bench.clock.sleep(1.0)      # time passes regardless of the tripped rig
    a = rig.sim.bench.fw.actuators[name]
    return a.mode == "idle" and a.v_mm_s == 0.0


def ready(rig, name="a1", position_mm=None, speed=20.0):
    """Enable and home an actuator (then optionally move it), through the real drivers."""
    a = rig.actuators[name]
    rig.wait(0.05)
    a.enable()
    rig.wait(0.05)
    a.home()
    assert a.wait_idle(30.0) and a.state.homed
    if position_mm is not None:
        a.move_to(position_mm, speed)
        assert a.wait_idle(30.0)
    return a


def _moving(rig, target=90.0):
    a = ready(rig)
    a.move_to(target, 10.0)
    rig.wait(0.3)
    assert a.state.moving
    return a


def test_silent_device_trips_heartbeat_and_stops(sim_rig):
    rig = sim_rig()
    events = _record_faults(rig)
    _moving(rig)
    rig.sim.inject("silent", device="lc")
    _expect_trip(rig, "heartbeat", "loadcell:lc", 0.5 + 0.1, words=("heartbeat lost", "'lc'"))
    assert events and events[0].payload["kind"] == "heartbeat"
    assert _stopped(rig)


def test_silent_actuator_with_duration_recovers_heartbeat(sim_rig):
    rig = sim_rig()
    ready(rig)
    flt = rig.sim.inject("silent", device="a1", duration_s=0.2)
    rig.wait(0.5)                     # 0.2 s < 0.5 s heartbeat timeout: no trip
    assert not rig.faults and not flt.active


def test_bus_error_on_send_makes_command_fail_and_trip(sim_rig):
    rig = sim_rig()
    a = ready(rig)
    rig.sim.inject("bus_error", op="send", count=1)
    with pytest.raises(SafetyFault) as ei:
        a.move_to(50.0, 10.0)
    assert ei.value.kind == "bus" and "simulated bus error" in str(ei.value)
    assert rig.faults[0].kind == "bus" and rig.faults[0].device == "can0"
    with pytest.raises(SafetyFault):
        rig.wait(0.01)


def test_bus_error_on_receive_trips(sim_rig):
    rig = sim_rig()
    ready(rig)
    rig.sim.inject("bus_error", op="recv", count=1)
    _expect_trip(rig, "bus", "can0", 0.05, words=("recv", "simulated bus error"))


def test_dropped_force_frames_are_counted(sim_rig):
    rig = sim_rig()
    rig.wait(0.2)
    lc = rig.loadcells["lc"]
    before = lc.dropped
    rig.sim.inject("drop", device="lc", message="FORCE_DATA", count=7)
    rig.wait(0.2)
    assert lc.dropped - before == 7
    assert not rig.faults


def test_dropping_everything_trips_heartbeat(sim_rig):
    rig = sim_rig()
    _moving(rig)
    rig.sim.inject("drop", device="a1")
    _expect_trip(rig, "heartbeat", "a1", 0.6)
    assert _stopped(rig)


def test_duplicated_frames_are_ignored_and_counted(sim_rig):
    rig = sim_rig()
    rig.wait(0.2)
    lc = rig.loadcells["lc"]
    rig.sim.inject("duplicate", device="lc", message="FORCE_DATA", count=5)
    rig.wait(0.2)
    assert lc.duplicates == 5 and lc.dropped == 0
    assert not rig.faults


def test_delayed_frames_arrive_late_and_long_delay_trips(sim_rig):
    rig = sim_rig()
    _moving(rig)
    frames = []
    rig.subscribe(lambda ev: frames.append(ev.payload) if ev.topic == "/can/can0/rx" else None)
    t0 = rig.clock.now()
    rig.sim.inject("delay", device="a1", delay_s=0.9, duration_s=2.0)
    _expect_trip(rig, "heartbeat", "a1", 0.6)
    assert _stopped(rig)                          # (lets 1 s more pass)
    hb = [m for m in frames if m.arbitration_id == 0x703]
    assert hb and min(m.timestamp for m in hb) >= t0 + 0.9 - 1e-6   # the late frames did arrive


@pytest.mark.parametrize("device,mode", [("a1", "dlc"), ("a1", "range"), ("lc", "dlc")])
def test_malformed_frames_are_rejected_never_passed_on(sim_rig, device, mode):
    rig = sim_rig()
    ready(rig, position_mm=30.0)
    dev = rig.actuators.get(device) or rig.loadcells[device]
    rig.wait(0.1)
    good = dev.state
    n0 = dev.stats.protocol_errors
    rig.sim.inject("malformed", device=device, mode=mode, count=4)
    rig.wait(0.1)
    # the 4 bad data frames (+ a bad heartbeat, if one fell in the window) are rejected and counted
    assert dev.stats.protocol_errors - n0 >= 4
    assert rig.links["can0"].stats.protocol_errors >= 4
    assert not rig.faults, rig.faults            # an out-of-range fault code is not believed either
    assert dev.state is not None and dev.state.t_s > good.t_s
    if device == "a1":
        assert dev.state.position_mm == pytest.approx(30.0, abs=1e-3) and dev.state.fault == 0


def test_stuck_sensor_trips_a_device_fault_and_stops(sim_rig):
    # a frozen ADC: the raw counts stop showing the bridge noise; after stuck_timeout_s (default
    # 0.5 s) of bit-identical counts the drivers stop everything and record a device fault
    rig = sim_rig()
    events = _record_faults(rig)
    lc = rig.loadcells["lc"]
    assert lc.config.stuck_timeout_s == 0.5
    _moving(rig)                                  # seconds of live noise before: no false trip
    assert not rig.faults
    t_inject = rig.clock.now()
    rig.sim.inject("stuck", device="lc")
    f = _expect_trip(rig, "device", "loadcell:lc", 0.5 + 0.01,
                     words=("loadcell 'lc'", "reading stuck", "bit-identical", "stuck_timeout_s 0.5 s"))
    assert f.t_s - t_inject > 0.5                 # not before the window
    assert events and events[0].payload["kind"] == "device" and events[0].payload["device"] == "loadcell:lc"
    t, force = lc.history(t_inject + 0.005)
    assert len(force) > 200 and np.ptp(force) == 0.0   # the reading was frozen meanwhile
    assert _stopped(rig)
    assert rig.sim.bench.fw.actuators["a1"].fault == 0            # a clean STOP, not a drive fault


def test_overload_spike_trips_overload_and_stops(sim_rig):
    rig = sim_rig()
    events = _record_faults(rig)
    _moving(rig)
    rig.sim.inject("overload", device="lc", force_n=100.0, duration_s=0.05)
    f = _expect_trip(rig, "overload", "loadcell:lc", 0.01, words=("overload",))
    assert events[0].payload["device"] == "loadcell:lc"
    assert _stopped(rig)
    assert rig.sim.bench.fw.actuators["a1"].fault == 0            # a clean STOP, not a drive fault
    assert f.t_s is not None


def test_estop_frame_trips_estop_and_every_drive_faults(sim_rig):
    rig = sim_rig()
    _moving(rig)
    rig.sim.inject("estop", source=9)
    _expect_trip(rig, "estop", "estop:can0", 0.01, words=("e-stop", "node 9"))
    assert rig.sim.bench.fw.actuators["a1"].fault == fw.FAULT_ESTOP
    assert _stopped(rig)


@pytest.mark.parametrize("kind,code", [("jam", fw.FAULT_FOLLOWING_ERROR),
                                       ("overcurrent", fw.FAULT_OVERCURRENT),
                                       ("driver_fault", fw.FAULT_DRIVER)])
def test_drive_faults_reach_safety_as_device_faults(sim_rig, kind, code):
    rig = sim_rig()
    _moving(rig)
    rig.sim.inject(kind, device="a1")
    name = {fw.FAULT_FOLLOWING_ERROR: "FOLLOWING_ERROR", fw.FAULT_OVERCURRENT: "OVERCURRENT",
            fw.FAULT_DRIVER: "DRIVER_FAULT"}[code]
    _expect_trip(rig, "device", "a1", 0.2, words=(name,))
    assert rig.actuators["a1"].state.fault == code
    assert _stopped(rig)


def test_imu_link_lost_trips_heartbeat(sim_rig):
    rig = sim_rig(imu=True)
    rig.wait(3.0)
    assert rig.imu.attitude is not None and not rig.faults
    rig.sim.inject("imu_link_lost")
    _expect_trip(rig, "heartbeat", "imu", 2.0 + 1.0 + 0.1, words=("IMU",))


def test_faults_from_config_are_scheduled_in_virtual_time(sim_rig):
    rig = sim_rig(sim={"faults": [{"kind": "overload", "device": "lc", "at_s": 1.5, "force_n": 80.0}]})
    rig.wait(1.0)
    assert not rig.faults
    with pytest.raises(SafetyFault):
        rig.wait(1.0)
    f = rig.faults[0]
    assert f.kind == "overload" and f.t_s - rig.sim.bench.t0_s == pytest.approx(1.5, abs=0.01)


@pytest.mark.parametrize("kw,words", [
    ({"fault": "nonsense"}, "unknown kind"),
    ({"fault": "stuck", "device": "a1"}, "not a force"),
    ({"fault": "drop", "device": "nope"}, "unknown device"),
    ({"fault": "malformed", "device": "lc", "mode": "range"}, "use mode 'dlc'"),
    ({"fault": "delay", "device": "a1"}, "delay_s"),
    ({"fault": "drop", "device": "a1", "bogus": 1}, r"sim fault \(drop\): unknown key 'bogus'; valid keys"),
    ({"fault": "bus_error", "bus": "can9"}, "unknown bus"),
])
def test_bad_fault_requests_are_clear_errors(sim_rig, kw, words):
    rig = sim_rig()
    with pytest.raises(ConfigError, match=words):
        rig.sim.inject(**kw)


def test_plant_failure_stops_the_run_with_its_message(sim_rig):
    from drivers.sim.plant import Plant

    class Failing(Plant):
        fixture = "failing"

        def __init__(self):
            self.n = 0

        def step(self, t_s, dt_s, positions_mm):
            self.n += 1
            if self.n > 20:
                raise ValueError("plant 'failing': the solver did not converge")

        def forces_n(self):
            return {"lc": 1.0}

        def truth(self):
            return {}

    rig = sim_rig(plant=False)
    rig.sim.mount(Failing())
    f = _expect_trip(rig, "device", "plant:failing", 0.5, words=("did not converge", "remount"))
    assert f.t_s is not None and rig.sim.bench.failures


def test_nan_force_from_the_plant_is_an_adc_error(sim_rig):
    from drivers.sim.plant import Plant

    class Nan(Plant):
        fixture = "nan"

        def step(self, t_s, dt_s, positions_mm):
            pass

        def forces_n(self):
            return {"lc": float("nan")}

        def truth(self):
            return {}

    rig = sim_rig(plant=False)
    rig.sim.mount(Nan())
    _expect_trip(rig, "device", "loadcell:lc", 0.1, words=("ADC error",))


@pytest.mark.parametrize("device,safety_device", [("a1", "a1"), ("lc", "loadcell:lc")])
def test_reboot_is_detected_from_the_boot_heartbeat(sim_rig, device, safety_device):
    rig = sim_rig()
    ready(rig, position_mm=30.0)
    rig.sim.inject("reboot", device=device)
    _expect_trip(rig, "device", safety_device, 0.05, words=("rebooted",))
    if device == "a1":
        st = rig.actuators["a1"].state
        assert not st.homed and not st.enabled and st.position_mm == pytest.approx(0.0, abs=1e-3)


def test_a_scheduled_fault_cleared_before_its_start_never_fires(sim_rig):
    rig = sim_rig()
    f = rig.sim.inject("overload", device="lc", at_s=0.5, force_n=80.0)
    rig.wait(0.2)
    f.clear()
    rig.wait(1.0)
    assert not rig.faults


# --------------------------------------------------------------------------- the fault registry
def test_docs_fault_table_is_generated_from_the_registry():
    """docs/faults.md holds exactly `python -m drivers.sim.faults --markdown` (regenerate it)."""
    import subprocess
    import sys
    from pathlib import Path

    from drivers.sim.faults import markdown_table

    root = Path(__file__).resolve().parents[2]
    doc = (root / "docs" / "faults.md").read_text()
    begin = "<!-- BEGIN GENERATED: python -m drivers.sim.faults --markdown -->\n"
    table = doc.split(begin, 1)[1].split("<!-- END GENERATED -->", 1)[0]
    assert table == markdown_table()
    out = subprocess.run([sys.executable, "-m", "drivers.sim.faults", "--markdown"], cwd=root,
                         capture_output=True, text=True, timeout=60, check=True).stdout
    assert out == table


def test_every_kind_is_a_registered_class_with_its_options(sim_rig):
    from drivers.sim.faults import FAULT_KINDS, FAULTS, FaultKind, allowed_options

    assert set(FAULT_KINDS) == set(FAULTS) and len(FAULTS) >= 15
    for name, cls in FAULTS.items():
        assert issubclass(cls, FaultKind) and cls.name == name and cls.summary
    assert allowed_options("host_delay") == {"device", "at_s", "duration_s", "count", "bus", "message",
                                             "delay_s"}
    rig = sim_rig()
    with pytest.raises(ConfigError, match="valid keys: at_s, bus, count, device, duration_s, kind, message$"):
        rig.sim.inject("host_duplicate", probability=0.5)


@pytest.mark.parametrize("kw,words", [
    ({"fault": "overload", "device": "lc", "at_s": float("nan")}, "at_s: must be a finite number, got nan"),
    ({"fault": "overload", "device": "lc", "at_s": -1.0}, r"at_s: must be in \[0, 100000\] s, got -1.0"),
    ({"fault": "overload", "device": "lc", "force_n": float("inf")}, "force_n: must be a finite number"),
    ({"fault": "host_delay", "delay_s": float("nan")}, "delay_s: must be a finite number, got nan"),
    ({"fault": "host_delay"}, r"delay_s: missing \(required: a number\)"),
    ({"fault": "silent", "device": "a1", "duration_s": float("nan")}, "duration_s: must be a finite"),
    ({"fault": "estop", "source": "x"}, "source: expected an integer, got 'x'"),
    ({"fault": "host_drop", "message": "NOPE"}, "unknown DBC message 'NOPE'"),
])
def test_non_finite_fault_options_are_clear_errors(sim_rig, kw, words):
    rig = sim_rig()
    with pytest.raises(ConfigError, match=words):
        rig.sim.inject(**kw)
    assert not rig.faults


def test_host_frames_delayed_and_duplicated_reach_the_drive(sim_rig):
    rig = sim_rig()
    a = ready(rig)
    rig.sim.inject("host_delay", message="ACT_CMD", delay_s=0.3, count=1)
    a.move_to(20.0, 10.0)
    rig.wait(0.2)
    assert not a.state.moving          # the MOVE is still on its way
    rig.wait(0.3)
    assert a.state.moving              # ... and arrived 0.3 s late
    assert rig.sim.bench.faults.bus_errors.delayed == 1
    assert a.wait_idle(10.0) and a.state.position_mm == pytest.approx(20.0, abs=0.05)
    rig.sim.inject("host_duplicate", message="ACT_CMD", count=1)
    a.move_to(30.0, 10.0)
    assert a.wait_idle(10.0) and a.state.position_mm == pytest.approx(30.0, abs=0.05)
    assert rig.sim.bench.faults.bus_errors.duplicated == 1 and not rig.faults


def test_failed_force_command_names_the_sensor_not_the_bus(sim_rig):
    """A FORCE_CMD that cannot be sent reports the sensor as the faulted device (like an actuator)."""
    rig = sim_rig()
    rig.wait(0.05)
    rig.sim.inject("bus_error", op="send", count=1)
    with pytest.raises(SafetyFault) as ei:
        rig.loadcells["lc"].set_rate(200.0)
    assert ei.value.kind == "bus" and ei.value.device == "lc"
    assert "SET_RATE" in str(ei.value) and "'lc'" in str(ei.value)
