"""Claims over seeds: an interval for a statistic of the runs, and what it says of a claim.

With a handful of seeds a mean hides how much the outcome varies. Every verdict of the project comes from a
Welch t interval (Welch 1947, with Satterthwaite's degrees of freedom) for a contrast of the groups' means: a
difference D - PE, or a change of a difference (D - PE with sticky actions) - (D - PE without). At 3 and 5
seeds its coverage holds where the percentile bootstrap's does not (`benchmarks/interval_coverage.py`
simulates both: the bootstrap resamples so few seeds that its spread is too narrow, and covers a known
difference about 87% of the time at 5 seeds and 78% at 3 where 95% is asked). A ratio of how long two methods
take to reach a goal is the same interval on the log scale (a ratio of geometric means).

A claim "A is larger than B" is supported when the interval of A - B lies above 0, reversed when it lies
below, and undecided otherwise; "A and B are about equal" is supported when the interval lies within a margin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import stats

VERDICT_LETTERS = {"supported": "S", "reversed": "R", "undecided": "u"}  # a verdict in one letter, for verdicts in time


@dataclass(frozen=True)
class Interval:
    """A statistic's value on the runs and its interval at `level`."""

    estimate: float
    low: float
    high: float
    level: float = 0.95

    def above(self, null: float = 0.0) -> str:
        """The verdict on "the statistic exceeds `null`" (0 for a difference, 1 for a ratio)."""
        return "supported" if self.low > null else "reversed" if self.high < null else "undecided"

    def within(self, margin: float) -> str:
        """The verdict on "the statistic is about 0": supported when the whole interval lies within +-margin,
        reversed when it lies wholly outside, undecided otherwise."""
        if -margin <= self.low and self.high <= margin:
            return "supported"
        return "reversed" if self.low > margin or self.high < -margin else "undecided"

    def __str__(self) -> str:
        return f"{self.estimate:+.3g} [{self.low:+.3g}, {self.high:+.3g}]"


def _groups(groups) -> list[np.ndarray]:
    groups = [np.asarray(g, dtype=float) for g in groups]
    if not groups or any(g.ndim != 1 or len(g) < 2 for g in groups):
        raise ValueError(f"every group needs one value per seed and at least 2 seeds, got sizes {[g.shape for g in groups]}")
    if any(not np.isfinite(g).all() for g in groups):
        raise ValueError("every value must be finite; give a run that never reached a goal to ratio(..., censored_at=)")
    return groups


def contrast(weights: Sequence[float], *groups, level: float = 0.95) -> Interval:
    """sum_i w_i mean(group_i) and its Welch t interval: standard error sqrt(sum_i w_i^2 s_i^2 / n_i), degrees of
    freedom by Welch-Satterthwaite. The groups (one value per seed) are independent, each with its own variance."""
    groups = _groups(groups)
    if len(weights) != len(groups):
        raise ValueError(f"one weight per group: {len(weights)} weights for {len(groups)} groups")
    if not 0 < level < 1:
        raise ValueError(f"level must lie strictly between 0 and 1, got {level}")
    weights = np.asarray(weights, dtype=float)
    estimate = float(sum(w * g.mean() for w, g in zip(weights, groups)))
    parts = np.array([w**2 * g.var(ddof=1) / len(g) for w, g in zip(weights, groups)])
    variance = parts.sum()
    if variance == 0:  # every group constant: the contrast is known exactly
        return Interval(estimate, estimate, estimate, level)
    dof = variance**2 / sum(p**2 / (len(g) - 1) for p, g in zip(parts, groups))
    half = stats.t.ppf((1 + level) / 2, dof) * np.sqrt(variance)
    return Interval(estimate, float(estimate - half), float(estimate + half), level)


def difference(a, b, level: float = 0.95) -> Interval:
    """mean(a) - mean(b), Welch's interval."""
    return contrast((1, -1), a, b, level=level)


def change_of_difference(a, b, c, d, level: float = 0.95) -> Interval:
    """(mean(a) - mean(b)) - (mean(c) - mean(d)): how much a setting changes a difference, Welch's interval."""
    return contrast((1, -1, -1, 1), a, b, c, d, level=level)


def mean(a, level: float = 0.95) -> Interval:
    """mean(a), Student's t interval."""
    return contrast((1,), a, level=level)


def ratio(a, b, censored_at: float | None = None, level: float = 0.95) -> Interval:
    """How many times b's typical value a's is, for positive values such as samples to reach a goal: the ratio of
    geometric means, exp of the Welch interval of mean(log a) - mean(log b).

    A run that never reached the goal is given as inf and counts as having needed `censored_at` (its length), at
    least what it needed: where a holds one, the ratio is at least the interval's low end and its high end is
    inf; where b holds one, its low end is 0.
    """
    return ratio_contrast((1, -1), a, b, censored_at=censored_at, level=level)


def change_of_ratio(a, b, c, d, censored_at: float | None = None, level: float = 0.95) -> Interval:
    """(a / b) / (c / d) of geometric means: how many times a setting multiplies a ratio, Welch's interval on the
    log scale, censored runs as in `ratio`."""
    return ratio_contrast((1, -1, -1, 1), a, b, c, d, censored_at=censored_at, level=level)


def ratio_contrast(weights: Sequence[float], *groups, censored_at: float | None = None, level: float = 0.95) -> Interval:
    """prod_i gm(group_i)^w_i, exp of `contrast` on the logs, for positive values. A group holding a run that never
    reached the goal (inf, counted at `censored_at`) makes the product a lower bound where its weight is positive
    (the interval's high end inf) and an upper bound where it is negative (its low end 0)."""
    groups = [np.asarray(g, dtype=float) for g in groups]
    if any((g <= 0).any() for g in groups):
        raise ValueError("a ratio of geometric means needs positive values")
    censored = [bool(np.isinf(g).any()) for g in groups]
    if any(censored):
        if censored_at is None:
            raise ValueError("a group holds a run that never reached the goal (inf): give the runs' length as censored_at")
        groups = [np.where(np.isinf(g), censored_at, g) for g in groups]
    logs = contrast(weights, *(np.log(g) for g in groups), level=level)
    lower_bound = any(c and w > 0 for c, w in zip(censored, weights))
    upper_bound = any(c and w < 0 for c, w in zip(censored, weights))
    low, high = (0.0 if upper_bound else np.exp(logs.low)), (np.inf if lower_bound else np.exp(logs.high))
    return Interval(float(np.exp(logs.estimate)), float(low), float(high), level)
