"""The synthesis of notebook 10: what each verdict reads as against the paper, and notebook 01's claims as intervals."""

import numpy as np

from minilib.experiments import noisy_mnist, synthesis
from minilib.statistics import Interval


def test_an_undecided_sanity_check_reads_consistent_while_an_undecided_lead_is_not_shown():
    across = Interval(-1.0, -3.0, 1.0)
    as_well = synthesis.Verdict("game score", "03", "sanity", "as well", across, across.above())
    better = synthesis.Verdict("game score", "03", "sticky", "better", across, across.above())
    assert (as_well.reading, better.reading) == ("consistent", "not shown")
    below = Interval(-2.0, -3.0, -1.0)
    assert synthesis.Verdict("game score", "03", "sanity", "as well", below, below.above()).reading == "reversed"


def _result(pe_deterministic, pe_stochastic, disagreement_end):
    seeds = len(pe_stochastic)
    curves = {
        "prediction_error": {
            0: np.column_stack([np.ones(seeds), pe_deterministic]),
            1: np.column_stack([np.ones(seeds), pe_stochastic]),
        },
        "disagreement": {c: np.column_stack([np.ones(seeds), disagreement_end]) for c in (0, 1)},
    }
    return noisy_mnist.NoisyMnistResult(None, np.array([0, 1]), curves, {0: 0.0, 1: 0.08})


def test_noisy_mnists_claims_are_supported_only_where_every_seed_shows_them_by_a_margin():
    held = {
        v.claim: v.verdict
        for v in synthesis.noisy_mnist_verdicts(_result([0.01, 0.012, 0.011], [0.08, 0.09, 0.085], [0.01, 0.02, 0.015]))
    }
    assert set(held.values()) == {"supported"}
    # prediction error the same on both classes, disagreement not falling: neither claim holds
    flat = synthesis.noisy_mnist_verdicts(_result([0.08, 0.07, 0.09], [0.07, 0.09, 0.08], [1.1, 0.9, 1.0]))
    assert not any(v.verdict == "supported" for v in flat) and all(v.notebook == "01" for v in flat)
