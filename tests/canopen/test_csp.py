"""Cyclic synchronous position (CSP, 0x6060 = 8) with the host's SYNC: config keys and refusals, what the
drive is configured with (0x60C2, 0x1006, TPDOs on SYNC), one target per SYNC under the actuator's limits,
the simulated drive's interpolation and following error, and the stop path (a trip stops the streaming,
the drive is confirmed at rest or escalated on). Virtual time throughout."""

from __future__ import annotations

import re
from contextlib import contextmanager

import pytest
from canopen_testlib import config, enabled_and_homed, open_bench

from common.errors import ConfigError, LimitError
from drivers.canopen.config import GENERIC_DRIVE_EDS
from drivers.canopen.csp import interpolation_period

SYNC_4MS = {'channel = "canopen-test"': 'channel = "canopen-test"\nsync_period_ms = 4.0',
            'home = "low"': 'home = "low"\nmode = "csp"'}


def csp_bench(period_ms: float = 4.0, extra: str = "", **more: str):
    rep = {'channel = "canopen-test"': f'channel = "canopen-test"\nsync_period_ms = {period_ms}',
           'home = "low"': 'home = "low"\nmode = "csp"', **more}
    return open_bench(extra, **rep)


class Targets:
    """Every target position the host streams to drive `a` (its RPDO): (bench time, mm before the encoder
    counts' rounding, mm sent)."""

    def __init__(self, a):
        self.sent: list[tuple[float, float, float]] = []
        send, var = a._transmit, a._rx["target_position"][1]

        def spy(m):
            if m is a._rx["target_position"][0]:
                self.sent.append((a.clock.now(), a.csp.hold_mm, a.config.mm(var.raw)))
            send(m)

        a._transmit = spy


def run_for(rig, seconds: float) -> None:
    rig.wait_until(lambda: False, seconds)


def tripped_until(rig, pred, timeout_s: float) -> bool:
    """Virtual time on after a trip (`Rig.wait_until` raises the fault) until `pred()`; False on timeout."""
    clock, end = rig.clock, rig.clock.now() + timeout_s
    while not pred():
        if clock.now() >= end:
            return False
        clock.sleep(0.005)
    return True


# ------------------------------------------------------------------ config and refusals
def test_the_mode_key_defaults_to_profile_position_and_csp_needs_the_bus_sync():
    assert config().actuators["x"].mode == "pp"
    assert config(**SYNC_4MS).actuators["x"].mode == "csp"
    with pytest.raises(ConfigError, match=r"mode.*csp.*sync_period_ms"):
        config(**{'home = "low"': 'home = "low"\nmode = "csp"'})
    with pytest.raises(ConfigError, match="mode"):
        config(**{'home = "low"': 'home = "low"\nmode = "cyclic"'})
    with pytest.raises(ConfigError, match="sync_period_ms"):   # beyond 1 kHz
        config(**{'channel = "canopen-test"': 'channel = "canopen-test"\nsync_period_ms = 0.5'})
    with pytest.raises(ConfigError, match="status_rate_hz.*SYNC rate"):
        config(**SYNC_4MS, **{"lead_mm = 2.0": "lead_mm = 2.0\nstatus_rate_hz = 500.0"})


@pytest.mark.parametrize("ms, value, index", [(1.0, 1, -3), (4.0, 4, -3), (2.5, 25, -4), (0.25, 25, -5),
                                              (100.0, 100, -3), (1.234, 123, -5)])
def test_interpolation_period_encoding(ms, value, index):
    assert interpolation_period(ms) == (value, index)


def _eds_without(tmp_path, drop: str | None = None, modes: str | None = None):
    text = GENERIC_DRIVE_EDS.read_text()
    if drop is not None:   # the object's sections and its line in [OptionalObjects]
        text = re.sub(rf"\[{drop}(sub\d+)?\]\n(?:[^\[\n][^\n]*\n|\n)*", "", text)
    if modes is not None:
        text = text.replace("DefaultValue=0x000000A5", f"DefaultValue={modes}")
    p = tmp_path / f"drive-{drop or modes}.eds"   # one file per variant (the sim caches each EDS)
    p.write_text(text)
    return p


def test_csp_is_refused_by_name_without_0x60C2_or_the_csp_bit_of_0x6502(tmp_path):
    no_ip = _eds_without(tmp_path, drop="60C2")
    with pytest.raises(ConfigError, match=r"csp.*interpolation time period 0x60C2.*mode = \"pp\""):
        csp_bench(extra="", **{"lead_mm = 2.0": f'lead_mm = 2.0\neds = "{no_ip}"'})
    no_bit = _eds_without(tmp_path, modes="0x00000025")
    with pytest.raises(ConfigError, match=r"0x6502 = 0x00000025 \(pp, pv, hm\) has no bit 7"):
        csp_bench(**{"lead_mm = 2.0": f'lead_mm = 2.0\neds = "{no_bit}"'})
    rig = open_bench(**{"lead_mm = 2.0": f'lead_mm = 2.0\neds = "{no_bit}"'})   # profile position: fine
    rig.close()


