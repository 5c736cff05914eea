"""Every run that left a log is catalogued with its outcome, and every command names a log's file
integrity and its run's outcome in the same words (bench/record/outcome.py): `bench info` on two
lines, `bench replay` refusing to score it (nothing written, no class names), `bench runs`. A run that
did not complete never blocks a rerun into the same --out, and is never deleted by one."""

from __future__ import annotations

import json
import re
import sqlite3
from pathlib import Path

import pytest

from bench.campaigns.catalog import Catalog
from bench.campaigns.catalog.store import MIGRATIONS
from bench.cli import main
from bench.record.outcome import OUTCOMES, outcome_of_events
from drivers.config import SIM_CONFIG_PATH

SHORT = ["--demo-params", "--param", "points=3", "--param", "settle_s=0.05", "--param", "capture_s=0.1"]

#: a Python class name where a message should speak in words
CLASS_NAME = re.compile(r"\b[A-Z][a-z]+(?:[A-Z][a-z]+)*(?:Error|Exception|Fault)\b")


def bench(*argv) -> int:
    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def jam_config(tmp_path_factory):
    """The simulated bench whose spring actuator jams 3 s into the run: a safety stop."""
    d = tmp_path_factory.mktemp("jam")
    cfg = d / "jam.toml"
    jam = '\n[[sim.faults]]\nkind = "jam"\ndevice = "spring"\nat_s = 3.0\n'
    cfg.write_text(SIM_CONFIG_PATH.read_text() + jam)
    return cfg


@pytest.fixture(scope="module")
def stopped(jam_config, tmp_path_factory):
    """(catalogue, out dir): one run of spring-calibration ended by a safety stop."""
    d = tmp_path_factory.mktemp("stopped")
    cat = d / "cat.sqlite"
    rc = bench("run", "spring-calibration", "--config", jam_config, "--sim", *SHORT, "--out", d / "o",
               "--no-progress", "--catalog", cat)
    assert rc == 3
    return cat, d / "o"


def test_a_safety_stopped_run_is_catalogued_with_its_outcome(stopped, capsys):
    cat, out = stopped
    with Catalog(cat) as c:
        (r,) = c.query()
    assert r["outcome"] == "safety stop" and "FOLLOWING_ERROR" in r["outcome_detail"]
    assert r["verdict"] is None and r["measurements"] == [] and r["integrity"] == "intact"
    assert r["log_path"] == str((out / "spring-calibration.mcap").resolve())
    assert bench("runs", "list", "--catalog", cat) == 0
    assert re.search(r"spring-calibration\s+safety stop\s+—", capsys.readouterr().out)
    assert bench("runs", "show", r["uid"][:8], "--catalog", cat) == 0
    text = capsys.readouterr().out
    assert "safety stop, not scored" in text and "integrity    intact" in text
    assert bench("runs", "list", "--catalog", cat, "--where", "outcome=safety stop", "--json") == 0
    assert len(json.loads(capsys.readouterr().out)) == 1


def test_info_shows_file_integrity_and_run_outcome_on_two_lines(stopped, capsys):
    _, out = stopped
    assert bench("info", out / "spring-calibration.mcap") == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert "integrity:    intact" in lines
    assert any(ln.startswith("outcome:      safety stop: actuator 'spring'") for ln in lines)
    assert "complete" not in text.split("topics:")[0]       # neither line calls it complete
    assert "run_end:" not in text                             # the recording's close is not a run end


def test_replay_of_a_run_that_did_not_complete_writes_nothing_and_speaks_words(stopped, tmp_path, capsys):
    _, out = stopped
    dest = tmp_path / "replay"
    assert bench("replay", out / "spring-calibration.mcap", "--out", dest, "--jobs", "1") == 2
    cap = capsys.readouterr()
    assert not dest.exists() and "scores in" not in cap.out
    assert "the run did not complete (outcome: safety stop: actuator 'spring'" in cap.err
    assert not CLASS_NAME.search(cap.err), cap.err


