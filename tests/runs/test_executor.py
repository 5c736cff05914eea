"""The executor: streamed results, one retry, failures recorded without stopping the rest;
`bench replay` / `bench fit` of many logs through it, catalogued."""

from __future__ import annotations

import json

from bench.campaigns.catalog import Catalog
from bench.campaigns.executor import dask_address, run_tasks
from bench.cli import main


def bench(*argv) -> int:
    return main([str(a) for a in argv])


calls: dict[int, int] = {}


def flaky(task: dict) -> dict:
    """Fails the first time for odd ids, always for id 4."""
    calls[task["id"]] = calls.get(task["id"], 0) + 1
    if task["id"] == 4 or (task["id"] % 2 and calls[task["id"]] == 1):
        raise RuntimeError(f"task {task['id']} failed")
    return {"id": task["id"], "square": task["id"] ** 2}


def test_a_failed_task_is_retried_once_then_recorded_as_failed():
    calls.clear()
    got = []
    st = run_tasks(flaky, [{"id": i} for i in range(6)], on_result=lambda t, r: got.append((t["id"], r)),
                   jobs=1, progress=False)
    assert (st["ok"], st["failed"]) == (5, 1)
    res = dict(got)
    assert res[3] == {"id": 3, "square": 9} and calls[3] == 2 and calls[2] == 1
    assert res[4]["attempts"] == 2 and "task 4 failed" in res[4]["error"] and calls[4] == 2


def test_on_the_pool_a_bad_log_does_not_stop_the_others(three_runs, tmp_path):
    from bench.campaigns.catalog.index import index_task

    _, runs = three_runs
    tasks = [{"log": str(runs[0][0])}, {"log": str(tmp_path / "gone.mcap")}, {"log": str(runs[2][0])}]
    got = {}
    st = run_tasks(index_task, tasks, on_result=lambda t, r: got.__setitem__(t["log"], r), jobs=2,
                   progress=False)
    assert (st["ok"], st["failed"]) == (2, 1)
    assert "no such file" in got[str(tmp_path / "gone.mcap")]["error"]
    assert got[str(runs[2][0])]["experiment"] == "spring-calibration"


def test_dask_address_from_the_environment(monkeypatch):
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    assert dask_address(None) is None
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://10.0.0.1:8786")
    assert dask_address(None) == "tcp://10.0.0.1:8786" and dask_address("tcp://x:1") == "tcp://x:1"


def test_unreachable_scheduler_is_a_clear_error(three_runs, tmp_path, capsys):
    _, runs = three_runs
    assert bench("replay", runs[0][0], "--out", tmp_path, "--dask", "tcp://127.0.0.1:9",
                 "--catalog", tmp_path / "c.sqlite") == 2
    assert "Dask scheduler" in capsys.readouterr().err
    # a log that cannot be scored is reported and recorded as failed; the others are scored
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap")
    assert bench("replay", runs[0][0], bad, "--out", tmp_path / "r", "--catalog", tmp_path / "c.sqlite",
                 "--jobs", "1") == 2
    assert "bad.mcap" in capsys.readouterr().err
    with Catalog(tmp_path / "c.sqlite") as c:
        assert c.count() == 1 and [f["label"] for f in c.failures("replay")] == [str(bad)]


def test_replay_and_fit_of_many_logs_are_catalogued(three_runs, tmp_path, capsys):
    _, runs = three_runs
    cat = tmp_path / "c.sqlite"
    logs_dir = runs[0][0].parent.parent
    assert bench("replay", *(p for p, _ in runs), "--out", tmp_path / "replay", "--catalog", cat,
                 "--jobs", "2") == 0
    with Catalog(cat) as c:
        rows = c.query()
        assert len(rows) == 3 and {r["scored_by"] for r in rows} == {"replay"}
        live = {r["uid"]: r for r in rows}
    assert bench("fit", *(p for p, _ in runs), "--model", "spring", "--params", "ks", "--catalog", cat,
                 "--jobs", "2", "--out", tmp_path / "fits") == 0
    out = capsys.readouterr().out
    assert out.count("ks = ") == 3
    fits = json.loads((tmp_path / "fits" / "fits.json").read_text())
    assert [f["log"] for f in fits] == [str(p) for p, _ in runs]
    with Catalog(cat) as c:
        for uid in live:
            assert c.get(uid)["fits"]["spring"]["params"]["ks"]["value"] > 30
    assert logs_dir.exists()
