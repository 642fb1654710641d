import numpy as np


def test_a_rolling_mean_averages_the_window_before_each_point_and_skips_nans():
    from minilib.plotting import rolling_mean

    np.testing.assert_allclose(rolling_mean(np.array([1.0, 3.0, np.nan, 5.0]), 2), [1.0, 2.0, 3.0, 5.0])
