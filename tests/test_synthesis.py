"""The synthesis of notebook 10: what each verdict reads as against the paper, and notebook 01's claims as intervals."""

import numpy as np
import pytest

from minilib import statistics
from minilib.experiments import noisy_mnist, results_text, synthesis
from minilib.statistics import Interval


def test_each_kind_of_claim_reads_its_interval_by_its_own_rule_and_undecided_stays_undecided():
    across = Interval(-1.0, -3.0, 1.0)
    as_good_as = synthesis.Verdict("game score", "03", "sanity", "as good as", across, margin=2.0)
    larger = synthesis.Verdict("game score", "03", "sticky", "larger", across, margin=2.0)
    assert (as_good_as.verdict, larger.verdict) == ("undecided", "undecided")
    assert (as_good_as.reading, larger.reading) == ("not shown", "not shown")
    slightly_behind = Interval(-0.5, -1.5, -0.2)  # behind, but by less than the margin
    assert synthesis.Verdict("game score", "03", "sanity", "as good as", slightly_behind, margin=2.0).verdict == "supported"
    assert synthesis.Verdict("game score", "03", "sticky", "larger", slightly_behind, margin=2.0).verdict == "reversed"
    close = Interval(0.02, -0.05, 0.08)
    assert synthesis.Verdict("game score", "02", "about", "about equal", close, margin=0.1).verdict == "supported"


def test_a_ratio_claim_is_read_against_its_null_and_its_margin_is_a_factor():
    ratio = Interval(2.0, 1.6, 2.5, log_scale=True)
    faster = synthesis.Verdict("tabletop", "04", "fewer samples", "larger", ratio, margin=1.25, null=1.0)
    tenfold = synthesis.Verdict("tabletop", "04", "ten times fewer", "larger", ratio, margin=1.25, null=10.0)
    assert (faster.verdict, tenfold.verdict) == ("supported", "reversed")
    # the forest plot's scale: log distances from the null in units of log 1.25
    assert faster.in_margins() == tuple(np.log([2.0, 1.6, 2.5]) / np.log(1.25))


def test_every_claim_read_at_once_is_decided_no_more_often_than_one_at_a_time():
    wide = synthesis.Verdict(
        "game score", "03", "a", "larger", statistics.difference([1.0, 2.0, 3.0, 2.5, 1.5], [0.0, 0.5, 1.0, 0.2, 0.4]), 1.0
    )
    found = synthesis.family_verdicts([wide] * 40)
    assert wide.verdict == "supported" and set(found.values()) == {"undecided"}  # 40 claims at once need more
    assert synthesis.chance_verdicts(40) == pytest.approx(2.0)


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


def test_every_claim_not_reproduced_names_its_cause_and_test_and_the_committed_results_text_is_what_the_runs_give():
    # one test, so that the runs are read once: the causes, then the README's table and data/README's provenance
    # regenerated and compared, so that a rerun that moves a number fails here
    verdicts = synthesis.paper_verdicts()
    not_reproduced = [v for v in verdicts if v.reading != "reproduced"]
    missing = [v.claim for v in not_reproduced if synthesis.cause_of(v) is None]
    assert not missing, f"no cause in synthesis.CAUSES for {missing}"
    assert {synthesis.cause_of(v).kind for v in not_reproduced} <= {"method", "budget", "setup", "seeds"}
    assert all(synthesis.cause_of(v).falsifier for v in not_reproduced if synthesis.cause_of(v).kind == "budget")
    assert all(v.sensitivity for v in verdicts if "samples than" in v.claim), "every samples-to-goal ratio its sensitivity"
    stale = [path.name for path, text in results_text.written(verdicts).items() if path.read_text() != text]
    assert not stale, f"{stale} differ from what the runs give: run make results-text and commit it"


def test_the_generated_text_replaces_only_what_lies_between_its_markers_and_asks_for_them_by_name(tmp_path):
    begin, end = results_text.BEGIN.format("results table"), results_text.END.format("results table")
    text = f"# prose kept\n{begin}\n| an old number 1.23 |\n{end}\nmore prose\n"
    written = results_text._between_markers(text, "results table", "| the runs' number 4.56 |", tmp_path)
    assert written == f"# prose kept\n{begin}\n| the runs' number 4.56 |\n{end}\nmore prose\n"
    with pytest.raises(ValueError, match="needs one line"):
        results_text._between_markers("# no markers\n", "results table", "| a |", tmp_path)