def test_a_csp_drive_is_configured_for_the_sync():
    rig = csp_bench(4.0)
    try:
        a = rig.actuators["x"]
        fw = rig.sim.bench.fw.actuators["x"]
        v = fw.slave.value
        assert (v(0x60C2, 1), v(0x60C2, 2)) == (4, -3)          # 4 ms
        assert v(0x1006) == 4000 and v(0x1005) == 0x80            # µs; SYNC consumer
        tpdo = fw.slave.local.tpdo.map
        assert {n for n, m in tpdo.items() if m.enabled} == {1, 2, 3}
        # status_rate_hz 100 Hz on a 250 Hz SYNC: every 2nd SYNC (nearest), no event timer
        assert {m.trans_type for m in tpdo.values() if m.enabled} == {2}
        assert a.sync_tpdos == {"TPDO1", "TPDO2", "TPDO3"}
        assert "following_error_actual" in {e.field for es in a.plan.tpdos.values() for e in es}
        run_for(rig, 0.5)
        sync = a.net.sync_producer
        assert sync.running and sync.count == pytest.approx(0.5 / 0.004, abs=2) and sync.failures == 0
        assert fw.slave.syncs > 100
    finally:
        rig.close()


# ------------------------------------------------------------------ motion
def test_a_csp_move_streams_one_target_per_sync_within_the_limits_and_the_drive_follows():
    rig = csp_bench(4.0)
    try:
        a = enabled_and_homed(rig)
        fw = rig.sim.bench.fw.actuators["x"]
        spy = Targets(a)
        fe: list[float] = []
        rig.subscribe(lambda ev: fe.append(fw.following_error_mm) if ev.kind == "state" else None)
        a.move_to(40.0, 8.0)
        assert rig.wait_until(lambda: a.at_target(0.01), 10.0)
        assert fw.op_mode == 8
        assert a.state.position_mm == pytest.approx(40.0, abs=0.01)
        t = [s[0] for s in spy.sent[1:]]   # (the first: RPDO 1 with the command, then one per SYNC)
        p = [s[1] for s in spy.sent[1:]]
        dt = [b - a_ for a_, b in zip(t, t[1:], strict=False)]
        assert min(dt) == pytest.approx(0.004, abs=1e-6) and max(dt) == pytest.approx(0.004, abs=1e-6)
        v = [(b - a_) / 0.004 for a_, b in zip(p, p[1:], strict=False)]
        acc = [(b - a_) / 0.004 for a_, b in zip(v, v[1:], strict=False)]
        assert max(abs(x) for x in v) <= 8.0 + 1e-3              # the speed asked for
        assert max(abs(x) for x in acc) <= 100.0 * 1.01           # max_accel_mm_s2
        # 40 mm at 8 mm/s, 100 mm/s^2: 5 s + 0.08 s of the trapezoid, + the tail
        assert len(spy.sent) * 0.004 == pytest.approx(40 / 8 + 8 / 100, abs=0.03)
        assert max(p) == pytest.approx(40.0, abs=1e-6) and spy.sent[-1][2] == pytest.approx(40.0, abs=1e-3)
        assert max(abs(x) for x in fe) < 0.05                     # the simulated drive follows
        assert a.following_error_mm is not None and abs(a.following_error_mm) < 0.05
        n = len(spy.sent)
        run_for(rig, 0.5)
        assert len(spy.sent) == n                                 # at rest: nothing more streamed
        # a new move mid-move starts from the streamed trajectory: no jump in position
        a.move_to(10.0, 8.0)
        run_for(rig, 1.0)
        a.move_to(30.0, 4.0)
        assert rig.wait_until(lambda: a.at_target(0.01), 15.0)
        q = [s[1] for s in spy.sent[n:]]
        # (+ the epoch-sized bench time's ~1e-7 s steps)
        assert max(abs(y - x) for x, y in zip(q, q[1:], strict=False)) <= 8.0 * 0.004 + 1e-5
        assert not rig.safety.tripped.is_set()
    finally:
        rig.close()


def test_csp_moves_are_refused_outside_the_travel_and_jogs_end_at_the_soft_limit():
    rig = csp_bench(4.0)
    try:
        a = enabled_and_homed(rig)
        spy = Targets(a)
        with pytest.raises(LimitError):
            a.move_to(120.0, 5.0)
        assert spy.sent == []
        a.move_to(95.0, 10.0)
        assert rig.wait_until(lambda: a.at_target(0.01), 15.0)
        a.jog(10.0)
        assert rig.wait_until(lambda: not a.jogging, 5.0)
        run_for(rig, 0.3)
        assert max(p for *_, p in spy.sent) <= 100.0 + 1e-9       # never past travel_mm
        assert a.state.position_mm == pytest.approx(100.0, abs=0.01) and not rig.safety.tripped.is_set()
    finally:
        rig.close()


