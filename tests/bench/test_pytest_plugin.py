"""The pytest plugin a lab's tests get with the package (entry point pytest11 `continuum_bench`):
fixtures, the hardware marker's skip without --bench-config, and the ini option of the sim config.
(The full lab-project and the `bench new` template run in a fresh venv in .ci/lab-project.)"""

from __future__ import annotations

import subprocess
import sys
import textwrap

TESTS = textwrap.dedent('''
    import pytest

    def test_fixtures(sim_bench, bench_config, bench_sim_config, run_experiment):
        assert bench_config is None and bench_sim_config.name == "lab.sim.toml"
        assert sorted(sim_bench.actuators) == ["spring"] and sim_bench.sim is not None
        assert callable(run_experiment)

    @pytest.mark.hardware
    def test_needs_the_bench(run_experiment):
        raise AssertionError("must not run without --bench-config")
''')


def _pytest(d, *args):
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", *args],
                          cwd=d, capture_output=True, text=True, timeout=300)


def test_the_plugin_serves_a_labs_tests(tmp_path):
    from drivers.config import SIM_CONFIG_PATH

    text = SIM_CONFIG_PATH.read_text(encoding="utf-8")
    keep = [b for b in text.split("\n[") if not b.startswith(("actuators.", "loadcells.", "tension", "imu",
                                                               "camera", "sim.loadcells."))
            or b.startswith(("actuators.spring]", "loadcells.spring_cell]", "sim.loadcells.spring_cell]"))]
    lab = "\n[".join(keep).replace('fixture = "gccr"', 'fixture = "spring"')
    (tmp_path / "lab.sim.toml").write_text(lab, encoding="utf-8")
    (tmp_path / "pytest.ini").write_text("[pytest]\nbench_sim_config = lab.sim.toml\n", encoding="utf-8")
    (tmp_path / "test_lab.py").write_text(TESTS, encoding="utf-8")
    r = _pytest(tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 passed, 1 skipped" in r.stdout
    assert "needs the real bench: run with --bench-config FILE" in r.stdout
    r = _pytest(tmp_path, "--bench-config", str(tmp_path / "nope.toml"), "-k", "fixtures")
    out = r.stdout + r.stderr
    assert r.returncode != 0 and "--bench-config" in out and "not found" in out
