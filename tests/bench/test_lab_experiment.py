"""A lab's own experiment, written outside the repo from docs/api.md alone, is a first-class citizen:
`bench run FILE --sim`, replay to identical scores, `bench runs list`, `bench sweep FILE`, `bench
fit`, `bench report` and the live view treat it like a built-in; `bench new experiment` writes it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from bench.cli import main
from bench.commands.new import render

ROOT = Path(__file__).resolve().parents[2]


def doc_example() -> tuple[str, str]:
    """The worked example of docs/api.md: (experiment file, its TOML)."""
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    part = text[text.index("## Worked example"):]
    py = re.search(r"```python\n(.*?)```", part, re.S).group(1)
    toml = re.search(r"```toml\n(.*?)```", part, re.S).group(1)
    return py, toml


@pytest.fixture
def lab(tmp_path):
    """The docs' example as a lab would save it: its own directory, nowhere near the package."""
    d = tmp_path / "lab"
    d.mkdir()
    py, toml = doc_example()
    (d / "spring_check.py").write_text(py, encoding="utf-8")
    (d / "spring_check.toml").write_text(toml, encoding="utf-8")
    return d / "spring_check.py"


def test_the_docs_example_is_what_bench_new_writes():
    files = render("spring-check")
    assert doc_example() == (files["spring_check.py"], files["spring_check.toml"])


def _scores(path: Path) -> dict:
    d = json.loads(path.read_text(encoding="utf-8"))
    d.pop("generated_at")
    return d


def test_a_file_experiment_runs_replays_lists_fits_sweeps_and_reports_like_a_builtin(lab, tmp_path, capsys,
                                                                                     monkeypatch):
    cat = str(tmp_path / "catalog.sqlite")
    out = tmp_path / "run"
    assert main(["run", str(lab), "--sim", "--demo-params", "--out", str(out), "--catalog", cat,
                 "--no-progress"]) == 0
    log = out / "spring-check.mcap"
    assert log.exists() and (out / "spring-check.scores.json").exists()
    # replay from the log alone (it records the file it came from) gives the same scores
    assert main(["replay", str(log), "--out", str(tmp_path / "rp"), "--catalog", cat]) == 0
    assert _scores(tmp_path / "rp" / "spring-check.scores.json") == _scores(out / "spring-check.scores.json")
    capsys.readouterr()
    # the catalogue lists it, by its name or by its file
    for ref in ("spring-check", str(lab)):
        assert main(["runs", "list", "--experiment", ref, "--catalog", cat]) == 0
        assert "spring-check" in capsys.readouterr().out
    # the fit its descriptor declares
    assert main(["fit", str(log), "--model", "spring", "--params", "ks"]) == 0
    assert "spring.ks" not in capsys.readouterr().err
    # the report: its title, its headline, its plot
    assert main(["report", str(out)]) == 0
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "spring-check: spring stiffness from two holds" in report
    assert "![spring-check](spring-check.png)" in report
    assert (out / "spring-check.png").exists()
    # a sweep of the file over one of its parameters, catalogued, with its headline in the summary
    sw = tmp_path / "sweep"
    assert main(["sweep", str(lab), "--sim", "--demo-params", "--param", "high_mm=20:30:2", "--out", str(sw),
                 "--catalog", cat, "--jobs", "1", "--no-progress"]) == 0
    summary = (sw / "sweep.md").read_text(encoding="utf-8")
    assert "k_vs_model (%)" in summary and summary.count("| pass |") == 2
    # the file moved: the log says where it was and how to point at it (in a new process: nothing loaded)
    from bench import experiments

    monkeypatch.setattr(experiments, "_FILES", {})
    moved = tmp_path / "elsewhere.py"
    lab.rename(moved)
    lab.with_suffix(".toml").rename(moved.with_suffix(".toml"))
    capsys.readouterr()
    assert main(["replay", str(log), "--out", str(tmp_path / "rp2")]) == 2
    assert "give it with --experiment FILE" in capsys.readouterr().err
    assert main(["replay", str(log), "--out", str(tmp_path / "rp3"), "--experiment", str(moved)]) == 0


def test_a_file_experiment_shows_in_the_live_view(lab, tmp_path):
    """The live server gets the file experiment's run (its /capture and /events) like a built-in's."""
    pytest.importorskip("foxglove")
    from bench.live.server import LiveServer
    from bench.live.session import live_recorder_factory
    from bench.running.runner import run_experiment

    server = LiveServer("127.0.0.1", 0)
    sent: list[str] = []
    write = server.write

    def spy(topic, *a, **kw):
        sent.append(topic)
        return write(topic, *a, **kw)

    server.write = spy
    try:
        o = run_experiment(str(lab), sim=True, demo=True, out_dir=tmp_path / "live", progress=False,
                           interactive=False, print_fn=lambda *a: None,
                           recorder_factory=live_recorder_factory(server, say=lambda s: None))
        server.drain()
    finally:
        stats = server.close()
    assert o.scores.verdict == "pass" and stats.errors == []
    assert {"/capture", "/events", "/loadcells/spring_cell"} <= set(sent)


def test_bench_new_refuses_bad_names_and_existing_files(tmp_path, capsys):
    assert main(["new", "experiment", "creep", "--dir", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["creep.py", "creep.toml", "test_creep.py"]
    assert main(["new", "experiment", "creep", "--dir", str(tmp_path)]) == 2
    assert "exist" in capsys.readouterr().err
    assert main(["new", "experiment", "2creep", "--dir", str(tmp_path / "x")]) == 2
    assert main(["new", "experiment", "friction", "--dir", str(tmp_path / "y")]) == 2
    assert "registered experiment" in capsys.readouterr().err
    assert main(["experiments", str(tmp_path / "creep.py")]) == 0
    assert "creep: creep: spring stiffness from two holds" in capsys.readouterr().out
