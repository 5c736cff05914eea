"""The pytest plugin of continuum-bench (entry point ``pytest11``: ``continuum_bench``).

Installed with the package, so a lab's own tests get, with no conftest of their own:

* ``run_experiment(experiment, params=None, *, faults=(), seed=1, demo=False, sim_plants=None)``
  -> `bench.testing.ExperimentRun` (scores, log path, catalogue row): the experiment (a name, a
  file or an `Experiment`) run and scored in the test's tmp directory, on the simulated bench of
  ``bench_sim_config`` — or, with ``--bench-config FILE``, on that config's real hardware (a test
  that injects faults is then skipped: faults need the simulation);
* ``sim_bench``: a fresh simulated bench (a `drivers.rig.Rig`, ``sim_bench.sim`` its knobs:
  ``mount``, ``inject``, ``truth``) of ``bench_sim_config``, closed after the test;
* ``bench_sim_config``: the config whose devices are simulated — the ini option
  ``bench_sim_config`` (relative to the rootdir) or the shipped ``drivers/bench.sim.toml``; a
  conftest may override the fixture;
* ``bench_config``: the ``--bench-config FILE`` path, or None;
* the marker ``@pytest.mark.hardware``: the test needs the real bench; without ``--bench-config``
  it is skipped, with the reason.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

HARDWARE_REASON = "needs the real bench: run with --bench-config FILE (a hardware bench config)"


def pytest_addoption(parser: Any) -> None:
    group = parser.getgroup("continuum-bench")
    group.addoption("--bench-config", metavar="FILE", default=None,
                    help="run the tests against the real bench of this config (hardware); without it "
                         "they run on the simulated bench and @pytest.mark.hardware tests are skipped")
    parser.addini("bench_sim_config", "the bench config whose devices the simulated bench simulates "
                                      "(default: continuum-bench's drivers/bench.sim.toml)", default="")


def pytest_configure(config: Any) -> None:
    config.addinivalue_line("markers", "hardware: the test needs the real bench (--bench-config FILE)")


def pytest_collection_modifyitems(config: Any, items: list) -> None:
    if config.getoption("--bench-config"):
        return
    skip = pytest.mark.skip(reason=HARDWARE_REASON)
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def bench_config(request: Any) -> Path | None:
    """The hardware config given with --bench-config (checked to exist), or None."""
    value = request.config.getoption("--bench-config")
    if not value:
        return None
    p = Path(value).expanduser()
    if not p.is_file():
        raise pytest.UsageError(f"--bench-config {value}: file not found")
    return p


@pytest.fixture
def bench_sim_config(request: Any) -> Path:
    """The bench config whose devices are simulated (ini option bench_sim_config, else the shipped one)."""
    from drivers.config import SIM_CONFIG_PATH

    value = request.config.getini("bench_sim_config")
    if not value:
        return Path(SIM_CONFIG_PATH)
    p = Path(value)
    if not p.is_absolute():
        p = Path(request.config.rootpath) / p
    if not p.is_file():
        raise pytest.UsageError(f"ini option bench_sim_config = {value}: {p} not found")
    return p


@pytest.fixture
def sim_bench(bench_sim_config: Path):
    """A fresh simulated bench of `bench_sim_config` for this test (seed 1), closed afterwards."""
    from bench.backends.compose import open_bench

    rig = open_bench(str(bench_sim_config), mode="sim", seed=1)
    try:
        yield rig
    finally:
        rig.close()


@pytest.fixture
def run_experiment(tmp_path: Path, bench_config: Path | None, bench_sim_config: Path):
    """A function running one experiment in this test's tmp directory (see the module docstring)."""
    from bench.testing import ExperimentRun, run

    count = {"n": 0}

    def runner(experiment: Any, params: dict | None = None, *, faults=(), seed: int = 1, demo: bool = False,
               sim_plants: dict | None = None) -> ExperimentRun:
        count["n"] += 1
        out = tmp_path / f"bench-run-{count['n']}"
        if bench_config is not None:
            if faults or sim_plants:
                pytest.skip("fault injection and plant truths need the simulated bench (no --bench-config)")
            return run(experiment, params, out_dir=out, seed=seed, demo=demo, config=bench_config,
                       hardware=True)
        return run(experiment, params, out_dir=out, faults=faults, seed=seed, demo=demo,
                   config=bench_sim_config, sim_plants=sim_plants)

    return runner
