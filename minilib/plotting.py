"""Figures in the paper's style: a mean curve per method with a shaded band over seeds; saved to figures/."""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from minilib import budget

FIGURES_DIR = Path(__file__).resolve().parents[1] / "figures"


def mean_with_band(ax: plt.Axes, x: np.ndarray, per_seed: np.ndarray, label: str, color: str | None = None, **line_kwargs) -> None:
    """Plot the mean over seeds (rows of `per_seed`) and shade one standard deviation either side.

    NaN entries (a seed with nothing to measure at that point) are left out of that point's statistics.
    """
    per_seed = np.atleast_2d(per_seed)
    if per_seed.shape[1] != len(x):
        raise ValueError(f"per_seed must be [n_seeds, {len(x)}] to match x, got {per_seed.shape}")
    with warnings.catch_warnings():  # a point where no seed has a value stays NaN, silently
        warnings.simplefilter("ignore", RuntimeWarning)
        mean, std = np.nanmean(per_seed, axis=0), np.nanstd(per_seed, axis=0)
    n = per_seed.shape[0]
    (line,) = ax.plot(x, mean, label=f"{label} ({n} seed{'' if n == 1 else 's'})", color=color, **line_kwargs)
    ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.25, linewidth=0)


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """The mean of each value and the `window - 1` before it (fewer at the start), NaNs left out."""
    values = np.asarray(values, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.array([np.nanmean(values[max(0, i - window + 1):i + 1]) for i in range(len(values))])


def save_figure(fig: plt.Figure, name: str) -> Path | None:
    """Write `figures/<name>.png` at the course and paper budgets; the quick budget (CI) writes nothing."""
    if budget.current() == "quick":
        return None
    FIGURES_DIR.mkdir(exist_ok=True)
    path = FIGURES_DIR / f"{name}.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path
