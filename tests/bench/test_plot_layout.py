"""The plots a person looks at: 000 Fig 9 (shapes vs length) is not squashed to a line and its legend
hides no curve; 002 Fig 13's panel A legend covers no data and its title fits its panel. Checked on
the drawn figure (the artists' window extents), with series shaped like the experiments' own."""

from __future__ import annotations

import numpy as np
import pytest

import bench.analysis.plotting
from bench import experiments


@pytest.fixture
def figures(monkeypatch):
    """The figures a plot function saves, drawn, instead of written."""
    saved = []

    def keep(fig, d, fname):
        fig.canvas.draw()
        saved.append((fname, fig))
        return fname

    monkeypatch.setattr(bench.analysis.plotting, "save", keep)
    yield saved
    plt = bench.analysis.plotting.pyplot()
    for _, fig in saved:
        plt.close(fig)


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _points_px(ax):
    """Every plotted data point of `ax` in display coordinates."""
    pts = [ln.get_xydata() for ln in ax.get_lines() if len(ln.get_xydata())]
    return ax.transData.transform(np.vstack(pts))


def _shape_series():
    lengths = [0.2, 0.35, 0.45, 0.6, 0.75]
    pred, meas = [], []
    for L in lengths:   # (a sag, b along the base) in m, a cantilever-like sag growing with L
        b = np.linspace(0.0, L, 30)
        a = 0.18 * b ** 3 / 0.75 ** 2
        pred.append(np.c_[a, b].tolist())
        meas.append(np.c_[a * 0.95, b][::3].tolist())
    return {"lengths_m": lengths, "predicted": pred, "measured": meas, "measured_centreline": meas,
            "errors": [{"EE_d": 1e-3 * L, "AE_d": 5e-4 * L} for L in lengths], "model": "paper", "sam": True}


def _notched_series():
    forces = []
    for f in (3.0, 5.0, 7.0):
        z = np.linspace(0.0015, 0.064, 8)
        x = 0.003 * f * (z / 0.064) ** 2
        forces.append({"target_n": f, "force_n": f - 0.01, "measured": np.c_[x, z].tolist(),
                       "static": np.c_[x * 1.01, z].tolist(), "pcc": np.c_[x * 0.98, z].tolist(),
                       "errors_static_mm": list(np.linspace(0.01, 0.08 * f, 8))})
    return {"forces": forces}


def test_fig9_is_readable_and_its_legend_hides_no_curve(figures, tmp_path):
    experiments.get("shape-vs-length").plots[0](_shape_series(), tmp_path, "s")
    fig = dict(figures)["s-fig9.png"]
    (ax,) = fig.axes
    box = ax.get_window_extent()
    assert box.height / box.width > 0.3, (box.width, box.height)    # not a line across the page
    legend = ax.get_legend().get_window_extent()
    assert not _overlaps(legend, box), "the legend sits on the curves"
    if "drawn ×" not in ax.get_ylabel():
        assert ax.get_aspect() in (1.0, "equal")                      # to scale, or said that it is not


def test_fig13_panel_a_legend_covers_no_data_and_titles_fit(figures, tmp_path):
    experiments.get("notched-shape").plots[0](_notched_series(), tmp_path, "n")
    fig = dict(figures)["n-fig13.png"]
    a, b = fig.axes[:2]
    renderer = fig.canvas.get_renderer()
    leg = a.get_legend()
    if leg is not None:
        ext = leg.get_window_extent(renderer)
        for x, y in _points_px(a):
            assert not (ext.x0 <= x <= ext.x1 and ext.y0 <= y <= ext.y1), "panel A's legend covers a point"
    title = a.title.get_window_extent(renderer)
    assert not _overlaps(title, b.get_window_extent(renderer))
    assert not _overlaps(title, b.title.get_window_extent(renderer))
    assert title.width <= a.get_window_extent(renderer).width * 1.05, "panel A's title is wider than A"
