import numpy as np
import pytest
import torch

from minilib.experiments import noisy_mnist


def test_measurements_start_at_zero_end_at_the_last_update_and_are_dense_early():
    steps = noisy_mnist.measurement_steps(2000, 40)
    assert steps[0] == 0 and steps[-1] == 2000 and np.all(np.diff(steps) > 0)
    assert np.sum(steps < 200) >= 8  # the curves move early; measure them there


def test_irreducible_error_is_the_population_variance_of_the_next_features():
    next_features = torch.tensor([[1.0, 0.0], [0.0, 0.0], [0.0, 3.0]])
    expected = (np.var([1.0, 0.0, 0.0]) + np.var([0.0, 0.0, 3.0])) / 2
    assert noisy_mnist.irreducible_error(next_features) == pytest.approx(expected)


def test_budgets_give_at_least_three_seeds_and_grow():
    sizes = {b: noisy_mnist.NoisyMnistConfig.for_budget(b) for b in ("quick", "course", "paper")}
    assert all(len(c.seeds) >= 3 for c in sizes.values())
    assert sizes["quick"].n_updates < sizes["course"].n_updates < sizes["paper"].n_updates


def _fake_result(end_disagreement, end_error):
    points = np.arange(3)
    curves = {
        "disagreement": {c: np.array([[1.0, 0.5, end_disagreement[c]]]) for c in (0, 1)},
        "prediction_error": {c: np.array([[1.0, 0.5, end_error[c]]]) for c in (0, 1)},
    }
    return noisy_mnist.NoisyMnistResult(noisy_mnist.NoisyMnistConfig(seeds=(0,)), points, curves, {0: 0.0, 1: 0.0})


def test_claim_ratios_measure_the_fall_the_class_factor_and_the_preference_for_noise():
    ratios = noisy_mnist.claim_ratios(_fake_result({0: 0.01, 1: 0.04}, {0: 0.1, 1: 0.6}))
    assert ratios["disagreement_end_over_start_0"] == pytest.approx([0.01])
    assert ratios["disagreement_end_over_start_1"] == pytest.approx([0.04])
    assert ratios["disagreement_class_factor"] == pytest.approx([4.0])
    assert ratios["prediction_error_stochastic_over_deterministic"] == pytest.approx([6.0])
