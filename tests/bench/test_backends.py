"""The composition root `bench.backends.compose.open_bench`: one Rig class on the hardware, simulation and
replay backends; replay reproduces a simulated run's decoded states bit for bit; the devices
satisfy the `drivers.interfaces` protocols; bad requests are clear ConfigErrors."""

from __future__ import annotations

import can
import pytest

from bench.backends.compose import open_bench
from bench.record import Recorder
from common.errors import ConfigError
from drivers import interfaces
from drivers.backend import Scheduling
from drivers.config import parse_config


def _config(channel: str):
    return parse_config({
        "buses": {"can0": {"interface": "virtual", "channel": channel}},
        "actuators": {"a1": {"node": 3, "travel_mm": [0.0, 100.0], "max_speed_mm_s": 20.0,
                             "max_accel_mm_s2": 100.0, "home_speed_mm_s": 5.0}},
        "loadcells": {"lc": {"node": 17, "gain_n_per_count": 1e-4, "overload_n": 40.0, "rate_hz": 200.0}},
        "sim": {"actuators": {"a1": {"start_mm": 1.0}}},
    }, source="<test_backends>")


def test_sim_run_replays_bit_for_bit(tmp_path):
    cfg = _config("backends-sim")
    path = tmp_path / "run.mcap"
    live = open_bench(cfg, mode="sim", seed=4)
    try:
        assert live.backend.name == "sim" and live.scheduling is Scheduling.VIRTUAL
        assert live.sim is not None and live.sim.calibrator is not None  # bench.backends.simcal, passed in
        assert isinstance(live, interfaces.RigApi)
        assert isinstance(live.actuators["a1"], interfaces.ActuatorApi)
        assert isinstance(live.loadcells["lc"], interfaces.ForceSensorApi)
        events = []
        live.subscribe(events.append)
        with Recorder(path, flush_thread=False) as rec:
            live.subscribe(rec.on_event)
            a1 = live.actuators["a1"]
            a1.enable()
            live.wait_until(lambda: a1.state is not None and a1.state.enabled, 1.0)
            a1.home()
            live.wait(0.5)
    finally:
        live.close()
    recorded = [(e.topic, e.t_s, e.payload) for e in events if e.kind == "state"]
    assert len(recorded) > 100

    replay = open_bench(cfg, mode="replay", log=path)
    try:
        assert replay.backend.name == "replay" and replay.scheduling is Scheduling.LOG
        assert replay.sim is None and not replay.safety.enabled and not replay.host_heartbeat.running
        again = []
        replay.subscribe(again.append)
        while not replay.backend.finished:
            replay.wait(0.05)
    finally:
        replay.close(stop=False)
    assert [(e.topic, e.t_s, e.payload) for e in again if e.kind == "state"] == recorded


def test_hardware_mode_opens_the_config_buses_with_threads():
    cfg = _config("backends-hw")
    dev = can.Bus(interface="virtual", channel="backends-hw")
    try:
        rig = open_bench(cfg, mode="hardware")
        try:
            assert rig.backend.name == "hardware" and rig.scheduling is Scheduling.THREADS and rig.threaded
            assert rig.sim is None and rig.safety.enabled
        finally:
            rig.close()
    finally:
        dev.shutdown()


@pytest.mark.parametrize("call, words", [
    (lambda: open_bench(None, mode="hardware"), ["--config"]),
    (lambda: open_bench(_config("x"), mode="warp"), ["hardware, sim, replay"]),
    (lambda: open_bench(_config("x"), mode="replay"), ["log=PATH"]),
    (lambda: open_bench(_config("x"), mode="hardware", fixture="spring"),
     ["fixture is not an option of the hardware of --config FILE"]),
    (lambda: open_bench(_config("x"), mode="sim", log="x.mcap"), ["log is not an option", "seed, fixture"]),
    (lambda: open_bench("/nonexistent/bench.toml"), ["not found"]),
])
def test_bad_requests_are_clear_config_errors(call, words):
    with pytest.raises(ConfigError) as ei:
        call()
    assert all(w in str(ei.value) for w in words), str(ei.value)
