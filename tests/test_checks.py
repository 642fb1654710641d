import numpy as np
import pytest
import torch

from minilib import checks, statistics
from minilib.experiments import synthesis, tabletop
from minilib.rewards import disagreement


def test_the_correct_answer_passes(capsys):
    assert checks.check_disagreement(lambda p: ((p - p.mean(0)) ** 2).mean(0).mean(-1)).passed
    assert "PASS" in capsys.readouterr().out
    assert checks.check_disagreement(disagreement)


def test_each_common_mistake_gets_its_own_hint():
    for name, (mistakes, hint) in checks.DISAGREEMENT_MISTAKES.items():
        for mistake in mistakes:
            result = checks.check_disagreement(mistake)
            assert not result.passed and name in result.message and hint in result.message


def test_wrong_shapes_unattempted_and_crashing_answers_are_explained():
    assert "shape" in checks.check_disagreement(lambda p: p.var(0, unbiased=False)).message

    def unattempted(preds):
        raise NotImplementedError

    assert "Not attempted" in checks.check_disagreement(unattempted).message
    assert "ZeroDivisionError" in checks.check_disagreement(lambda p: 1 / 0).message
    assert "torch tensor" in checks.check_disagreement(lambda p: 0.0).message
    assert "values differ" in checks.check_disagreement(lambda p: p.var(0, unbiased=False).mean(-1) + 1).message


def test_a_tensor_answer_without_float_dtype_is_still_compared():
    result = checks.check_disagreement(lambda p: disagreement(p).double())
    assert result.passed


PULLS = {"prediction_error": 30.0, "disagreement": 1.5}


def test_tv_noise_answer_right_wrong_and_malformed():
    right = checks.check_tv_noise_answer(lambda: "prediction_error", PULLS)
    assert right.passed and "x30.0" in right.message and "same mean image" in right.message  # the why, once right
    wrong = checks.check_tv_noise_answer(lambda: "disagreement", PULLS)
    # a wrong answer is asked the question it skipped; the why stays for the right one
    assert not wrong.passed and "Which of the two" in wrong.message
    assert not any(hint in wrong.message for hint in checks.TV_NOISE_HINTS.values())

    def not_yet():
        raise NotImplementedError()  # nbgrader's stub in a student copy

    assert "Not attempted" in checks.check_tv_noise_answer(not_yet, PULLS).message
    assert "must be one of disagreement, prediction_error" in checks.check_tv_noise_answer(lambda: "icm", PULLS).message


def test_the_irreducible_error_check_passes_the_right_formula_and_names_each_mistake():
    from minilib.checks import IRREDUCIBLE_MISTAKES, check_irreducible_error

    assert check_irreducible_error(lambda n, d: (1 - 1 / n) / d)
    for name, (mistake, _) in IRREDUCIBLE_MISTAKES.items():
        result = check_irreducible_error(mistake)
        assert not result and name in result.message
    assert not check_irreducible_error(lambda n, d: 0.5)


def test_the_returns_check_passes_a_right_loop_and_names_each_mistake():
    import numpy as np

    from minilib.checks import RETURN_MISTAKES, check_returns

    def right(rewards, dones, gamma, episodic):
        returns, running = np.zeros(len(rewards)), 0.0
        for t in reversed(range(len(rewards))):
            running = rewards[t] + gamma * running * (0.0 if episodic and dones[t] else 1.0)
            returns[t] = running
        return returns

    assert check_returns(right)
    for name, (mistake, _) in RETURN_MISTAKES.items():
        result = check_returns(mistake)
        assert not result and name in result.message
    assert not check_returns(lambda r, d, g, e: np.zeros(len(r)))


def test_the_sticky_rewards_check_passes_the_right_formulas_and_names_each_mistake():
    from minilib.checks import STICKY_ERROR_MISTAKES, check_sticky_rewards

    assert check_sticky_rewards(lambda p: (p * (1 - p), 0.0))
    for name, (mistake, _) in STICKY_ERROR_MISTAKES.items():
        result = check_sticky_rewards(lambda p, mistake=mistake: (mistake(p), 0.0))
        assert not result and name in result.message
    said = check_sticky_rewards(lambda p: (p * (1 - p), p * (1 - p))).message  # asked, not told, where the members end
    assert "how far apart are the members" in said and "goes to 0" not in said
    assert "Not attempted" in check_sticky_rewards(lambda p: (_ for _ in ()).throw(NotImplementedError)).message


