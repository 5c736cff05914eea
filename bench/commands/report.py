"""`bench report DIR`: Markdown + PNG plots of the scored runs in a directory."""

from __future__ import annotations

from pathlib import Path

from common.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser("report", help="write report.md and plots for scored runs",
                       description="Read every NAME.scores.json in DIR and write DIR/report.md with plots "
                                   "mirroring the papers' figures and a 'paper vs this run' table. On a "
                                   "`bench demo` output (DIR/demo.json) it writes the demo's report again "
                                   "from DIR's files — demo parameters, fits vs truth, and the nominal vs "
                                   "fitted verdicts — without re-running anything.")
    p.add_argument("dir", metavar="DIR", help="directory with NAME.scores.json files (e.g. a demo output)")
    p.set_defaults(func=run)


def run(args) -> int:
    from bench.analysis.demo_report import is_demo_dir, write_demo_report
    from bench.analysis.report import write_report

    d = Path(args.dir)
    if not d.is_dir() or not list(d.glob("*.scores.json")):
        raise ConfigError(f"{d}: no *.scores.json here (run `bench run` or `bench demo` first)")
    from bench.record.outputs import check_output_dir

    check_output_dir(d, "report directory")  # writable, before the plots are drawn
    path = write_demo_report(d) if is_demo_dir(d) else write_report(d)
    print(f"report: {path}")
    return 0
