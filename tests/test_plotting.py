"""The figures' helpers: rolling means, mean-and-band curves labelled with their seeds, figures written only above quick."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from minilib import plotting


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
