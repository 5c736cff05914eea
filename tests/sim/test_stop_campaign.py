"""The stop-path fault campaign in CI (bench/campaigns/stop_faults.py), both protocols, seeded, in
virtual time: lost, delayed (reordered) and duplicated host frames at the trip, a silent drive, a cut
link, trips by overload, e-stop, a lost sensor, SIGINT and SIGTERM. No run may let the drive move more
than its braking distance plus the watchdog's travel after the trip, every escalation stage is
recorded, every log ends with the drive at rest (or, for a silent drive, says the stop could not be
seen); then one test per item of the stop path checks what that item is about.
The full-size campaign (300 runs) is benchmarks/stop_campaign.py."""

from __future__ import annotations

import functools

import pytest

from bench.campaigns import stop_faults as sf

#: trips other than the overload, for the scenarios where the cause matters
OTHER_TRIPS = [("clean", "estop"), ("clean", "sigint"), ("clean", "sigterm"), ("stop_lost", "sigint"),
               ("stop_lost", "sigterm"), ("delayed_move", "sigterm"), ("silent_drive", "sensor_lost"),
               ("cut_link", "sigint")]
RUNS = sf.runs(sf.PROTOCOLS, sf.SCENARIOS, ("overload",), (1,)) + [
    sf.StopRun(p, s, t, 2) for p in sf.PROTOCOLS for s, t in OTHER_TRIPS]


def result(protocol: str, scenario: str, trip: str = "overload", seed: int = 1) -> sf.StopResult:
    """The run's result, computed once per test process (the item tests reuse the campaign's runs)."""
    return _result(sf.StopRun(protocol, scenario, trip, seed))


@functools.cache
def _result(run: sf.StopRun) -> sf.StopResult:
    return sf.run_one(run)


@pytest.mark.parametrize("run", RUNS, ids=[r.label for r in RUNS])
def test_campaign_run(run):
    res = result(run.protocol, run.scenario, run.trip, run.seed)
    assert res.t_trip_s is not None, res.line()
    assert res.ok, res.line()
    assert res.travel_mm <= res.bound_mm
    if run.protocol == "bench":   # its firmware refuses late commands: nothing happens after the log
        assert not res.escalations_after, f"escalated after the log closed: {res.escalations_after}"


# --------------------------------------------------------------------------- item by item
@pytest.mark.parametrize("scenario", ["stop_lost_twice", "commands_lost"])
def test_a_cia402_drive_is_confirmed_and_escalated_through_its_own_stages(scenario):
    res = result("cia402", scenario)
    assert res.ok, res.line()
    assert res.escalations[0] == "restop"
    if scenario == "commands_lost":   # every RPDO lost: DISABLE VOLTAGE too; the heartbeat consumer acts
        assert res.escalations == ["restop", "disable", "heartbeat_off"]
        assert res.stages_logged == res.escalations
        assert res.rest_after_s is not None and res.rest_after_s < 2.0


def test_a_move_delayed_past_the_stop_is_ignored_by_the_bench_firmware():
    res = result("bench", "delayed_move")
    assert res.ok, res.line()
    assert res.stale_commands >= 1 and "reopened" not in res.escalations + res.escalations_after
    assert res.travel_mm < 5.0


def test_a_cia402_drive_restarted_by_a_late_rpdo_is_stopped_again():
    """CiA 402 firmware has no sequence check: the late controlword re-enables the drive (transition 16)
    and starts the old move; the supervision of the tripped rig re-opens the escalation."""
    res = result("cia402", "delayed_move")
    assert res.ok, res.line()
    assert res.restarted_after_close and "reopened" in res.escalations_after
    assert res.travel_mm < 5.0


@pytest.mark.parametrize("protocol", sf.PROTOCOLS)
def test_a_silent_drive_is_escalated_to_the_end(protocol):
    res = result(protocol, "silent_drive")
    assert res.ok, res.line()
    last = {"bench": "heartbeat_off", "cia402": "nmt_stop"}[protocol]
    assert res.escalations[-2:] == [last, "unconfirmed"]
    assert res.rest_after_s is not None      # its own watchdog stopped it


@pytest.mark.parametrize("protocol", sf.PROTOCOLS)
@pytest.mark.parametrize("trip", ["sigint", "sigterm"])
def test_an_abort_confirms_the_stop_before_the_log_closes(protocol, trip):
    clean = result(protocol, "clean", trip, 2)
    assert clean.ok and clean.escalations == [], clean.line()
    assert clean.log_after_s is not None and clean.log_after_s >= clean.rest_after_s - 0.02
    lost = result(protocol, "stop_lost", trip, 2)
    assert lost.ok and lost.escalations[:1] == ["restop"], lost.line()


@pytest.mark.parametrize("protocol", sf.PROTOCOLS)
def test_the_run_records_until_the_watchdog_has_stopped_the_drive(protocol):
    """Every command and ESTOP lost: the drive stops by its watchdog after the heartbeat off; the
    log goes on until it is seen at rest (not only until the last stage was sent)."""
    res = result(protocol, "commands_lost")
    assert res.ok, res.line()
    assert "heartbeat_off" in res.escalations and "unconfirmed" not in res.escalations
    assert res.log_after_s is not None and res.rest_after_s is not None
    assert res.log_after_s >= res.rest_after_s > sf.HOST_TIMEOUT_S
