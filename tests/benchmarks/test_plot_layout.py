"""The map plots: to scale, framed on the data, truth drawn over the estimates, start and
goal marked, axes labelled with units, a colour bar where colour means something."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import plots

X = np.linspace(0, 10, 50)
TRUE = np.column_stack([X, np.zeros(50), np.zeros(50)])
EST = TRUE + [0, 0.1, 0]
WALLS = [[0, -1, 10, -1], [0, 1, 10, 1], [0, -1, 0, 1]]


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions save, kept for inspection."""
    kept = []
    real = plots._save

    def save(fig, path):
        kept.append(fig)
        return real(fig, path)

    monkeypatch.setattr(plots, "_save", save)
    return kept


def lines_by_label(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def test_trajectories_truth_on_top_with_markers(tmp_path, figures):
    plots.plot_trajectories(tmp_path / "t.png", WALLS, TRUE, {"a": EST, "b": EST + 0.05},
                            goal=(9.5, 0.0))
    ax = figures[-1].axes[0]
    lines = lines_by_label(ax)
    assert lines["true path"].get_zorder() > max(lines[n].get_zorder() for n in ("a", "b"))
    for marker in ("start", "goal", "end (true)"):
        assert lines[marker].get_zorder() > lines["true path"].get_zorder()
    assert lines["goal"].get_xydata().tolist() == [[9.5, 0.0]]
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax.get_aspect() == 1.0
    x0, x1 = ax.get_xlim()
    assert x0 == pytest.approx(-plots.MARGIN_M) and x1 == pytest.approx(10.05 + plots.MARGIN_M)


def test_error_along_path_has_a_colour_bar_in_metres(tmp_path, figures):
    plots.plot_error_along_path(tmp_path / "e.png", WALLS, TRUE, EST, goal=(9.5, 0.0))
    fig = figures[-1]
    colorbars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(colorbars) == 1
    labels = colorbars[0].get_xlabel() + colorbars[0].get_ylabel()
    assert labels == "position error [m]"
    ax = fig.axes[0]
    assert lines_by_label(ax)["true path"].get_zorder() > ax.collections[-1].get_zorder()


def test_update_times_show_the_targets(tmp_path, figures):
    plots.plot_update_times(tmp_path / "u.png", {"a": np.full(20, 1e-4), "b": np.full(20, 1e-3)},
                            median_targets_s={"a": 2e-4}, p99_target_s=13.3e-3)
    ax = figures[-1].axes[0]
    lines = lines_by_label(ax)
    assert lines["median target"].get_ydata().tolist() == [pytest.approx(0.2)]
    assert lines["p99 target (13.3 ms)"].get_ydata()[0] == pytest.approx(13.3)
    assert "[ms]" in ax.get_ylabel()
