"""The exit codes of every `bench` command, in one table.

`CODES` says what each code means for every command; `COMMANDS` what it means for each command (a
command lists only the codes it can return). The CLI appends a command's row to its ``--help``
(`epilog`); the tables of README.md and docs/logs.md are generated from here (``python -m
bench.exit_codes --markdown``) and checked against it by tests/test_exit_codes.py, which also runs the
commands into their codes.
"""

from __future__ import annotations

import sys

OK, NO, USAGE, SAFETY_STOP, NO_ANSWER, INTERNAL, SIGINT, SIGTERM = 0, 1, 2, 3, 4, 70, 130, 143

#: what a code means, whatever the command
CODES: dict[int, str] = {
    OK: "done: every verdict pass or marginal",
    NO: "the result says no: a verdict fail, a damaged log, a fit that does not identify its parameters, "
        "runs of a demo or a sweep that did not complete",
    USAGE: "bad input or output: one line on stderr naming what, where and how to fix it; nothing moved, "
           "nothing written",
    SAFETY_STOP: "a safety stop: the safety layer stopped the motion; the log is kept",
    NO_ANSWER: "a device did not answer: nothing moved (check power, bus and node ids)",
    INTERNAL: "an internal error (a bug): the traceback is printed; please report it",
    SIGINT: "interrupted by SIGINT (Ctrl-C): motion stopped, the log closed",
    SIGTERM: "terminated by SIGTERM (a second SIGTERM too): motion stopped, the log closed",
}

_SIGNALS = {SIGINT: "interrupted (SIGINT)", SIGTERM: "terminated (SIGTERM)"}
_BUG = {INTERNAL: "a bug"}

