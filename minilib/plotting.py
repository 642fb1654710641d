"""Figures in the paper's style: a mean curve per method with a shaded band over seeds, ratios with their intervals;
saved to figures/."""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from minilib import budget
from minilib.statistics import Interval

FIGURES_DIR = Path(__file__).resolve().parents[1] / "figures"


def mean_with_band(
    ax: plt.Axes, x: np.ndarray, per_seed: np.ndarray, label: str, color: str | None = None, **line_kwargs
) -> None:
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


def ratio_intervals(ax: plt.Axes, intervals: dict[str, Interval], references: dict[float, str]) -> None:
    """One ratio per setting on a log axis: its estimate, a bar for its interval (an arrow to the axis' edge on a
    side where the interval has no end, a run that never reached the goal), and a dotted line at each reference."""
    finite = [v for i in intervals.values() for v in (i.low, i.estimate, i.high) if 0 < v < np.inf]
    top, bottom = max([*finite, *references]) * 3, min([*finite, *references]) / 3
    for x, interval in enumerate(intervals.values()):
        ax.plot([x, x], [max(interval.low, bottom), min(interval.high, top)], color="tab:blue", lw=2.5, solid_capstyle="butt")
        ax.plot(x, interval.estimate, "o", color="tab:blue", ms=7)
        for unbounded, edge in ((np.isinf(interval.high), top), (interval.low <= 0, bottom)):
            if unbounded:
                ax.annotate(
                    "", xy=(x, edge), xytext=(x, interval.estimate), arrowprops=dict(arrowstyle="->", color="tab:blue")
                )
    for value, label in references.items():
        ax.axhline(value, color="grey", ls=":", lw=1)
        ax.text(-0.45, value, label, va="bottom", ha="left", fontsize=8, color="grey")
    ax.set_xticks(range(len(intervals)), list(intervals), fontsize=9)
    ax.set(yscale="log", ylim=(bottom, top), xlim=(-0.5, len(intervals) - 0.5))


def draw_method(ax: plt.Axes) -> None:
    """The paper's Figure 1 as boxes and arrows: the agent acts, K forward models predict phi(s_{t+1}) from
    (phi(s_t), a_t), and the variance of their predictions is the agent's intrinsic reward (eq. 1)."""

    def box(x, y, text, colour):
        return ax.text(
            x,
            y,
            text,
            ha="center",
            va="center",
            fontsize=10,
            bbox=dict(boxstyle="round,pad=0.5", facecolor=colour, alpha=0.25, edgecolor=colour),
        )

    def arrow(start, end, label="", where=(0.0, 0.0)):
        ax.annotate(
            "",
            xy=(0.5, 0.5),
            xycoords=end,
            xytext=(0.5, 0.5),
            textcoords=start,
            arrowprops=dict(arrowstyle="->", lw=1.2, patchA=start.get_bbox_patch(), patchB=end.get_bbox_patch()),
        )
        if label:
            ax.text(*where, label, fontsize=9, style="italic", ha="center")

    env = box(0.10, 0.80, "environment", "tab:grey")
    agent = box(0.10, 0.20, "policy $\\pi(a \\mid s)$\n(PPO, or eq. 2)", "tab:green")
    phi = box(0.36, 0.80, "features $\\phi(s_t)$", "tab:orange")
    models = [
        box(0.62, y, f"$f_{{{name}}}(\\phi(s_t), a_t)$", "tab:blue") for y, name in ((0.85, "1"), (0.62, "2"), (0.39, "K"))
    ]
    ax.text(0.62, 0.505, "...", ha="center", fontsize=12)
    reward = box(0.88, 0.20, "intrinsic reward\n$r_t$ = variance of the\nK predictions (eq. 1)", "tab:red")
    arrow(env, agent, "$s_t$", (0.045, 0.50))
    arrow(env, phi)
    for model in models:
        arrow(phi, model)
        arrow(model, reward)
    arrow(agent, models[-1], "$a_t$, to every model", (0.34, 0.33))
    arrow(reward, agent, "the reward the policy maximises", (0.50, 0.12))
    ax.text(0.86, 0.60, "each predicts\n$\\phi(s_{t+1})$", fontsize=9, style="italic", ha="center")
    ax.set(xlim=(0, 1), ylim=(0, 1))
    ax.axis("off")


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """The mean of each value and the `window - 1` before it (fewer at the start), NaNs left out."""
    values = np.asarray(values, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.array([np.nanmean(values[max(0, i - window + 1) : i + 1]) for i in range(len(values))])


def save_figure(fig: plt.Figure, name: str) -> Path | None:
    """Write `figures/<name>.png` at the course and paper budgets; the quick budget (CI) writes nothing."""
    if budget.current() == "quick":
        return None
    FIGURES_DIR.mkdir(exist_ok=True)
    path = FIGURES_DIR / f"{name}.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path