def test_the_expected_disagreement_check_passes_minilibs_and_names_the_usual_slips():
    from minilib.differentiable import expected_disagreement

    assert checks.check_expected_disagreement(expected_disagreement)
    assert checks.check_expected_disagreement(lambda d, logits: (torch.softmax(logits, -1) * d).sum(-1))
    for name, (mistake, _) in checks.EXPECTED_DISAGREEMENT_MISTAKES.items():
        result = checks.check_expected_disagreement(mistake)
        assert not result and name in result.message
    detached = checks.check_expected_disagreement(lambda d, logits: (torch.softmax(logits.detach(), -1) * d).sum(-1))
    assert not detached and "no gradient" in detached.message

    def not_yet(d, logits):
        raise NotImplementedError

    assert "Not attempted" in checks.check_expected_disagreement(not_yet).message


def test_the_straight_through_check_passes_minilibs_sample_and_names_each_mistake():
    import torch
    from torch.nn import functional as F

    from minilib.checks import check_straight_through
    from minilib.nets import straight_through

    def hard(logits):
        return F.one_hot(torch.multinomial(torch.softmax(logits, -1).detach(), 1).squeeze(-1), logits.shape[-1]).float()

    assert check_straight_through(straight_through)
    assert "(the probabilities)" in check_straight_through(lambda logits: torch.softmax(logits, -1)).message
    assert (
        "(argmax)"
        in check_straight_through(lambda logits: F.one_hot(logits.argmax(-1), logits.shape[-1]).float() + 0 * logits).message
    )
    assert "(no gradient)" in check_straight_through(hard).message
    log_version = lambda logits: hard(logits) + torch.log_softmax(logits, -1) - torch.log_softmax(logits, -1).detach()
    assert "(log-probabilities)" in check_straight_through(log_version).message


def test_the_clipped_surrogate_check_passes_ppos_loss_and_names_each_slip():
    from minilib.ppo import clipped_surrogate_loss

    assert checks.check_clipped_surrogate(clipped_surrogate_loss)
    assert checks.check_clipped_surrogate(lambda r, a, c: -torch.min(r * a, torch.clamp(r, 1 - c, 1 + c) * a).mean())
    for name, (mistake, _) in checks.CLIPPED_SURROGATE_MISTAKES.items():
        result = checks.check_clipped_surrogate(mistake)
        assert not result and name in result.message
    assert "one number" in checks.check_clipped_surrogate(lambda r, a, c: r * a).message


def test_the_straight_through_direction_is_what_autograd_gives_the_sampled_one_hot_on_average():
    from minilib.rewards import disagreement

    torch.manual_seed(0)
    maps = torch.randn(4, 6, 3)  # K members' predictions for 6 actions, 3 dims
    centred = maps - maps.mean(0)
    cov = torch.einsum("kad,kbd->ab", centred, centred) / (4 * 3)  # disagreement(onehot a) = a^T C a
    probs = torch.softmax(torch.randn(6), 0)
    actions = torch.nn.functional.one_hot(torch.multinomial(probs, 40_000, replacement=True), 6).float().requires_grad_()
    (grad,) = torch.autograd.grad(disagreement(torch.einsum("sa,kad->ksd", actions, maps)).sum(), actions)
    torch.testing.assert_close(grad.mean(0), 2 * cov @ probs, atol=0.02, rtol=0.02)  # Monte Carlo: ~0.003 of error
    assert checks.check_straight_through_direction(lambda p, c: 2 * c @ p)
    for name, (mistake, _) in checks.STRAIGHT_THROUGH_DIRECTION_MISTAKES.items():
        result = checks.check_straight_through_direction(mistake)
        assert not result and name in result.message


def test_the_two_step_check_passes_minilibs_objective_and_catches_a_detached_imagined_state():
    from minilib.differentiable import multi_step_disagreement

    assert checks.check_two_step_disagreement(lambda e, p, f, g: multi_step_disagreement(e, p, f, horizon=2, discount=g))
    for name, (mistake, _) in checks.TWO_STEP_MISTAKES.items():
        result = checks.check_two_step_disagreement(mistake)
        assert not result and name in result.message
    one_step = checks.check_two_step_disagreement(lambda e, p, f, g: multi_step_disagreement(e, p, f, horizon=1))
    assert not one_step and "values differ" in one_step.message


