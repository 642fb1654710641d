"""The figures' helpers: rolling means, mean-and-band curves labelled with their seeds, ratios with their intervals,
figures written only above quick."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from minilib import plotting
from minilib.statistics import Interval


def test_a_rolling_mean_averages_the_window_before_each_point_and_skips_nans():
    np.testing.assert_allclose(plotting.rolling_mean(np.array([1.0, 3.0, np.nan, 5.0]), 2), [1.0, 2.0, 3.0, 5.0])


def test_mean_with_band_labels_the_seed_count_and_checks_shapes():
    fig, ax = plt.subplots()
    plotting.mean_with_band(ax, np.arange(4), np.ones((3, 4)), "method")
    assert ax.get_legend_handles_labels()[1] == ["method (3 seeds)"]
    with pytest.raises(ValueError, match=r"\[n_seeds, 4\]"):
        plotting.mean_with_band(ax, np.arange(4), np.ones((3, 5)), "method")
    plt.close(fig)


def test_the_quick_budget_writes_no_figure(monkeypatch, tmp_path):
    monkeypatch.setenv("MINILIB_BUDGET", "quick")
    monkeypatch.setattr(plotting, "FIGURES_DIR", tmp_path)
    fig = plt.figure()
    assert plotting.save_figure(fig, "x") is None and not any(tmp_path.iterdir())
    monkeypatch.setenv("MINILIB_BUDGET", "course")
    assert plotting.save_figure(fig, "x") == tmp_path / "x.png" and (tmp_path / "x.png").is_file()
    plt.close(fig)


def test_ratio_intervals_draws_each_interval_and_an_arrow_on_each_side_where_it_has_no_end():
    fig, ax = plt.subplots()
    intervals = {"bounded": Interval(2.0, 1.5, 3.0), "a bound": Interval(4.0, 0.5, np.inf), "none": Interval(1.0, 0.0, np.inf)}
    plotting.ratio_intervals(ax, intervals, references={1.0: "no difference", 10.0: "the paper"})
    bars = [line.get_ydata() for line in ax.lines if len(line.get_ydata()) == 2 and line.get_linestyle() == "-"]
    assert [list(map(float, bar)) for bar in bars][0] == [1.5, 3.0]
    bottom, top = ax.get_ylim()
    assert bars[1][1] == top and top > 10 and list(bars[2]) == [bottom, top]  # unbounded: to the axis' edge ...
    assert [type(child).__name__ for child in ax.get_children()].count("Annotation") == 3  # ... with an arrow each way
    assert ax.get_yscale() == "log" and [tick.get_text() for tick in ax.get_xticklabels()] == list(intervals)
    plt.close(fig)
