"""`bench new experiment NAME [--dir DIR]`: a working template of a lab's own experiment."""

from __future__ import annotations

import re
import string
from pathlib import Path

TEMPLATES = Path(__file__).resolve().parents[1] / "templates"
#: template file → what it becomes in DIR ({module}: the experiment's module name)
FILES = {"experiment.py.tmpl": "{module}.py", "experiment.toml.tmpl": "{module}.toml",
         "test_experiment.py.tmpl": "test_{module}.py"}


def register(sub) -> None:
    p = sub.add_parser("new", help="write a template: a new experiment (its file, TOML and tests)",
                       description="`bench new experiment NAME [--dir DIR]` writes DIR/NAME.py (the "
                                   "experiment: parameter schema, plan, analysis, plot, fit), DIR/NAME.toml "
                                   "(its parameter values) and DIR/test_NAME.py (pytest tests on the "
                                   "simulated bench, with continuum-bench's pytest plugin): `pytest DIR` "
                                   "passes as generated, `bench run DIR/NAME.py --sim` runs it. Existing "
                                   "files are refused unless --force. docs/api.md explains every part.")
    kinds = p.add_subparsers(dest="what", metavar="KIND")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
    e = kinds.add_parser("experiment", help="a new experiment (file, TOML, tests)",
                         description="Write a working experiment template (see `bench new --help`).")
    e.add_argument("name", metavar="NAME",
                   help="the experiment's name (letters, digits, - and _; e.g. creep)")
    e.add_argument("--dir", default=".", metavar="DIR", help="where to write the files (default: here)")
    e.add_argument("--title", help="the experiment's title (default: a description of the template)")
    e.add_argument("--force", action="store_true", help="replace files that exist")
    e.set_defaults(func=run)


def render(name: str, title: str | None = None) -> dict[str, str]:
    """{file name: text} of the template for experiment `name` (ConfigError for a bad name)."""
    from bench import experiments
    from common.errors import ConfigError

    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]*", name):
        raise ConfigError(f"bench new experiment {name!r}: a name starts with a letter and has letters, "
                          "digits, - and _ only (e.g. creep, step-response)")
    if name in experiments.names():
        raise ConfigError(f"bench new experiment {name!r}: a registered experiment has that name; choose "
                          "another")
    module = name.replace("-", "_").lower()
    cls = "".join(part.capitalize() for part in re.split(r"[-_]", name) if part)
    values = {"name": name, "module": module, "Class": cls,
              "title": (title or f"{name}: spring stiffness from two holds").replace('"', "'")}
    return {out.format(module=module): string.Template((TEMPLATES / tmpl).read_text(encoding="utf-8"))
            .substitute(values) for tmpl, out in FILES.items()}


def run(args) -> int:
    from common.errors import ConfigError
    from common.files import write_text_atomic

    d = Path(args.dir)
    files = render(args.name, args.title)
    there = [f for f in files if (d / f).exists()]
    if there and not args.force:
        raise ConfigError(f"bench new experiment: {', '.join(str(d / f) for f in there)} exist(s); use "
                          "--force to replace, or another --dir / NAME")
    d.mkdir(parents=True, exist_ok=True)
    for f, text in files.items():
        write_text_atomic(d / f, text)
        print(f"wrote {d / f}")
    module = args.name.replace("-", "_").lower()
    print(f"next: bench run {d / (module + '.py')} --sim   |   pytest {d}")
    return 0