def test_a_rerun_into_the_same_out_sets_the_unfinished_run_aside(jam_config, tmp_path, capsys):
    cat, out = tmp_path / "cat.sqlite", tmp_path / "o"
    argv = ["run", "spring-calibration", "--sim", *SHORT, "--out", out, "--no-progress", "--catalog", cat]
    assert bench(*argv[:2], "--config", jam_config, *argv[2:]) == 3
    capsys.readouterr()
    assert bench(*argv) == 0                                 # not refused, no --force needed
    err = capsys.readouterr().err
    (aside,) = [p for p in out.iterdir() if p.is_dir()]
    assert aside.name.startswith("spring-calibration-safety-stop-") and f"kept in {aside}" in err
    assert (aside / "spring-calibration.mcap").is_file()
    assert (out / "spring-calibration.scores.json").is_file()
    with Catalog(cat) as c:
        runs = {r["outcome"]: r for r in c.query()}
    assert set(runs) == {"safety stop", "complete"}
    assert runs["safety stop"]["log_path"] == str((aside / "spring-calibration.mcap").resolve())
    assert runs["complete"]["verdict"] == "pass"
    assert bench(*argv) == 2                                 # a completed run still needs --force
    assert "--force" in capsys.readouterr().err


def test_a_run_whose_devices_never_answer_is_catalogued_and_never_blocks_a_rerun(tmp_path, capsys):
    """A hardware config nobody answers on: exit 4 (as README's table says), the log kept and
    catalogued as 'failed to start'; the same command again is not refused by that log (it is set
    aside, catalogued at its new path)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from test_exit_codes import silent_config

    cfg = tmp_path / "silent.toml"
    cfg.write_text(silent_config(f"nobody-outcomes-{id(tmp_path)}"))
    cat, out = tmp_path / "cat.sqlite", tmp_path / "o"
    argv = ["run", "spring-calibration", "--config", cfg, "--non-interactive", "--no-progress", "--out", out,
            "--catalog", cat]
    assert bench(*argv) == 4
    err = capsys.readouterr().err
    assert "Traceback" not in err and not CLASS_NAME.search(err), err
    with Catalog(cat) as c:
        (r,) = c.query()
    assert r["outcome"] == "failed to start" and r["verdict"] is None
    assert r["log_path"] == str((out / "spring-calibration.mcap").resolve())
    assert bench(*argv) == 4                       # not "--out holds the run; add --force"
    err = capsys.readouterr().err
    assert "--force" not in err and "did not complete (failed to start" in err, err
    with Catalog(cat) as c:
        runs = c.query()
    assert [x["outcome"] for x in runs] == ["failed to start"] * 2
    assert len({x["log_path"] for x in runs}) == 2 and all(Path(x["log_path"]).is_file() for x in runs)


def test_a_forced_rerun_forgets_the_replaced_log(tmp_path, capsys):
    cat, out = tmp_path / "cat.sqlite", tmp_path / "o"
    argv = ["run", "spring-calibration", "--sim", *SHORT, "--out", out, "--no-progress", "--catalog", cat]
    assert bench(*argv) == 0 and bench(*argv, "--force", "--seed", "2") == 0
    with Catalog(cat) as c:
        old, new = sorted(c.query(), key=lambda r: r["log_path"] is not None)
    assert old["log_path"] is None and old["integrity"].startswith("deleted: replaced by `bench run --force`")
    assert new["log_path"] == str((out / "spring-calibration.mcap").resolve())
    capsys.readouterr()
    assert bench("runs", "list", "--catalog", cat) == 0
    assert "NO LOG (deleted: replaced" in capsys.readouterr().out


@pytest.mark.parametrize("events, word", [
    ([{"kind": "run_start"}, {"kind": "step"}, {"kind": "run_end"}], "complete"),
    ([{"kind": "run_start"}, {"kind": "step"}, {"kind": "run_aborted", "reason": "SIGTERM", "steps": 4}],
     "aborted"),
    ([{"kind": "run_start"}, {"kind": "step"},
      {"kind": "run_faulted", "fault_kind": "overload", "message": "tip: 60 N"}], "safety stop"),
    ([{"kind": "run_start"}, {"kind": "run_faulted", "fault_kind": "device", "message": "no answer"}],
     "failed to start"),
    ([{"kind": "run_start"}, {"kind": "step"},
      {"kind": "run_faulted", "fault_kind": "error", "message": "ValueError: boom"}], "aborted"),
    ([{"kind": "run_start"}, {"kind": "step"}], "unfinished"),
    ([], "unfinished"),
])
def test_outcome_words(events, word):
    o = outcome_of_events(events)
    assert o.word == word and word in OUTCOMES
    assert "ValueError" not in o.text() and (word != "aborted" or "SIGTERM" in o.text() or "boom" in o.text())


def test_a_version_1_catalogue_is_migrated(tmp_path):
    p = tmp_path / "v1.sqlite"
    db = sqlite3.connect(p)
    db.executescript(MIGRATIONS[1])
    db.execute("INSERT INTO runs (uid, experiment, verdict, integrity) VALUES ('u1', 'friction', 'pass', "
               "'complete')")
    db.execute("PRAGMA user_version = 1")
    db.commit()
    db.close()
    with Catalog(p) as c:
        r = c.get("u1")
    assert (r["outcome"], r["integrity"], r["verdict"]) == ("complete", "intact", "pass")


# -- a catalogue that is not one -------------------------------------------------------------------
def test_an_empty_file_is_not_a_catalogue(tmp_path, capsys):
    p = tmp_path / "empty.sqlite"
    p.write_bytes(b"")
    for argv in (["runs", "list"], ["runs", "show", "abc"], ["runs", "export", "--csv", tmp_path / "x.csv"]):
        assert bench(*argv, "--catalog", p) == 2
        err = capsys.readouterr().err
        assert "is not a run catalogue (an empty file)" in err and "Traceback" not in err
    assert p.stat().st_size == 0 and not (tmp_path / "x.csv").exists()   # left as it was


def test_a_damaged_data_page_is_a_clear_error(three_runs, tmp_path, capsys):
    cat, runs = three_runs
    own = tmp_path / "cat.sqlite"
    with sqlite3.connect(cat) as src, sqlite3.connect(own) as dst:   # a copy without its WAL
        src.backup(dst)
    data = bytearray(own.read_bytes())
    page = 4096
    n_pages = len(data) // page
    assert n_pages >= 3
    for k in range(2, n_pages):        # every page but the schema's: the rows are garbage
        data[k * page + 8:(k + 1) * page] = bytes([0xA5]) * (page - 8)
    own.write_bytes(bytes(data))
    for argv in (["runs", "list"], ["runs", "show", "abc"], ["runs", "export", "--csv", tmp_path / "x.csv"],
                 ["runs", "index", runs[0][0], "--jobs", "1", "--no-progress"]):
        rc = bench(*argv, "--catalog", own)
        err = capsys.readouterr().err
        assert rc == 2, (argv, err)
        assert "damaged" in err or "not a usable" in err, err
        assert "bench runs index" in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1


# -- filters -----------------------------------------------------------------------------------------
def test_filters_with_typos_are_errors_listing_the_valid_names(three_runs, capsys):
    cat, _ = three_runs
    for argv, says in ((["--where", "verdcit=pass"], "unknown key 'verdcit'"),
                       (["--experiment", "stifness"], "no such experiment"),
                       (["--where", "param.pionts=3"], "no catalogued run has the experiment parameter"),
                       (["--where", "tag.bacth=2"], "no catalogued run has the tag 'bacth'"),
                       (["--sweep", "nope"], "no such sweep")):
        assert bench("runs", "list", "--catalog", cat, *argv) == 2, argv
        err = capsys.readouterr().err
        assert says in err, (argv, err)
    assert bench("runs", "list", "--catalog", cat, "--where", "verdcit=pass") == 2
    err = capsys.readouterr().err
    assert "verdict" in err and "tag.NAME" in err and "batch" in err      # what would be valid
    assert bench("runs", "list", "--catalog", cat, "--experiment", "stifness") == 2
    assert "stiffness" in capsys.readouterr().err


def test_where_takes_the_export_column_names(three_runs, tmp_path, capsys):
    import csv

    cat, _ = three_runs
    f = tmp_path / "all.csv"
    assert bench("runs", "export", "--csv", f, "--catalog", cat) == 0
    rows = list(csv.DictReader(f.open()))
    capsys.readouterr()
    for col, value in (("tag.batch", "2"), ("run_verdict", "pass"), ("outcome", "complete"),
                       ("param.points", "3"), ("operator", "alice")):
        assert bench("runs", "list", "--catalog", cat, "--where", f"{col}={value}", "--json") == 0
        got = {r["uid"] for r in json.loads(capsys.readouterr().out)}
        assert got == {r["uid"] for r in rows if r[col] == value}, col
    assert bench("runs", "list", "--catalog", cat, "--where", "batch=2", "--json") == 0   # a bare tag name
    assert len(json.loads(capsys.readouterr().out)) == 2


def test_runs_show_prints_the_whole_fits_json(three_runs, capsys):
    cat, runs = three_runs
    with Catalog(cat) as c:
        r = c.query()[0]
    assert bench("runs", "show", r["uid"], "--catalog", cat) == 0
    text = capsys.readouterr().out
    block = text.split("  fits:\n", 1)[1]
    assert json.loads("\n".join(ln[4:] for ln in block.splitlines())) == r["fits"]


def test_export_lists_runs_without_measurements(stopped, tmp_path):
    import csv

    cat, _ = stopped
    f = tmp_path / "x.csv"
    assert bench("runs", "export", "--csv", f, "--catalog", cat) == 0
    (row,) = list(csv.DictReader(f.open()))
    assert row["outcome"] == "safety stop" and row["measurement"] == "" and row["run_verdict"] == ""


def test_the_default_catalogue_is_per_user_or_per_station(tmp_path, monkeypatch):
    from bench.campaigns.catalog import catalog_path

    monkeypatch.delenv("BENCH_CATALOG")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.chdir(tmp_path)
    assert catalog_path() == tmp_path / "data" / "continuum-bench" / "catalog.sqlite"   # not ./logs/
    station = tmp_path / "station.toml"
    text = SIM_CONFIG_PATH.read_text().replace('name = "sim"', 'name = "sim"\ncatalog = "runs.sqlite"')
    station.write_text(text)
    assert catalog_path(config=station) == tmp_path / "runs.sqlite"
    assert bench("runs", "list", "--config", station) == 2          # the station's: not made yet
    assert catalog_path("mine.sqlite", config=station) == Path("mine.sqlite")
    monkeypatch.setenv("BENCH_CATALOG", str(tmp_path / "env.sqlite"))
    assert catalog_path(config=station) == tmp_path / "env.sqlite"
    from drivers.config import load_config

    load_config(station)                       # the config accepts the key


def test_the_test_suite_never_uses_the_real_per_user_catalogue():
    import os

    assert os.environ["BENCH_CATALOG"].startswith(os.environ["XDG_DATA_HOME"].rsplit("/", 1)[0])
    assert not os.environ["XDG_DATA_HOME"].startswith(str(Path.home()))


def test_a_sweep_point_that_ends_in_a_safety_stop_is_catalogued_and_resumed(tmp_path, capsys):
    """A spring 100x too stiff overloads the load cell: that point's run is a safety stop, catalogued
    with its log and outcome (not retried on top of it); a resume runs it again, the first log kept."""
    argv = ["sweep", "spring-calibration", "--sim", *SHORT, "--param", "plant.spring_k_n_per_m=43:5000:2",
            "--out", tmp_path / "sw", "--catalog", tmp_path / "c.sqlite", "--jobs", "1", "--no-progress"]
    assert bench(*argv) == 1
    err = capsys.readouterr().err
    assert "point 1 seed 1: safety stop:" in err and "Traceback" not in err, err
    with Catalog(tmp_path / "c.sqlite") as c:
        first = {r["outcome"]: r for r in c.query()}
    assert set(first) == {"complete", "safety stop"} and first["safety stop"]["verdict"] is None
    assert bench(*argv) == 1                        # resumed: the stopped point only, stopped again
    out = capsys.readouterr().out
    assert "1 already catalogued" in out, out
    with Catalog(tmp_path / "c.sqlite") as c:
        runs = c.query()
    stopped = [r for r in runs if r["outcome"] == "safety stop"]
    assert len(stopped) == 2 and all(Path(r["log_path"]).is_file() for r in stopped)
    assert len({r["log_path"] for r in stopped}) == 2                      # the first one set aside
