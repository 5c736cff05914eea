import argparse

import pytest

from bench import __version__
from bench.cli import build_parser, main


def _subcommands(parser: argparse.ArgumentParser, prefix=()):
    """Every (sub)command path of the parser, e.g. ("vision", "calibrate")."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name)
                yield from _subcommands(sub, (*prefix, name))


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert __version__ in capsys.readouterr().out


def test_every_subcommand_has_help(capsys):
    paths = list(_subcommands(build_parser()))
    names = {p[0] for p in paths}
    assert {"demo", "run", "replay", "devices", "vision", "info"} <= names, names
    for path in paths:
        with pytest.raises(SystemExit) as exc:
            main([*path, "--help"])
        assert exc.value.code == 0, path
        out = capsys.readouterr().out
        assert "usage:" in out and len(out.splitlines()) > 2, path


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage:" in capsys.readouterr().out


def test_unknown_command_is_an_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
