"""What a newcomer sees first: `make demo` / `make test` install quietly (errors only, no setuptools
license warnings), dry runs print numbers as a person writes them, and summaries fit the terminal."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from bench.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_the_install_is_quiet_and_warns_of_nothing():
    make = (ROOT / "Makefile").read_text()
    installs = [ln for ln in make.splitlines() if "pip install" in ln]
    assert installs and all("-qq" in ln for ln in installs), installs
    py = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert isinstance(py["project"]["license"], str)          # SPDX: the table form warns on every build
    assert any(re.fullmatch(r"setuptools>=(\d+)", r) and int(r.split(">=")[1]) >= 77
               for r in py["build-system"]["requires"])


@pytest.mark.parametrize("name", ["spring-calibration", "friction", "hysteresis", "shape-vs-length"])
def test_dry_runs_print_numbers_as_a_person_writes_them(name, capsys):
    assert main(["run", name, "--sim", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "np.float" not in out and "np.int" not in out
    assert not re.search(r"\d\.\d{9,}", out), re.search(r".*\d\.\d{9,}.*", out).group(0)


def test_markdown_tables_are_laid_out_to_the_terminal():
    from bench.analysis.terminal import for_terminal

    long = "x=1.234 (pass); " * 40
    md = f"| experiment | verdict | headline |\n|---|---|---|\n| sam-effect | **marginal** | {long} |\n\n" + \
         "A paragraph " * 60
    text = for_terminal(md, 100)
    assert max(len(ln) for ln in text.splitlines()) <= 100
    assert "**" not in text and "|---" not in text
    assert "".join(text.split()).count("x=1.234") == 40       # nothing lost, only wrapped


def test_the_first_screen_of_the_readme_says_where_the_report_lands_and_how_long_it_takes():
    first = "\n".join((ROOT / "README.md").read_text().splitlines()[:30])
    assert "make demo" in first and "make test" in first
    assert "report.md" in first and "logs/demo-" in first
    assert re.search(r"bench demo`?\s+takes about \d+ s", first), first
    assert re.search(r"make test`?.*?about \d+ minutes", first, re.S), first
    assert "2-core" in first
