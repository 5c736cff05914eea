"""Sweeps: grid / Latin hypercube, plant truth, local pool vs a Dask LocalCluster, resume."""

from __future__ import annotations

import numpy as np
import pytest

from bench.campaigns.catalog import Catalog
from bench.campaigns.sweep import parse_axis, plan_sweep, points
from bench.cli import main
from common.errors import ConfigError

SHORT = {"points": 3, "settle_s": 0.05, "capture_s": 0.1}


def bench(*argv) -> int:
    return main([str(a) for a in argv])


def test_axes_grid_and_latin_hypercube():
    a = parse_axis("plant.mu=0.05:0.2:4")
    assert a.values() == pytest.approx([0.05, 0.1, 0.15, 0.2])
    assert parse_axis("points=4:8:3").values() == [4, 6, 8]
    assert parse_axis("settle_s=0.3").values() == [0.3]
    grid = points([a, parse_axis("points=4:8:3")])
    assert len(grid) == 12 and grid[0] == {"plant.mu": 0.05, "points": 4}
    lhs = points([a, parse_axis("plant.ei_nm2=0.2:0.4:1")], samples=8, seed=3)
    assert lhs == points([a, parse_axis("plant.ei_nm2=0.2:0.4:1")], samples=8, seed=3)   # seeded
    for key, lo, hi in (("plant.mu", 0.05, 0.2), ("plant.ei_nm2", 0.2, 0.4)):
        u = (np.array([p[key] for p in lhs]) - lo) / (hi - lo)
        assert sorted(np.floor(u * 8).astype(int)) == list(range(8))   # one sample in each stratum
    for bad in ("mu", "plant.mu=a:b:2", "plant.mu=0:1:0", "plant.mu=0:1"):
        with pytest.raises(ConfigError, match="--param"):
            parse_axis(bad)


def test_unknown_names_are_clear_errors(tmp_path, capsys):
    out = tmp_path / "s"
    assert bench("sweep", "spring-calibration", "--param", "plant.nope=1:2:2", "--sim", "--out", out) == 2
    err = capsys.readouterr().err
    assert "nope" in err and "spring_k_n_per_m" in err     # the plant's own truth fields are listed
    # one spelling per quantity: another unit spelling is an unknown key naming the field
    assert bench("sweep", "spring-calibration", "--param", "plant.spring_k_n_m=40:50:2", "--sim",
                 "--out", out) == 2
    assert "unknown key 'spring_k_n_m' (did you mean 'spring_k_n_per_m'?)" in capsys.readouterr().err
    assert bench("sweep", "spring-calibration", "--param", "pointz=1:2:2", "--sim", "--out", out) == 2
    assert "pointz" in capsys.readouterr().err
    assert not out.exists()   # nothing ran


def _comparable(path) -> dict:
    """The catalogue's runs by sweep point key: everything but uids, times and paths."""
    with Catalog(path) as cat:
        runs = cat.query(sweep="s")
    return {r["point_key"]: (r["experiment"], r["seed"], r["point"], r["params"], r["verdict"], r["truth"],
                             r["fits"], [(m["name"], m["value"], m["unit"], m["verdict"])
                                         for m in r["measurements"]])
            for r in runs}


def test_sweep_on_dask_equals_the_local_pool_and_resumes(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    argv = ["sweep", "spring-calibration", "--param", "plant.spring_k_n_per_m=40:47:2", "--demo-params",
            "--sim", "--name", "s", "--operator", "sweeper", "--tag", "campaign=t", "--no-progress"]
    for k, v in SHORT.items():
        argv += ["--param", f"{k}={v}"]
    local = [*argv, "--out", tmp_path / "local", "--catalog", tmp_path / "local.sqlite", "--jobs", "2"]
    assert bench(*local) == 0
    assert "2 run(s) done on 2 local processes" in capsys.readouterr().out
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        assert bench(*argv, "--out", tmp_path / "dask", "--catalog", tmp_path / "dask.sqlite",
                     "--dask", cluster.scheduler_address) == 0
    assert "2 run(s) done on Dask at tcp://" in capsys.readouterr().out
    a, b = _comparable(tmp_path / "local.sqlite"), _comparable(tmp_path / "dask.sqlite")
    assert len(a) == 2 and a == b
    # the plant truth was set: the recorded truth follows the swept spring constant
    assert sorted(v[5]["plant"]["spring_k_n_per_m"] for v in a.values()) == [40, 47]
    with Catalog(tmp_path / "local.sqlite") as cat:
        r = cat.query(where=["campaign=t", "operator=sweeper", "plant.spring_k_n_per_m=47"])
        assert len(r) == 1 and r[0]["source"] == "sweep"
    # the same command again: everything already catalogued is skipped (Ctrl-C, then resume)
    assert bench(*local) == 0
    assert "nothing to run: all 2 run(s) already catalogued" in capsys.readouterr().out
    md = (tmp_path / "local" / "sweep.md").read_text()
    assert "k_s (N/m)" in md and md.count("| 0 |") + md.count("| 1 |") >= 2
    plots = sorted(p.name for p in (tmp_path / "local" / "plots").glob("*.png"))
    assert "k_s__N_m_vs_plant.spring_k_n_per_m.png" in plots


def test_plan_is_point_major_with_seeds(tmp_path):
    tasks = plan_sweep("spring-calibration", [parse_axis("points=4:6:2")], seeds=3, seed=5, out_dir=tmp_path)
    assert [(t["index"], t["seed"]) for t in tasks] == [(0, 5), (0, 6), (0, 7), (1, 5), (1, 6), (1, 7)]
    assert len({t["key"] for t in tasks}) == 6
    assert tasks[4]["out_dir"].endswith("p0001-s6")
    assert tasks[4]["identity"]["sweep"]["point"] == {"points": 6}


def test_interrupted_sweep_resumes_where_it_stopped(tmp_path, monkeypatch):
    """Ctrl-C in the middle: what finished is catalogued; the same sweep again runs only the rest."""
    import bench.campaigns.sweep as sweep

    tasks = plan_sweep("spring-calibration", [parse_axis("points=3:6:4")], out_dir=tmp_path / "s")
    ran = []

    def fake(task, stop_at=None):
        if task["index"] == stop_at:
            raise KeyboardInterrupt
        ran.append(task["index"])
        return {"uid": f"uid-{task['key']}", "experiment": task["experiment"], "seed": task["seed"],
                "sweep": "s", "point_key": task["key"], "point": task["point"], "verdict": "pass",
                "measurements": [{"name": "k_s", "value": 40.0 + task["index"], "unit": "N/m",
                                  "verdict": "pass", "limit": None}]}

    monkeypatch.setattr(sweep, "run_point", lambda t: fake(t, stop_at=2))
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(tasks, tmp_path / "c.sqlite", jobs=1, progress=False)
    assert ran == [0, 1]
    monkeypatch.setattr(sweep, "run_point", fake)
    st = sweep.run_sweep(tasks, tmp_path / "c.sqlite", jobs=1, progress=False)
    assert (st["skipped"], st["ok"]) == (2, 2) and ran == [0, 1, 2, 3]
    with Catalog(tmp_path / "c.sqlite") as cat:
        assert sorted(r["point"]["points"] for r in cat.query(sweep="s")) == [3, 4, 5, 6]