#: per command: code → what it means there (every code a command can return, and only those)
COMMANDS: dict[str, dict[int, str]] = {
    "run": {OK: "verdict pass or marginal (a --dry-run: the plan checks out)", NO: "verdict fail",
            USAGE: "bad arguments or config, an --out that cannot be written or holds the completed run",
            SAFETY_STOP: "safety stop (log kept and catalogued)",
            NO_ANSWER: "a device did not answer before the first step (log kept and catalogued)",
            **_BUG, SIGINT: "aborted by the operator (actuators stopped, parked)",
            SIGTERM: "terminated (actuators stopped, not parked)"},
    "demo": {OK: "every experiment ran and was re-scored", NO: "an experiment did not run or a re-score "
             "failed (the others' files are kept)", USAGE: "bad arguments, an --out that cannot be written "
             "or holds a demo (without --force)", **_BUG, **_SIGNALS},
    "sweep": {OK: "every run scored", NO: "a run failed twice or the Dask scheduler went away (what "
              "finished is catalogued; the same command resumes)", USAGE: "bad arguments, an unwritable "
              "--out, a --dask address that is not a Dask scheduler", **_BUG, **_SIGNALS},
    "replay": {OK: "every verdict pass or marginal", NO: "a verdict fail",
               USAGE: "a log that cannot be replayed (damaged, unfinished, not a bench run; nothing written "
                      "for it), bad arguments, an existing output without --force", **_BUG, **_SIGNALS},
    "fit": {OK: "converged, every parameter identified", NO: "not converged, or a parameter the data do "
            "not identify (said why)", USAGE: "bad input or output", **_BUG, **_SIGNALS},
    "report": {OK: "written", USAGE: "bad input or output", **_BUG, **_SIGNALS},
    "plant-sensitivity": {OK: "printed (with --write: the table written)",
                          USAGE: "not a built-in experiment with a simulated plant that declares tuned "
                                 "readings, a bad --step", **_BUG, **_SIGNALS},
    "experiments": {OK: "listed", USAGE: "an unknown experiment, an experiment file that does not load",
                    **_BUG, **_SIGNALS},
    "runs": {OK: "done (index: every log read)", USAGE: "not a catalogue or a damaged one, a filter naming "
             "nothing the catalogue knows, index: a log that cannot be read, bad arguments", **_BUG,
             **_SIGNALS},
    "devices": {OK: "every device answered", USAGE: "bad config (a missing calibration file too)",
                SAFETY_STOP: "a device faulted while listening", NO_ANSWER: "a device never answered",
                **_BUG, **_SIGNALS},
    "jog": {OK: "done", USAGE: "bad arguments, not homed (--home), outside the limits",
            SAFETY_STOP: "safety stop", NO_ANSWER: "the actuator did not answer", **_BUG, **_SIGNALS},
    "tare": {OK: "done", USAGE: "bad arguments", SAFETY_STOP: "safety stop",
             NO_ANSWER: "the sensor did not answer", **_BUG, **_SIGNALS},
    "vision": {OK: "written / measured", USAGE: "unreadable images (named), no board, no --plane, bad or "
               "existing output", **_BUG, **_SIGNALS},
    "info": {OK: "the file is intact", NO: "truncated, corrupt or partly undecodable",
             USAGE: "not a readable MCAP file", **_BUG, **_SIGNALS},
    "recover": {OK: "recovered (what was dropped is listed)", USAGE: "bad input or output", **_BUG,
                **_SIGNALS},
    "export": {OK: "written", USAGE: "bad input or output, nothing to export (nothing written)", **_BUG,
               **_SIGNALS},
    "import": {OK: "written", USAGE: "bad input or output, no frames (nothing written)", **_BUG, **_SIGNALS},
    "dbc": {OK: "written", USAGE: "bad input or output", **_BUG, **_SIGNALS},
    "layout": {OK: "written", USAGE: "bad input or output", **_BUG, **_SIGNALS},
    "new": {OK: "written (the experiment, its TOML and its tests)", USAGE: "a bad or registered name, "
            "files that exist already, an unwritable --dir", **_BUG, **_SIGNALS},
    "view": {OK: "served", USAGE: "bad input (a missing or unreadable log), a bad address", **_BUG,
             **_SIGNALS},
    "sim": {OK: "done (serve: until a stop request; SIGINT / SIGTERM: closed cleanly)",
            USAGE: "bad arguments or config (serve: an in-process bus, no [operator] channel, an address in "
                   "use)", NO_ANSWER: "the served bench did not answer or refused the request (said why)",
            **_BUG, **_SIGNALS},
}


def epilog(command: str) -> str:
    """The 'Exit status' paragraph of a command's --help."""
    row = COMMANDS[command]
    return "Exit status: " + "; ".join(f"{code} {text}" for code, text in row.items()) + \
        ". Every command's codes: docs/logs.md."


def markdown(part: str = "all") -> str:
    """The tables: "codes" (README.md) — what each code means; "all" (docs/logs.md) — that, then what
    each command's codes mean."""
    lines = ["| code | meaning (every command) |", "|---|---|"]
    lines += [f"| {c} | {t} |" for c, t in CODES.items()]
    if part == "codes":
        return "\n".join(lines)
    shown = [c for c in CODES if c not in (INTERNAL, SIGINT, SIGTERM)]
    lines += ["", "| command | " + " | ".join(str(c) for c in shown) + " |",
              "|---|" + "---|" * len(shown)]
    for cmd, row in COMMANDS.items():
        lines.append(f"| `bench {cmd}` | " + " | ".join(row.get(c, "") for c in shown) + " |")
    lines += ["", f"Every command also exits {INTERNAL} on a bug, {SIGINT} on SIGINT and {SIGTERM} on "
              "SIGTERM."]
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - `python -m bench.exit_codes --markdown [codes]`
    if sys.argv[1:2] != ["--markdown"] or sys.argv[2:] not in ([], ["codes"]):
        sys.exit("usage: python -m bench.exit_codes --markdown [codes]")
    print(markdown(*sys.argv[2:]))
