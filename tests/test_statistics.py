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


def test_a_ratio_is_of_geometric_means_and_a_run_that_never_reached_the_goal_counts_at_the_horizon():
    slow, fast = [400.0, 600.0, 500.0, 450.0, 550.0], [100.0, 120.0, 80.0, 100.0, 90.0]
    found = statistics.ratio(slow, fast)
    assert found.estimate == pytest.approx(np.exp(np.log(slow).mean() - np.log(fast).mean()))
    assert 1 < found.low < found.estimate < found.high < np.inf and found.above(1.0) == "supported"
    late = statistics.ratio([400.0, np.inf, 600.0, np.inf, 500.0], fast, censored_at=1000.0)
    restricted = statistics.ratio([400.0, 1000.0, 600.0, 1000.0, 500.0], fast)  # the restricted mean's definition
    assert (late.estimate, late.low, late.high) == pytest.approx((restricted.estimate, restricted.low, restricted.high))
    assert late.horizon == 1000.0 and "count at 1,000" in str(late) and np.isfinite(late.high)


def test_runs_that_all_never_reached_the_goal_give_a_restricted_ratio_of_exactly_one():
    never = [np.inf] * 4
    same = statistics.ratio(never, never, censored_at=1040.0)
    assert (same.estimate, same.low, same.high) == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="censored_at"):
        statistics.ratio(never, [100.0, 200.0])


def test_a_change_of_ratio_is_the_ratio_of_two_ratios():
    slow, fast = [400.0, 600.0, 500.0, 450.0, 550.0], [100.0, 120.0, 80.0, 100.0, 90.0]
    even = [100.0, 130.0, 90.0, 110.0, 95.0]
    grown = statistics.change_of_ratio(slow, fast, even, fast)
    expected = statistics.ratio(slow, fast).estimate / statistics.ratio(even, fast).estimate
    assert grown.estimate == pytest.approx(expected) and grown.above(1.0) == "supported"
    assert statistics.change_of_ratio(even, fast, slow, fast).above(1.0) == "reversed"


def test_an_interval_at_another_level_is_the_one_computed_at_that_level():
    a, b = [3.0, 5.0, 4.0, 6.0, 2.0], [1.0, 0.5, 2.0, 1.5, 1.0]
    for found, direct in (
        (statistics.difference(a, b).at_level(0.99), statistics.difference(a, b, level=0.99)),
        (statistics.ratio(a, b).at_level(0.99), statistics.ratio(a, b, level=0.99)),
    ):
        assert (found.estimate, found.low, found.high, found.level) == pytest.approx(
            (direct.estimate, direct.low, direct.high, 0.99)
        )


def test_as_good_as_is_non_inferiority_against_the_margin():
    assert statistics.Interval(-0.5, -1.5, 0.5).no_worse_than(2.0) == "supported"  # at most 1.5 worse
    assert statistics.Interval(-0.5, -2.5, 1.5).no_worse_than(2.0) == "undecided"  # holds 0 and -2: not "consistent"
    assert statistics.Interval(-5.0, -6.0, -4.0).no_worse_than(2.0) == "reversed"


def test_equivalence_within_a_margin_is_the_two_one_sided_tests_statsmodels_computes():
    # the 90% interval within +-margin is TOST at 5%; both compute Welch's statistic, so they agree on every case
    from statsmodels.stats.weightstats import ttost_ind

    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b, margin = rng.normal(0.0, 1.0, 5), rng.normal(rng.uniform(-1, 1), 2.0, 5), rng.uniform(0.5, 3.0)
        p_value = ttost_ind(a, b, -margin, margin, usevar="unequal")[0]
        assert (statistics.difference(a, b, level=0.90).within(margin) == "supported") == (p_value < 0.05)


def test_the_band_holds_over_all_windows_at_once_where_pointwise_intervals_do_not():
    # 10 independent windows with no true difference: pointwise 95% intervals all hold 0 in about 0.95^10 = 60% of
    # experiments; the band's in at least 95% (Bonferroni); 1,500 trials give each share to about +-1.3 points
    assert statistics.simultaneous_level(30) == pytest.approx(1 - 0.05 / 30)
    rng = np.random.default_rng(4)
    all_held = {0.95: 0, statistics.simultaneous_level(10): 0}
    for _ in range(1500):
        a, b = rng.normal(size=(5, 10)), rng.normal(size=(5, 10))
        for level in all_held:
            intervals = [statistics.difference(a[:, w], b[:, w], level) for w in range(10)]
            all_held[level] += all(interval.low <= 0 <= interval.high for interval in intervals)
    pointwise, band = (count / 1500 for count in all_held.values())
    assert pointwise < 0.70 and band >= 0.94
    with pytest.raises(ValueError, match="at least one"):
        statistics.simultaneous_level(0)


def test_bad_groups_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="at least 2 seeds"):
        statistics.difference([1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="must be finite"):
        statistics.difference([np.nan, 1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="censored_at"):
        statistics.ratio([np.inf, 1.0], [2.0, 3.0])
    with pytest.raises(ValueError, match="one weight per group"):
        statistics.contrast((1, -1, 1), [1.0, 2.0], [2.0, 3.0])
