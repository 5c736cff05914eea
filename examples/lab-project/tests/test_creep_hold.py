"""The lab's CI: its creep-hold experiment on the simulated bench (bench.sim.toml here, a creeping
spring), written with continuum-bench's pytest plugin. `pytest --bench-config real.toml` runs the
same tests on the real bench; the `hardware` test runs only there."""

import pytest

from bench import experiments

NAME = "creep-hold"   # found through this project's entry point (pyproject.toml)


def test_the_entry_point_registers_the_experiment():
    exp = experiments.get(NAME)
    assert exp.source.kind == "entry_point" and "lab-project" in exp.source.ref
    assert exp.resolve(demo=True).hold_s == 150.0


def test_creep_hold_recovers_the_relaxation_constant(run_experiment):
    r = run_experiment(NAME, demo=True)
    assert r.verdict == "pass", r.failing()
    tau, err = r.value("tau_s"), r.value("tau_stderr_s")
    assert abs(tau - 40.0) <= 3 * err and err < 2.0     # the sim's τ, within the fit's uncertainty
    assert r.measurement("tau_vs_truth_sigma").verdict == "pass"
    assert r.record["experiment"] == NAME and r.record["verdict"] == "pass"   # catalogued
    assert r.log_path.exists()


def test_an_elastic_specimen_shows_no_relaxation(run_experiment):
    """The check can fail: a spring that does not creep fails `relaxation_sigma`."""
    r = run_experiment(NAME, {"hold_s": 30.0}, sim_plants={"spring": {"relax_k_n_per_m": 0.0}})
    assert r.measurement("relaxation_sigma").verdict == "fail" and r.verdict == "fail"


def test_another_tau_is_measured_too(run_experiment):
    r = run_experiment(NAME, {"hold_s": 100.0}, sim_plants={"spring": {"relax_tau_s": 20.0}})
    assert abs(r.value("tau_s") - 20.0) <= 3 * r.value("tau_stderr_s"), r.failing()


def test_a_drive_that_goes_silent_mid_hold_stops_the_run_safely(run_experiment, tmp_path):
    from common.errors import SafetyFault

    with pytest.raises(SafetyFault, match="spring"):
        run_experiment(NAME, {"hold_s": 30.0}, faults=[{"kind": "silent", "device": "spring", "at_s": 10.0}])
    logs = list(tmp_path.rglob("creep-hold.mcap"))
    assert len(logs) == 1 and not list(tmp_path.rglob("creep-hold.scores.json"))   # log kept, not scored


def test_parameters_are_checked_before_anything_moves(run_experiment):
    from common.errors import ConfigError

    with pytest.raises(ConfigError, match="position_mm: must be >= 0 mm"):
        run_experiment(NAME, {"position_mm": -5.0})
    with pytest.raises(ConfigError, match="the fit needs >= 10"):
        run_experiment(NAME, {"hold_s": 1.0, "rate_hz": 2.0})


def test_the_simulated_bench_is_the_labs(sim_bench):
    sim_bench.sim.mount("spring")
    truth = sim_bench.sim.truth()["plant"]
    assert truth["relax_tau_s"] == 40.0 and sorted(sim_bench.actuators) == ["spring"]


@pytest.mark.hardware
def test_creep_hold_on_the_real_bench(run_experiment):
    r = run_experiment(NAME)
    assert r.verdict in ("pass", "marginal"), r.failing()
