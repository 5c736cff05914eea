"""The run catalogue: identity, queries, show/compare/export, rebuild from the logs."""

from __future__ import annotations

import json
import shutil
import sqlite3

import pytest

from bench.campaigns.catalog import Catalog
from bench.campaigns.catalog.index import index_logs
from bench.cli import main
from bench.record import open_log


def bench(*argv) -> int:
    return main([str(a) for a in argv])


def test_every_run_is_catalogued_with_its_identity(three_runs):
    cat_path, runs = three_runs
    with Catalog(cat_path) as cat:
        assert cat.count() == 3
        for log_path, scores in runs:
            with open_log(log_path) as log:
                ident = log.metadata["identity"]
                assert log.metadata["run_end"]["uid"] == ident["uid"]
            r = cat.get(ident["uid"])
            assert r["experiment"] == "spring-calibration" and r["station"] == "sim" and r["sim"] is True
            assert r["started_utc"] < r["ended_utc"]
            for pkg in ("numpy", "scipy", "cantools", "python-can", "mcap", "canopen"):
                assert pkg in r["identity"]["versions"]
            assert r["log_path"] == str(log_path.resolve()) and r["log_size"] == log_path.stat().st_size
            assert r["integrity"] == "intact" and r["outcome"] == "complete"
            assert r["verdict"] == scores["verdict"]
            assert [(m["name"], m["value"], m["unit"], m["verdict"]) for m in r["measurements"]] == \
                [(m["name"], m["value"], m["unit"], m["verdict"]) for m in scores["measurements"]]
            assert r["fits"] == scores["fits"]


def test_uid_and_times_do_not_change_the_scores(three_runs):
    _, runs = three_runs
    (log_a, a), (log_b, b) = runs[0], runs[1]          # same seed, other operator / tags / uid / times
    with open_log(log_a) as la, open_log(log_b) as lb:
        assert la.metadata["identity"]["uid"] != lb.metadata["identity"]["uid"]
    a, b = dict(a), dict(b)
    a.pop("generated_at"), b.pop("generated_at")
    assert a == b


def test_queries(three_runs):
    cat, _ = three_runs
    with Catalog(cat) as c:
        assert len(c.query(experiment="spring-calibration")) == 3
        assert len(c.query(experiment="friction")) == 0
        assert {r["operator"] for r in c.query(where=["batch=2"])} == {"alice", "bob"}
        assert [r["operator"] for r in c.query(where=["batch=2", "operator=bob"])] == ["bob"]
        assert len(c.query(where=["rig=A"])) == 1
        assert len(c.query(where=["seed=2"])) == 1
        assert len(c.query(where=["param.points=3"])) == 3
        assert len(c.query(since="2000-01-01")) == 3 and c.query(since="2999-01-01") == []
        verdicts = [r["verdict"] for r in c.query()]
        assert len(c.query(verdict="fail")) == verdicts.count("fail")


def test_list_show_compare_cli(three_runs, capsys):
    cat, runs = three_runs
    assert bench("runs", "list", "--catalog", cat, "--where", "batch=2", "--json") == 0
    listed = json.loads(capsys.readouterr().out)
    assert len(listed) == 2 and all(r["log_exists"] for r in listed)
    uids = [r["uid"] for r in listed]
    assert bench("runs", "list", "--catalog", cat, "--since", "2000-01-01") == 0
    assert "3 run(s)" in capsys.readouterr().out
    assert bench("runs", "show", uids[0][:8], "--catalog", cat) == 0
    out = capsys.readouterr().out
    assert uids[0] in out and "k_s" in out and "versions" in out
    assert bench("runs", "compare", *uids, "--catalog", cat, "--json") == 0
    cmp = json.loads(capsys.readouterr().out)
    assert cmp["runs"] == uids
    ks = next(m for m in cmp["measurements"] if m["name"] == "k_s")
    assert len(ks["runs"]) == 2 and all(c["value"] > 0 for c in ks["runs"])
    assert bench("runs", "compare", *uids, "--catalog", cat) == 0
    assert "k_s" in capsys.readouterr().out
    # bad input: a clear error, exit 2
    assert bench("runs", "show", "nosuchuid", "--catalog", cat) == 2
    assert "no run" in capsys.readouterr().err
    assert bench("runs", "list", "--catalog", cat, "--since", "yesterday") == 2
    assert bench("runs", "list", "--catalog", cat.parent / "none.sqlite") == 2
    assert bench("run", "spring-calibration", "--sim", "--tag", "novalue", "--catalog", cat,
                 "--out", cat.parent / "never") == 2
    assert "KEY=VALUE" in capsys.readouterr().err and not (cat.parent / "never").exists()


