import subprocess
import sys

import pytest

from bench import __version__
from bench.cli import build_parser, main


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert __version__ in capsys.readouterr().out


def test_every_subcommand_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert sub.choices, "no subcommands registered"
    for name in sub.choices:
        r = subprocess.run([sys.executable, "-m", "bench.cli", name, "--help"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, (name, r.stderr)
        assert "usage:" in r.stdout


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage:" in capsys.readouterr().out
