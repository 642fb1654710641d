import numpy as np
import pytest

from minilib import statistics


def test_the_interval_of_a_difference_covers_the_truth_and_shrinks_with_more_seeds():
    rng = np.random.default_rng(0)
    widths = []
    for n in (5, 50):
        a, b = rng.normal(1.0, 1.0, n), rng.normal(0.0, 1.0, n)
        interval = statistics.bootstrap(statistics.difference_of_means, a, b, resamples=2000)
        assert interval.low <= interval.estimate <= interval.high
        assert interval.estimate == pytest.approx(a.mean() - b.mean())
        widths.append(interval.high - interval.low)
    assert widths[1] < 0.5 * widths[0]


def test_verdicts_say_supported_reversed_or_undecided():
    assert statistics.Interval(0.5, 0.2, 0.8).above() == "supported"
    assert statistics.Interval(-0.5, -0.8, -0.2).above() == "reversed"
    assert statistics.Interval(0.1, -0.2, 0.4).above() == "undecided"
    assert statistics.Interval(3.0, 1.5, 4.0).above(1.0) == "supported"  # a ratio against 1
    assert statistics.Interval(0.01, -0.05, 0.05).within(0.1) == "supported"
    assert statistics.Interval(0.5, 0.3, 0.7).within(0.1) == "reversed"
    assert statistics.Interval(0.05, -0.05, 0.2).within(0.1) == "undecided"


def test_identical_groups_give_a_difference_of_exactly_zero_and_never_reached_runs_an_infinite_end():
    same = statistics.bootstrap(statistics.difference_of_means, [1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    assert (same.estimate, same.low, same.high) == (0.0, 0.0, 0.0)
    late = statistics.bootstrap(
        statistics.ratio_of_medians, [400.0, np.inf, 600.0, np.inf, 500.0], [100.0, 120.0, 80.0, 100.0, 90.0]
    )
    assert late.high == np.inf and late.low > 1


def test_bad_groups_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="at least 2 seeds"):
        statistics.bootstrap(statistics.difference_of_means, [1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="give never-reached values as inf"):
        statistics.bootstrap(statistics.difference_of_means, [np.nan, 1.0], [2.0, 3.0])