def test_export_csv_one_row_per_measurement(three_runs, tmp_path, capsys):
    import csv

    cat, runs = three_runs
    f = tmp_path / "m.csv"
    assert bench("runs", "export", "--csv", f, "--catalog", cat) == 0
    rows = list(csv.DictReader(f.open()))
    assert len(rows) == sum(len(s["measurements"]) for _, s in runs)
    assert {"uid", "experiment", "operator", "measurement", "value", "unit", "verdict", "param.points",
            "tag.batch"} <= set(rows[0])
    ks = [float(r["value"]) for r in rows if r["measurement"] == "k_s"]
    assert sorted(ks) == sorted(next(m["value"] for m in s["measurements"] if m["name"] == "k_s")
                                for _, s in runs)
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        assert bench("runs", "export", "--parquet", tmp_path / "m.parquet", "--catalog", cat) == 2
        assert "pyarrow" in capsys.readouterr().err
    else:  # pragma: no cover - pyarrow is an optional extra
        assert bench("runs", "export", "--parquet", tmp_path / "m.parquet", "--catalog", cat) == 0


def test_rebuild_from_the_logs_gives_the_same_catalogue(three_runs, tmp_path):
    cat, runs = three_runs
    fresh = tmp_path / "rebuilt.sqlite"
    assert bench("runs", "index", runs[0][0].parent.parent, "--catalog", fresh, "--jobs", "1",
                 "--no-progress") == 0
    with Catalog(cat) as a, Catalog(fresh) as b:
        assert a.dump() == b.dump()
        assert b.db.execute("PRAGMA user_version").fetchone()[0] >= 1


def test_moved_and_deleted_logs_are_reported_not_dropped(three_runs, tmp_path, capsys):
    cat, runs = three_runs
    own = tmp_path / "cat.sqlite"
    shutil.copy(cat, own)
    logs = tmp_path / "logs"
    shutil.copytree(runs[0][0].parent.parent, logs)
    with Catalog(own) as c:   # point the copy's runs at the copied logs
        assert index_logs(c, [logs], jobs=1, progress=False)["indexed"] == 3
    (logs / "r0" / "spring-calibration.mcap").rename(tmp_path / "moved.mcap")
    (logs / "r1" / "spring-calibration.mcap").unlink()
    assert bench("runs", "index", logs, tmp_path / "moved.mcap", "--catalog", own, "--jobs", "1",
                 "--no-progress") == 0
    out = capsys.readouterr().out
    assert "moved:" in out and "moved.mcap" in out
    assert "missing:" in out and "r1/spring-calibration.mcap" in out
    assert bench("runs", "list", "--catalog", own) == 0
    out = capsys.readouterr().out
    assert "LOG MISSING" in out and "3 run(s)" in out


def test_info_shows_the_identity(three_runs, capsys):
    _, runs = three_runs
    assert bench("info", runs[0][0]) == 0
    out = capsys.readouterr().out
    assert "identity:" in out and "operator:   alice" in out and "batch=1" in out and "specimen:   P0" in out


def test_a_newer_or_foreign_catalogue_is_a_clear_error(tmp_path):
    from common.errors import ConfigError

    newer = tmp_path / "newer.sqlite"
    db = sqlite3.connect(newer)
    db.execute("PRAGMA user_version = 99")
    db.close()
    with pytest.raises(ConfigError, match="newer"):
        Catalog(newer)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database" * 100)
    with pytest.raises(ConfigError, match="rebuild"):
        Catalog(junk)


def test_demo_campaign_runs_and_fits_are_catalogued(tmp_path):
    from bench.campaigns.campaign import catalogue_campaign, run_campaign, run_fits

    out = tmp_path / "demo"
    results = run_campaign(out, names=["spring-calibration"], jobs=1, progress=False,
                           identity={"operator": "demo-op", "tags": {"kind": "demo"}},
                           catalog=tmp_path / "c.sqlite")
    with Catalog(tmp_path / "c.sqlite") as c:   # catalogued inside the run's pipeline, as it ended
        (r,) = c.query(where=["kind=demo"])
        assert r["log_path"] == str((out / "spring-calibration.mcap").resolve())
        assert "ks" not in str(r["fits"])   # the demo's own fit comes next
    fits = run_fits(out, results)
    assert catalogue_campaign(out, tmp_path / "c.sqlite")
    with Catalog(tmp_path / "c.sqlite") as c:
        (r,) = c.query(where=["kind=demo"])
        assert (r["source"], r["operator"], r["experiment"]) == ("demo", "demo-op", "spring-calibration")
        assert r["fits"]["spring"]["params"]["ks"]["value"] == pytest.approx(fits[0]["params"]["ks"]["value"])
