"""Claims over seeds: a bootstrap interval of a statistic of the runs, and what it says of a claim.

With a handful of seeds a mean hides how much the outcome varies; the percentile bootstrap (Efron 1979)
resamples each group's seeds with replacement and reads the interval off the statistic's spread. A claim
"A is larger than B" is supported when the interval of A - B lies above 0, reversed when it lies below,
and undecided otherwise; "A and B are about equal" is supported when the interval lies within a margin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Interval:
    """A statistic's value on the runs and its bootstrap interval at `level`."""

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


def bootstrap(
    statistic: Callable[..., float], *groups, resamples: int = 10_000, level: float = 0.95, seed: int = 0
) -> Interval:
    """`statistic(*groups)` and its percentile interval, each group (one value per seed) resampled on its own.

    A statistic that comes out infinite in a resample (a run that never reached a rate, say) counts as
    infinite: the interval's end is then infinite, which says that the seeds do not bound it.
    """
    groups = [np.asarray(g, dtype=float) for g in groups]
    if not groups or any(g.ndim != 1 or len(g) < 2 for g in groups):
        raise ValueError(f"every group needs one value per seed and at least 2 seeds, got sizes {[g.shape for g in groups]}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie strictly between 0 and 1, got {level}")
    rng = np.random.default_rng(seed)
    draws = [g[rng.integers(len(g), size=(resamples, len(g)))] for g in groups]
    values = np.array([statistic(*(d[i] for d in draws)) for i in range(resamples)], dtype=float)
    if np.isnan(values).any():
        raise ValueError("the statistic gave NaN on a resample; give never-reached values as inf, not NaN")
    low, high = np.quantile(values, [(1 - level) / 2, (1 + level) / 2], method="inverted_cdf")
    return Interval(float(statistic(*groups)), float(low), float(high), level)


def difference_of_means(a, b) -> float:
    """mean(a) - mean(b)."""
    return float(np.mean(a) - np.mean(b))


def ratio_of_medians(a, b) -> float:
    """median(a) / median(b): how many times b's typical value a's is (inf where b's median is 0 and a's not)."""
    numerator, denominator = float(np.median(a)), float(np.median(b))
    if denominator == 0:
        return float("inf") if numerator > 0 else float("nan")
    return numerator / denominator