def test_the_verdict_reading_check_passes_the_interval_s_verdict_and_says_why_another_is_wrong():
    from minilib.checks import check_verdict_reading
    from minilib.statistics import Interval

    above, across, below = Interval(2.0, 0.5, 3.5), Interval(0.4, -0.6, 1.4), Interval(-2.0, -3.5, -0.5)
    assert check_verdict_reading(lambda: "supported", above, "a > b")
    assert check_verdict_reading(lambda: "undecided", across, "a > b")
    assert check_verdict_reading(lambda: "reversed", below, "a > b")
    assert check_verdict_reading(lambda: "supported", Interval(1.5, 1.1, 1.9), "ratio > 1", null=1.0)
    assert not check_verdict_reading(lambda: "supported", Interval(1.5, 0.9, 1.9), "ratio > 1", null=1.0)
    assert "the whole interval on one side" in check_verdict_reading(lambda: "supported", across, "a > b").message
    assert "to hold 0" in check_verdict_reading(lambda: "undecided", above, "a > b").message
    assert "which side" in check_verdict_reading(lambda: "supported", below, "a > b").message
    for interval in (above, across, below):  # a wrong answer's hint asks a question, and never names the answer
        truth = interval.above(0)
        for answer in {"supported", "undecided", "reversed"} - {truth}:
            said = check_verdict_reading(lambda: answer, interval, "a > b").message.split(";")[1]
            assert truth not in said and "?" in said, (answer, truth, said)
    assert "must be one of" in check_verdict_reading(lambda: "yes", above, "a > b").message
    assert "Not attempted" in check_verdict_reading(lambda: (_ for _ in ()).throw(NotImplementedError), above, "x").message


def test_the_scoring_ratio_check_passes_the_ratio_on_scoring_transitions_and_names_each_mistake():
    assert checks.check_scoring_ratio(lambda r, e: r[e != 0].mean() / r[e == 0].mean())
    assert checks.check_scoring_ratio(lambda r, e: np.mean(r[np.abs(e) > 0]) / np.mean(r[e == 0]))  # another way to write it
    for name, (mistake, _) in checks.SCORING_MISTAKES.items():
        result = checks.check_scoring_ratio(mistake)
        assert not result and name in result.message
    assert "Not yet" in checks.check_scoring_ratio(lambda r, e: 1.0).message

    def not_yet(r, e):
        raise NotImplementedError

    assert "Not attempted" in checks.check_scoring_ratio(not_yet).message


@pytest.mark.parametrize(
    "check, right, mistakes",
    [
        (
            checks.check_welch_difference,
            lambda a, b: (lambda i: (i.estimate, i.low, i.high))(statistics.difference(a, b)),
            checks.WELCH_MISTAKES,
        ),
        (checks.check_samples_to_reach, tabletop.samples_to_reach, checks.REACH_MISTAKES),
        (checks.check_band_level, statistics.simultaneous_level, checks.BAND_MISTAKES),
        (checks.check_chance_verdicts, synthesis.chance_verdicts, checks.CHANCE_MISTAKES),
    ],
    ids=["welch", "samples_to_reach", "band_level", "chance_verdicts"],
)
def test_the_measurement_checks_pass_the_librarys_function_and_name_each_mistake(check, right, mistakes):
    # the right answer is the very function the notebook's claims use, so the check and the claims cannot drift apart
    assert check(right).passed
    for name, (mistake, _) in mistakes.items():
        said = check(mistake)
        assert not said.passed and said.answered and f"({name})" in said.message, name


def test_a_live_run_uses_the_learners_function_once_attempted_right_or_wrong_and_the_librarys_before():
    def yours(n, level):
        return level / n  # a wrong answer: the run must use it, so that the figure shows it

    def not_yet(n, level):
        raise NotImplementedError()

    def crashing(n, level):
        return undefined_name  # noqa: F821

    for candidate, uses in ((yours, yours), (not_yet, "library"), (crashing, "library")):
        used, whose = checks.in_use(checks.check_band_level(candidate), candidate, "library")
        assert used is uses and whose.startswith("yours" if uses is yours else "the library's")
    assert checks.in_use(checks.check_band_level(statistics.simultaneous_level), 1, 2)[1] == "yours"
