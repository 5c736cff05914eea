"""What an experiment's plots need: a headless pyplot and an atomic save.

An experiment's plot is ``fn(series, out_dir, stem) -> [png paths]`` (`bench.api.Experiment.plots`):
`series` is its analysis' ``Scores.series`` as written to ``STEM.series.json``. ::

    def plot_hold(series, d, stem):
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(series["t_s"], series["force_n"])
        return [save(fig, d, stem + ".png")]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["pyplot", "save"]


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, d: str | Path, fname: str) -> str:
    """Save `fig` as `d/fname` atomically (a reader never sees half a PNG), close it; the path."""
    from common.files import atomic_write

    p = Path(d) / fname
    fig.tight_layout()
    with atomic_write(p) as tmp:  # the same suffix: matplotlib picks the format from it
        fig.savefig(tmp, dpi=110, bbox_inches="tight", pad_inches=0.05)
    pyplot().close(fig)
    return str(p)
