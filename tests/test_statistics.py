import numpy as np
import pytest
from scipy import stats

from minilib import statistics


def _coverage(interval, truth, groups_of_trials):
    hits = [interval(*groups).low <= truth <= interval(*groups).high for groups in groups_of_trials]
    return float(np.mean(hits))


@pytest.mark.parametrize("n", [3, 5])
def test_welchs_interval_covers_a_known_difference_95_percent_of_the_time_at_3_and_5_seeds(n):
    # normal groups of unequal spread (the runs' spread differs between rewards); 3,000 trials give the coverage
    # to about +-0.8 points (one standard error 0.4): the percentile bootstrap gave 87% at 5 seeds and 78% at 3
    rng = np.random.default_rng(n)
    trials = [(rng.normal(1.0, 1.0, n), rng.normal(0.0, 2.0, n)) for _ in range(3000)]
    assert 0.94 <= _coverage(statistics.difference, 1.0, trials) <= 0.97


def test_the_change_of_a_difference_covers_the_truth_at_five_seeds_and_equals_the_difference_of_differences():
    rng = np.random.default_rng(1)
    trials = [tuple(rng.normal(mu, sd, 5) for mu, sd in ((3, 1), (1, 2), (2, 1), (1, 0.5))) for _ in range(3000)]
    assert 0.94 <= _coverage(statistics.change_of_difference, 1.0, trials) <= 0.97
    a, b, c, d = trials[0]
    change = statistics.change_of_difference(a, b, c, d)
    assert change.estimate == pytest.approx((a.mean() - b.mean()) - (c.mean() - d.mean()))


def test_the_interval_is_welchs_the_one_scipy_computes():
    a, b = [3.0, 5.0, 4.0, 6.0, 2.0], [1.0, 0.5, 2.0, 1.5, 1.0]
    expected = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    interval = statistics.difference(a, b)
    assert (interval.low, interval.high) == pytest.approx((expected.low, expected.high))
    single = statistics.mean(a)
    assert (single.low, single.high) == pytest.approx(tuple(stats.ttest_1samp(a, 0).confidence_interval(0.95)))


def test_verdicts_say_supported_reversed_or_undecided():
    assert statistics.Interval(0.5, 0.2, 0.8).above() == "supported"
    assert statistics.Interval(-0.5, -0.8, -0.2).above() == "reversed"
    assert statistics.Interval(0.1, -0.2, 0.4).above() == "undecided"
    assert statistics.Interval(3.0, 1.5, 4.0).above(1.0) == "supported"  # a ratio against 1
    assert statistics.Interval(0.01, -0.05, 0.05).within(0.1) == "supported"
    assert statistics.Interval(0.5, 0.3, 0.7).within(0.1) == "reversed"
    assert statistics.Interval(0.05, -0.05, 0.2).within(0.1) == "undecided"


def test_identical_groups_give_a_difference_of_exactly_zero():
    same = statistics.difference([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    assert (same.estimate, same.low, same.high) == (0.0, 0.0, 0.0)


def test_a_ratio_is_of_geometric_means_and_a_run_that_never_reached_the_goal_leaves_it_unbounded_on_its_side():
    slow, fast = [400.0, 600.0, 500.0, 450.0, 550.0], [100.0, 120.0, 80.0, 100.0, 90.0]
    found = statistics.ratio(slow, fast)
    assert found.estimate == pytest.approx(np.exp(np.log(slow).mean() - np.log(fast).mean()))
    assert 1 < found.low < found.estimate < found.high < np.inf and found.above(1.0) == "supported"
    late = statistics.ratio([400.0, np.inf, 600.0, np.inf, 500.0], fast, censored_at=1000.0)
    assert late.high == np.inf and late.low > 1  # at least this many times slower
    assert statistics.ratio(fast, [400.0, np.inf, 600.0, np.inf, 500.0], censored_at=1000.0).low == 0.0


def test_a_change_of_ratio_is_the_ratio_of_two_ratios_and_its_censored_groups_bound_it_on_their_side():
    slow, fast = [400.0, 600.0, 500.0, 450.0, 550.0], [100.0, 120.0, 80.0, 100.0, 90.0]
    even = [100.0, 130.0, 90.0, 110.0, 95.0]
    grown = statistics.change_of_ratio(slow, fast, even, fast)
    expected = statistics.ratio(slow, fast).estimate / statistics.ratio(even, fast).estimate
    assert grown.estimate == pytest.approx(expected) and grown.above(1.0) == "supported"
    assert statistics.change_of_ratio(even, fast, slow, fast).above(1.0) == "reversed"
    never = [400.0, np.inf, 600.0, np.inf, 500.0]
    assert statistics.change_of_ratio(never, fast, even, fast, censored_at=1000.0).high == np.inf  # at least
    assert statistics.change_of_ratio(slow, fast, never, fast, censored_at=1000.0).low == 0.0  # at most
    assert statistics.change_of_ratio(slow, never, even, fast, censored_at=1000.0).low == 0.0


def test_bad_groups_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="at least 2 seeds"):
        statistics.difference([1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="must be finite"):
        statistics.difference([np.nan, 1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="censored_at"):
        statistics.ratio([np.inf, 1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="one weight per group"):
        statistics.contrast((1, -1, 1), [1.0, 2.0], [2.0, 3.0])
