"""Claims over seeds: an interval for a statistic of the runs, and what it says of a claim.

With a handful of seeds a mean hides how much the outcome varies. Every verdict of the project comes from a
Welch t interval (Welch 1947, with Satterthwaite's degrees of freedom) for a contrast of the groups' means: a
difference D - PE, or a change of a difference (D - PE with sticky actions) - (D - PE without). At 3 and 5
seeds its coverage holds where the percentile bootstrap's does not (`benchmarks/interval_coverage.py`
simulates both: the bootstrap resamples so few seeds that its spread is too narrow). A ratio of how long two
methods take to reach a goal is the same interval on the log scale (a ratio of geometric means).

One rule reads every interval:

- "A is larger than B": supported when the interval of A - B lies above 0, reversed when it lies below,
  undecided otherwise (`Interval.above`);
- "A is as good as B" (the paper's sanity checks): non-inferiority, supported when the interval lies above
  -margin, reversed when it lies below it (`Interval.no_worse_than`); "A and B are about equal": equivalence,
  supported when the interval lies within +-margin (`Interval.within`). The margin is stated with the claim,
  before its verdict is read; "undecided" stays undecided, never "consistent". Reading a 95% interval against
  the margins is two one-sided tests at 2.5% each (Schuirmann 1987), the TOST that `statsmodels` computes, which
  the tests check it against; statsmodels is not needed to compute it.
- Many windows of the same runs: one primary window (the last) gives a claim's verdict, and the windows are
  read together through a band that holds over all of them at once (`simultaneous_level`, Bonferroni). Holm's
  step-down is more powerful for decisions but gives no intervals, and a max-t band needs the windows'
  correlation, which five seeds estimate too poorly; `benchmarks/verdict_rules_coverage.py` checks that the band
  covers every window at once as often as it states, on windows as correlated as a learning curve's.
- Times to a goal where some runs never reach it (censored at the runs' common length): every run censored at
  the same length, the Kaplan-Meier restricted mean reduces to the mean of min(time, length), so no survival
  library is needed; `ratio(..., censored_at=)` is the ratio of these restricted (geometric) means, an interval
  of a statistic of the runs up to their length. It is not a bound on what longer runs would give (a longer
  horizon moves it either way), and it is reported with its horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from scipy.special import stdtrit  # Student's t quantile; scipy.stats, which wraps it, takes far longer to import

VERDICT_LETTERS = {"supported": "S", "reversed": "R", "undecided": "u"}  # a verdict in one letter, for verdicts in time


@dataclass(frozen=True)
class Interval:
    """A statistic's value on the runs and its interval at `level`."""

    estimate: float
    low: float
    high: float
    level: float = 0.95
    horizon: float | None = None  # for a ratio of times to a goal: the length at which runs that never got there count
    standard_error: float = 0.0  # of the contrast, on the log scale for a ratio
    dof: float = np.inf  # Welch-Satterthwaite degrees of freedom
    log_scale: bool = False  # a ratio: the interval is exp of one on the logs

    def at_level(self, level: float) -> "Interval":
        """The same statistic's interval at another level (for instance `simultaneous_level`)."""
        half = stdtrit(self.dof, (1 + level) / 2) * self.standard_error
        centre = np.log(self.estimate) if self.log_scale else self.estimate
        ends = (np.exp(centre - half), np.exp(centre + half)) if self.log_scale else (centre - half, centre + half)
        return replace(self, low=float(ends[0]), high=float(ends[1]), level=level)

    def above(self, null: float = 0.0) -> str:
        """The verdict on "the statistic exceeds `null`" (0 for a difference, 1 for a ratio)."""
        return "supported" if self.low > null else "reversed" if self.high < null else "undecided"

    def no_worse_than(self, margin: float) -> str:
        """The verdict on "A is as good as B" for an interval of A - B: supported when the whole interval lies above
        -margin (A is at most `margin` worse), reversed when it lies wholly below, undecided otherwise."""
        return self.above(-margin)

    def within(self, margin: float) -> str:
        """The verdict on "the statistic is about 0": supported when the whole interval lies within +-margin,
        reversed when it lies wholly outside, undecided otherwise."""
        if -margin <= self.low and self.high <= margin:
            return "supported"
        return "reversed" if self.low > margin or self.high < -margin else "undecided"

    def __str__(self) -> str:
        restricted = "" if self.horizon is None else f" (runs that never got there count at {self.horizon:,.0f})"
        return f"{self.estimate:+.3g} [{self.low:+.3g}, {self.high:+.3g}]{restricted}"


def simultaneous_level(n_intervals: int, level: float = 0.95) -> float:
    """The level of each of `n_intervals` intervals such that all of them hold at once with probability at least
    `level` (Bonferroni): 1 - (1 - level) / n_intervals. Reading many windows of the same runs at this level, no
    more than 1 - level of experiments show a verdict anywhere that chance alone made."""
    if n_intervals < 1:
        raise ValueError(f"a band needs at least one interval, got {n_intervals}")
    return 1 - (1 - level) / n_intervals


def share_of_gap(better: float, floor: float, share: float) -> float:
    """A margin for "as good as": `share` of the gap between a floor (a random agent's score) and the better
    method's score, so that the margin grows with what there is to lose and is stated before a verdict is read."""
    if not 0 < share < 1:
        raise ValueError(f"the share of the gap lies strictly between 0 and 1, got {share}")
    return share * abs(better - floor)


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
    half = stdtrit(dof, (1 + level) / 2) * np.sqrt(variance)
    return Interval(
        estimate, float(estimate - half), float(estimate + half), level, None, float(np.sqrt(variance)), float(dof)
    )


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

    A run that never reached the goal is given as inf and counts as having needed `censored_at` (the runs' common
    length): the ratio is then of restricted geometric means, min(time, censored_at), an interval for a statistic
    of runs of that length and not a bound (see the module's docstring).
    """
    return ratio_contrast((1, -1), a, b, censored_at=censored_at, level=level)


def change_of_ratio(a, b, c, d, censored_at: float | None = None, level: float = 0.95) -> Interval:
    """(a / b) / (c / d) of geometric means: how many times a setting multiplies a ratio, Welch's interval on the
    log scale, runs that never reached the goal restricted as in `ratio`."""
    return ratio_contrast((1, -1, -1, 1), a, b, c, d, censored_at=censored_at, level=level)


def ratio_contrast(weights: Sequence[float], *groups, censored_at: float | None = None, level: float = 0.95) -> Interval:
    """prod_i gm(group_i)^w_i, exp of `contrast` on the logs, for positive values; a run that never reached the goal
    (inf) counts at `censored_at`, and the interval is of the restricted statistic (see `ratio`)."""
    groups = [np.asarray(g, dtype=float) for g in groups]
    if any((g <= 0).any() for g in groups):
        raise ValueError("a ratio of geometric means needs positive values")
    if censored_at is None and any(np.isinf(g).any() for g in groups):
        raise ValueError("a group holds a run that never reached the goal (inf): give the runs' length as censored_at")
    if censored_at is not None:
        groups = [np.minimum(g, censored_at) for g in groups]
    logs = contrast(weights, *(np.log(g) for g in groups), level=level)
    ends = (float(np.exp(v)) for v in (logs.estimate, logs.low, logs.high))
    return Interval(*ends, level, censored_at, logs.standard_error, logs.dof, log_scale=True)
