"""Load cells and the tension sensor against the fake firmware."""

from __future__ import annotations

import numpy as np
import pytest

from common.errors import LimitError


def test_counts_to_newtons_with_gain_and_offset(bench):
    env = bench(start=False)
    env.forces["tip"].force_n = 1.2345
    env.forces["tension"].force_n = 12.0
    env.rig.wait(0.1)
    tip = env.rig.loadcells["tip"]
    # fake firmware quantises: counts = round((F - offset) / gain)
    counts = round((1.2345 - 0.25) / 1e-4)
    assert tip.state.counts == counts
    assert tip.force_n == pytest.approx(1e-4 * counts + 0.25, abs=1e-12)
    assert env.rig.tension.force_n == pytest.approx(12.0, abs=1e-3)
    assert env.rig.tension.topic == "/tension"
    ev = [e for e in env.events if e.topic == "/loadcells/tip"]
    assert 48 <= len(ev) <= 51  # 500 Hz
    assert ev[-1].payload["force_n"] == tip.force_n
    assert [e for e in env.events if e.topic == "/tension"]


def test_set_rate_sent_at_open(bench):
    env = bench()
    assert env.forces["tip"].rate_hz == 500
    assert env.forces["tension"].rate_hz == 500


def test_host_tare_and_history(bench):
    env = bench()
    rig = env.rig
    tip = rig.loadcells["tip"]
    env.forces["tip"].force_n = 0.7
    rig.wait(0.05)
    t0 = rig.clock.now()
    tare = tip.tare(50)
    assert tare == pytest.approx(0.7, abs=1e-4)
    assert rig.clock.now() - t0 == pytest.approx(0.1, abs=0.01)  # 50 samples at 500 Hz
    env.forces["tip"].force_n = 1.7
    rig.wait(0.1)
    assert tip.force_n == pytest.approx(1.0, abs=1e-4)
    t, f = tip.history(rig.clock.now() - 0.05)
    assert len(t) == pytest.approx(25, abs=1) and np.all(np.diff(t) > 0)
    assert np.allclose(f, 1.0, atol=1e-4)
    assert tip.mean_force(rig.clock.now() - 0.05) == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(LimitError):
        tip.tare(0)


def test_device_tare(bench):
    env = bench()
    rig = env.rig
    tip = rig.loadcells["tip"]
    env.forces["tip"].force_n = 2.0
    rig.wait(0.05)
    tip.tare(20, device=True)
    assert env.forces["tip"].commands[-1]["force_command"] == 1  # TARE
    assert tip.state.tared
    # the sensor zeroes its counts; the host tare removes the config offset
    assert tip.state.counts == 0
    assert tip.force_n == pytest.approx(0.0, abs=1e-9)


def test_history_ring_wraps(bench):
    toml = {
        "loadcells": {"tip": {"node": 17, "gain_n_per_count": 1e-4, "history_s": 0.1, "rate_hz": 500.0}},
    }
    env = bench(toml)
    rig = env.rig
    for k in range(5):
        env.forces["tip"].force_n = float(k)
        rig.wait(0.1)
    t, f = rig.loadcells["tip"].history()
    assert len(t) == 50  # capacity = 0.1 s * 500 Hz
    assert np.all(np.diff(t) > 0)
    assert f[-1] == pytest.approx(4.0) and f[0] == pytest.approx(4.0)


def test_duplicates_dropped_gaps_counted(bench, fw):
    env = bench(start=False)
    rig = env.rig
    link = rig.links["can0"]
    tip = rig.loadcells["tip"]

    def data(seq, counts):
        return fw.frame("FORCE_DATA", 17, force_counts=counts, force_seq=seq, force_overload=0,
                        force_adc_error=0, force_tared=0)

    for seq, counts in [(10, 100), (10, 100), (11, 110), (15, 150), (15, 150)]:
        link.dispatch(data(seq, counts))
    assert tip.duplicates == 2
    assert tip.dropped == 3
    assert tip.state.seq == 15 and tip.state.counts == 150
    t, f = tip.history()
    assert len(f) == 3


def test_adc_error_sample_rejected_and_faults(bench, fw):
    env = bench()
    rig = env.rig
    tip = rig.loadcells["tip"]
    before = tip.state
    rig.links["can0"].dispatch(fw.frame("FORCE_DATA", 17, force_counts=5000, force_seq=(before.seq + 1) & 255,
                                        force_overload=0, force_adc_error=1, force_tared=0))
    assert tip.state is before  # never a wrong reading passed on
    assert tip.adc_errors == 1
    assert rig.faults and rig.faults[0].kind == "device"
    assert "ADC error" in str(rig.faults[0]) and rig.faults[0].device == "loadcell:tip"
