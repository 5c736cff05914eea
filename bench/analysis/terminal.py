"""Markdown for a terminal: tables laid out to its width (long cells wrapped onto continuation
lines), paragraphs filled to it. What `bench demo`, `replay` and `sweep` print; the files they write
(report.md, summary.md, sweep.md) keep the Markdown."""

from __future__ import annotations

import shutil
import textwrap

#: no narrower than this, whatever the terminal says (a pipe: 100)
MIN_WIDTH = 60


def width() -> int:
    """The terminal's width ($COLUMNS, else the terminal, else 100)."""
    return max(MIN_WIDTH, shutil.get_terminal_size((100, 24)).columns)


def _cells(line: str) -> list[str]:
    return [c.strip().replace("**", "") for c in line.strip().strip("|").split("|")]


def _is_rule(line: str) -> bool:
    return set(line.replace("|", "").replace(" ", "")) <= set("-:") and "-" in line


def table(lines: list[str], cols: int) -> list[str]:
    """A Markdown table as aligned text no wider than `cols`: the widest columns are wrapped."""
    rows = [_cells(ln) for ln in lines if not _is_rule(ln)]
    n = max(len(r) for r in rows)
    rows = [r + [""] * (n - len(r)) for r in rows]
    natural = [max(len(r[j]) for r in rows) for j in range(n)]
    widths = list(natural)
    budget = cols - 2 * (n - 1)
    while sum(widths) > budget:
        j = max(range(n), key=lambda k: widths[k])
        if widths[j] <= 10:   # too narrow a terminal for this table: it overflows
            break
        widths[j] -= 1
    out = []
    for i, r in enumerate(rows):
        wrapped = [textwrap.wrap(c, widths[j], break_on_hyphens=False) or [""] for j, c in enumerate(r)]
        for k in range(max(len(w) for w in wrapped)):
            out.append("  ".join((w[k] if k < len(w) else "").ljust(widths[j])
                                 for j, w in enumerate(wrapped)).rstrip())
        if i == 0:
            out.append("  ".join("-" * w for w in widths))
    return out


def for_terminal(text: str, cols: int | None = None) -> str:
    """`text` (Markdown: tables, paragraphs, headings) for a terminal `cols` wide."""
    cols = cols or width()
    out: list[str] = []
    block: list[str] = []

    def flush_table():
        if block:
            out.extend(table(block, cols))
            block.clear()

    for line in text.splitlines():
        if line.lstrip().startswith("|"):
            block.append(line)
            continue
        flush_table()
        if len(line) > cols and not line.startswith(("    ", "\t")):
            out.extend(textwrap.wrap(line, cols, break_on_hyphens=False))
        else:
            out.append(line)
    flush_table()
    return "\n".join(out)