def test_a_csp_drive_parks_on_its_home_switch_and_moves_again_after_a_stop():
    """Position 0 is the low limit switch: a streamed move back to it ends on it (whole counts: the demand's
    last steps are one count per cycle) and is not a drive into the switch."""
    rig = csp_bench(4.0)
    try:
        a = enabled_and_homed(rig)
        fw = rig.sim.bench.fw.actuators["x"]
        for target in (2.0, 0.0, 1.0, 0.0):
            a.move_to(target, 10.0)
            assert rig.wait_until(lambda: a.at_target(0.001), 5.0)
        run_for(rig, 0.2)
        assert fw.limit_low and a.state.limit_low and not rig.safety.tripped.is_set()
        # stop() mid-move (QUICK STOP ACTIVE), then a move again: re-enabled, streamed from where it stopped
        a.move_to(30.0, 10.0)
        assert rig.wait_until(lambda: a.state.position_mm > 10.0, 5.0)
        a.stop()
        assert rig.wait_until(lambda: a.idle() and fw.ds402 == "QUICK STOP ACTIVE", 2.0)
        stopped = a.state.position_mm
        assert 10.0 < stopped < 30.0 and not a.csp.active
        a.move_to(5.0, 10.0)
        assert rig.wait_until(lambda: a.at_target(0.001), 5.0) and fw.ds402 == "OPERATION ENABLED"
    finally:
        rig.close()


# ------------------------------------------------------------------ faults and the stop path
@contextmanager
def moving(target_mm: float, past_mm: float):
    """A homed CSP drive moving to `target_mm` at 10 mm/s, past `past_mm`: (rig, actuator, emulator, spy)."""
    rig = csp_bench(4.0)
    try:
        a = enabled_and_homed(rig)
        spy = Targets(a)
        a.move_to(target_mm, 10.0)
        assert rig.wait_until(lambda: a.state.position_mm > past_mm, 10.0)
        yield rig, a, rig.sim.bench.fw.actuators["x"], spy
    finally:
        rig.close()


def test_a_trip_mid_csp_move_stops_the_stream_and_the_drive_is_confirmed_at_rest():
    with moving(60.0, 20.0) as (rig, a, fw, spy):
        moving_v = a.state.velocity_mm_s
        cell = rig.sim.bench.fw.forces["f"]
        cell.extra_force_n += 1.2 * cell.p.overload_n
        assert tripped_until(rig, rig.safety.tripped.is_set, 1.0)
        t_trip = rig.clock.now()
        assert tripped_until(rig, lambda: rig.safety.stop_confirmed, 3.0)
        assert [t for t, *_ in spy.sent if t > t_trip + 0.01] == []   # no target after the trip
        assert rig.safety.escalations == []                       # QUICK STOP acted: no escalation
        st = a.state
        assert not st.moving and abs(st.velocity_mm_s) < 1e-6 and st.position_mm < 60.0
        assert fw.ds402 == "QUICK STOP ACTIVE" and moving_v > 5.0
        with pytest.raises(Exception, match="tripped|safety"):
            a.move_to(10.0, 5.0)                                   # refused while tripped


def test_a_csp_drive_that_ignores_the_quick_stop_stops_at_the_last_target_streamed():
    with moving(80.0, 10.0) as (rig, a, fw, _):
        fw._controlword = lambda cw: None       # QUICK STOP (and any controlword) has no effect
        rig.safety.trip("device", "test trip", device="x")
        assert tripped_until(rig, lambda: rig.safety.stop_confirmed, 3.0)
        # no more targets: the drive holds the last one (two SYNCs ahead), no escalation needed
        assert rig.safety.escalations == [] and fw.ds402 == "OPERATION ENABLED" and not a.state.moving


def test_a_runaway_csp_drive_is_escalated_on_until_its_host_watchdog_stops_it():
    with moving(80.0, 10.0) as (rig, a, fw, _):
        # the drive runs on by itself at 5 mm/s, deaf to every controlword
        t0, p0 = rig.clock.now(), fw.motor_mm - fw.origin_mm
        fw._csp_demand = lambda t: (p0 + 5.0 * (t - t0), 5.0)
        fw._controlword = lambda cw: None
        rig.safety.trip("device", "test trip", device="x")
        assert tripped_until(rig, lambda: "heartbeat_off" in rig.safety.escalations, 5.0)
        assert rig.safety.escalations[:3] == ["restop", "disable", "heartbeat_off"]
        assert not a.csp.active
        # the drive's heartbeat consumer (0x1016) ramps it down once the host's heartbeat is gone
        assert tripped_until(rig, lambda: rig.safety.stop_confirmed, 5.0)
        assert fw.host_timeouts == 1 and not a.state.moving


def test_a_jammed_csp_drive_faults_on_its_following_error_and_the_host_stops():
    with moving(50.0, 5.0) as (rig, a, fw, _):
        fw.jammed = True
        t_jam = rig.clock.now()
        assert tripped_until(rig, rig.safety.tripped.is_set, 1.0)
        assert "following error" in str(rig.safety.first)
        assert not a.csp.active
        # the window 0x6065 (following_error_mm = 0.5 mm) at 10 mm/s: about 50 ms after the jam
        assert tripped_until(rig, lambda: fw.ds402 == "FAULT", 1.0)
        assert rig.clock.now() - t_jam == pytest.approx(0.05, abs=0.03)
        assert fw.emcy_sent[-1] == 0x8611
