"""Checks for the notebooks' exercises: say whether a learner's answer matches minilib's, with a hint if not."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from IPython.display import Markdown, display
from scipy.special import ndtri, stdtrit  # the normal's and Student's t quantiles, without scipy.stats' import

from minilib.explanations import WHY
from minilib.ppo import clipped_surrogate_loss, gae, reward_ratio_on
from minilib.rewards import disagreement
from minilib.statistics import Interval, difference, simultaneous_level


# --- shared helpers ---
@dataclass
class CheckResult:
    """The outcome of one check; shown in a notebook as its message."""

    passed: bool
    message: str
    answered: bool = True  # False: not attempted yet, or the learner's function raised on the check's cases
    why: str | None = None  # the exercise whose explanation (explanations.WHY) a right answer earns

    def __repr__(self) -> str:
        return self.message

    def __bool__(self) -> bool:
        return self.passed


def _report(result: CheckResult) -> CheckResult:
    """Print the outcome; a right answer also shows its exercise's explanation, rendered as Markdown in a notebook."""
    print(("PASS: " if result.passed else "TRY AGAIN: ") + result.message)
    if result.passed and result.why is not None:
        display(Markdown("**Why it comes out so.** " + WHY[result.why]))
    return result


def _attempt(candidate: Callable, *args, what: str = "your formula"):
    """`candidate(*args)` and None, or None and the result that says why a learner's function gave no answer
    (test it with `is not None`: a failed CheckResult is falsy)."""
    try:
        return candidate(*args), None
    except NotImplementedError:
        return None, CheckResult(False, f"Not attempted yet: replace `raise NotImplementedError` with {what}.", False)
    except Exception as error:  # a learner's code may fail in any way; say how
        return None, CheckResult(False, f"Your function raised {type(error).__name__}: {error}", False)


def in_use(result: CheckResult, yours: Callable, library: Callable) -> tuple[Callable, str]:
    """The function a notebook's live run uses for an exercise, and whose it is (for the figure's label).

    The learner's as soon as it answers the check's cases, right or wrong, so that a wrong answer shows in what the
    run draws beside its check's TRY AGAIN; the library's while the exercise is not attempted (or raises), so that
    the notebook runs through before the learner has written anything."""
    if result.answered:
        return yours, "yours" if result.passed else "yours, which its check does not pass yet"
    return library, "the library's, until you attempt the exercise"


def _check_formula(
    candidate: Callable[..., float],
    cases: list[tuple],
    expected: Callable[..., float],
    mistakes: dict[str, tuple[Callable[..., float], str]],
    not_yet: Callable[..., str],
    correct: str,
    why: str | None = None,
) -> CheckResult:
    """A learner's scalar formula against `expected` on every case; a known mistake is named with its hint."""
    for case in cases:
        answer, failed = _attempt(candidate, *case)
        if failed is not None:
            return _report(failed)
        answer = float(answer)
        if abs(answer - expected(*case)) < 1e-9:
            continue
        for name, (mistake, hint) in mistakes.items():
            if abs(answer - mistake(*case)) < 1e-9:
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        return _report(CheckResult(False, not_yet(answer, *case)))
    return _report(CheckResult(True, correct, why=why))


VERDICTS = ("supported", "reversed", "undecided")


def check_verdict_reading(
    reading: Callable[[], str], interval: Interval, claim: str, null: float = 0.0, why: str | None = None
) -> CheckResult:
    """Check a learner's reading of an interval: `reading()` returns the verdict on `claim`, "the statistic exceeds
    `null`", that `interval` gives (one of VERDICTS), as every notebook's claim cells read theirs."""
    answer, failed = _attempt(reading, what=f"a return of one of {', '.join(VERDICTS)}")
    if failed is not None:
        return _report(failed)
    if answer not in VERDICTS:
        return _report(CheckResult(False, f"answer must be one of {', '.join(VERDICTS)}, got {answer!r}"))
    verdict = interval.above(null)
    where = f"the interval [{interval.low:.3g}, {interval.high:.3g}] for {claim!r}"
    if answer == verdict:
        return _report(CheckResult(True, f"Correct: {where} gives {verdict}. {READING_NOTES[verdict]}", why=why))
    # each hint asks the question that the answer skipped, and names no verdict: the learner reads it off the interval
    if answer == "undecided":
        hint = f"undecided needs the interval to hold {null:g}: does it?"
    elif verdict == "undecided":
        hint = f"{answer} needs the whole interval on one side of {null:g}, the estimate alone is not enough: is it?"
    else:
        hint = f"which side of {null:g} does the claim need, and on which side does the interval lie?"
    return _report(CheckResult(False, f"Not yet: look at {where}; {hint}"))


READING_NOTES = {
    "supported": "The runs back the claim at this number of seeds.",
    "reversed": "The runs show the opposite of the claim, at this number of seeds.",
    "undecided": "Not a finding that the claim is false: more seeds (or a larger effect) could decide it.",
}


# --- notebook 01: noisy MNIST ---
IRREDUCIBLE_MISTAKES: dict[str, tuple[Callable[[int, int], float], str]] = {
    "summed over dims": (
        lambda n, d: 1 - 1 / n,
        "that is the variance summed over the dims; minilib (and the authors' code) "
        "average the squared error over the D dims: divide by D.",
    ),
    "one dim's variance": (
        lambda n, d: (1 / n) * (1 - 1 / n),
        "that is the variance of one of the n dims that can light up; there are n of them, each with the same variance.",
    ),
    "a standard deviation": (
        lambda n, d: float((n * (1 / n) * (1 - 1 / n)) ** 0.5 / d),
        "squared error is a variance, not a standard deviation: no square root.",
    ),
    "zero": (
        lambda n, d: 0.0,
        "the best model predicts the mean next feature, (1/n, ..., 1/n) on the n outcomes' dims, "
        "and every actual outcome is a one-hot vector some distance from it.",
    ),
}


def check_irreducible_error(candidate: Callable[[int, int], float]) -> CheckResult:
    """Check a learner's `candidate(n, d)`: the least mean squared error (averaged over the d dims) of any
    prediction of a one-hot d-dim feature that is uniform over n of its dims."""
    return _check_formula(
        candidate,
        [(8, 10), (2, 2), (5, 7)],
        lambda n, d: (1 - 1 / n) / d,
        IRREDUCIBLE_MISTAKES,
        lambda answer, n, d: (
            f"Not yet: for n = {n}, d = {d} the answer is not {answer:.4f}. Hint: each of the n dims is 1 "
            "with chance 1/n; add up their variances and average over all d dims."
        ),
        "Correct: (1 - 1/n) / d, 0.0875 for a 1 turning into one of 8 digits in 10 dims; from a 0, one outcome, it is 0. "
        "No amount of training takes a forward model below it.",
        why="irreducible_error",
    )


def _disagreement_cases() -> list[torch.Tensor]:
    generator = torch.Generator().manual_seed(0)
    return [torch.randn(5, 7, 3, generator=generator), torch.randn(2, 4, 6, generator=generator) * 3 + 1]


DISAGREEMENT_MISTAKES: dict[str, tuple[tuple[Callable[[torch.Tensor], torch.Tensor], ...], str]] = {
    "unbiased variance": (
        (lambda p: p.var(dim=0, unbiased=True).mean(dim=-1),),
        "you used the unbiased (sample) variance, dividing by K-1; eq. 1 divides by K: use "
        "`var(dim=0, unbiased=False)` or `((p - p.mean(0))**2).mean(0)`.",
    ),
    "mean over members first": (
        (lambda p: p.mean(dim=0).var(dim=-1, unbiased=False), lambda p: p.mean(dim=0).var(dim=-1, unbiased=True)),
        "you averaged the members first and then took a variance over the feature dims; eq. 1 takes the "
        "variance over the K members (dim 0) for each dim, then averages over the D dims.",
    ),
    "standard deviation": (
        (lambda p: p.std(dim=0, unbiased=False).mean(dim=-1), lambda p: p.std(dim=0, unbiased=True).mean(dim=-1)),
        "you took a standard deviation; eq. 1 uses the variance (the squared distance to the mean).",
    ),
    "sum over dims": (
        (lambda p: p.var(dim=0, unbiased=False).sum(dim=-1), lambda p: p.var(dim=0, unbiased=True).sum(dim=-1)),
        "you summed over the feature dims; minilib averages over them (the reference code does too).",
    ),
}


def check_disagreement(candidate: Callable[[torch.Tensor], torch.Tensor]) -> CheckResult:
    """Check a learner's eq. 1: `candidate(preds [K, B, D]) -> [B]` must equal `rewards.disagreement`."""
    for preds in _disagreement_cases():
        expected = disagreement(preds)
        answer, failed = _attempt(candidate, preds.clone(), what="eq. 1")
        if failed is not None:
            return _report(failed)
        if not torch.is_tensor(answer):
            return _report(CheckResult(False, f"Return a torch tensor of shape [B]; you returned a {type(answer).__name__}."))
        if answer.shape != expected.shape:
            return _report(
                CheckResult(
                    False,
                    f"For preds of shape {list(preds.shape)} [K, B, D] the reward has shape "
                    f"{list(expected.shape)} [B]; yours has shape {list(answer.shape)}.",
                )
            )
        if torch.allclose(answer.float(), expected, atol=1e-6, rtol=1e-5):
            continue
        for name, (mistakes, hint) in DISAGREEMENT_MISTAKES.items():
            if any(torch.allclose(answer.float(), mistake(preds), atol=1e-6, rtol=1e-5) for mistake in mistakes):
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        return _report(
            CheckResult(
                False,
                "Not yet: the shape is right but the values differ from eq. 1. Take the mean "
                "of the K predictions, the squared distance of each to it, average over K, "
                "then over D.",
            )
        )
    return _report(
        CheckResult(True, "Correct: your function matches eq. 1 (population variance over members, mean over dims).")
    )


# --- notebook 02: rewards under noise ---
TV_NOISE_HINTS = {
    "prediction_error": "prediction error's reward for pressing is the part of the next TV image it cannot predict: "
    "the noisier the TV, the larger that part, and it never goes away.",
    "disagreement": "disagreement's reward for pressing is the spread of the members' predictions, and trained with "
    "squared error every member converges to the same mean image however noisy the TV is.",
}


def check_tv_noise_answer(prediction: Callable[[], str], pulls: dict[str, float]) -> CheckResult:
    """Check a learner's answer to: which reward's pull towards the remote grows more as the TV gets noisier?

    `prediction()` returns the learner's answer, a reward's name; `pulls[reward]` is the measured noisy-TV over
    quiet-TV ratio of that reward's press-over-move ratio.
    """
    answer, failed = _attempt(prediction, what=f"a return of one of {', '.join(sorted(pulls))}")
    if failed is not None:
        return _report(failed)
    if answer not in pulls:
        return _report(CheckResult(False, f"answer must be one of {', '.join(sorted(pulls))}, got {answer!r}"))
    grows_most = max(pulls, key=pulls.get)
    measured = ", ".join(f"{name} x{value:.1f}" for name, value in pulls.items())
    if answer != grows_most:
        return _report(
            CheckResult(
                False,
                f"Not yet: read each reward's growth in the measurement ({measured}). Which of the two looks at the "
                "next image that actually happened, and what about a noisy image can no model learn?",
            )
        )
    return _report(CheckResult(True, f"Correct ({measured}): " + " And ".join(TV_NOISE_HINTS.values())))


def _returns(rewards: np.ndarray, dones: np.ndarray, gamma: float, episodic: bool) -> np.ndarray:
    """The discounted return of every step of one env's rollout (nothing after its end): GAE with lambda 1 and V = 0."""
    rewards = np.asarray(rewards, dtype=np.float32)[:, None]
    cut = np.asarray(dones, dtype=bool)[:, None] if episodic else np.zeros_like(rewards, dtype=bool)
    return gae(rewards, np.zeros_like(rewards), np.zeros(1, np.float32), cut, gamma, 1.0)[1][:, 0]


RETURN_MISTAKES: dict[str, tuple[Callable[..., np.ndarray], str]] = {
    "the same for both": (
        lambda r, d, g, episodic: _returns(r, d, g, True),
        "the intrinsic return is non-episodic: an episode's end does not end what the agent has yet to "
        "learn, so the return runs on into the next episode (no cut at dones).",
    ),
    "never cut": (
        lambda r, d, g, episodic: _returns(r, d, g, False),
        "the game's (extrinsic) return is episodic: after the step where an episode ends, nothing of the next "
        "episode is owed to it (cut at dones).",
    ),
    "cut one step early": (
        lambda r, d, g, episodic: _returns(r, np.roll(d, -1) if episodic else d, g, episodic),
        "dones[t] says the episode ended *after* step t: step t keeps its own reward, only what comes after it is cut.",
    ),
    "undiscounted": (
        lambda r, d, g, episodic: _returns(r, d, 1.0, episodic),
        "each step further away counts gamma times less.",
    ),
}


def check_returns(candidate: Callable[[np.ndarray, np.ndarray, float, bool], np.ndarray]) -> CheckResult:
    """Check a learner's `candidate(rewards [T], dones [T], gamma, episodic) -> returns [T]`: the discounted sum
    of the rewards from each step to the rollout's end, cut after each done where `episodic`."""
    cases = [
        (np.array([0, 0, 1, 0, 0, 5], np.float32), np.array([0, 0, 1, 0, 0, 0], bool), 0.9),
        (np.array([1, 2, 3, 4], np.float32), np.array([0, 1, 0, 1], bool), 0.5),
    ]
    for rewards, dones, gamma in cases:
        for episodic in (True, False):
            expected = _returns(rewards, dones, gamma, episodic)
            answer, failed = _attempt(candidate, rewards.copy(), dones.copy(), gamma, episodic, what="your loop")
            if failed is not None:
                return _report(failed)
            answer = np.asarray(answer, dtype=float)
            if answer.shape == expected.shape and np.allclose(answer, expected, atol=1e-5):
                continue
            for name, (mistake, hint) in RETURN_MISTAKES.items():
                wrong = mistake(rewards, dones, gamma, episodic)
                if answer.shape == wrong.shape and np.allclose(answer, wrong, atol=1e-5) and not np.allclose(wrong, expected):
                    return _report(CheckResult(False, f"Not yet ({name}, episodic={episodic}): {hint}"))
            return _report(
                CheckResult(
                    False,
                    f"Not yet: for rewards {rewards.tolist()}, dones {dones.astype(int).tolist()}, "
                    f"gamma {gamma}, episodic={episodic} the returns are {np.round(expected, 4).tolist()}, "
                    f"not {np.round(answer, 4).tolist()}. Hint: run backwards, G = r + gamma * G.",
                )
            )
    return _report(
        CheckResult(
            True,
            "Correct: the episodic return forgets the next episode's rewards, the non-episodic one does not (rewards "
            "[0, 0, 1, 0, 0, 5], the episode ending after step 2: step 0's episodic return is 0.9^2 = 0.81, the "
            "non-episodic one adds the next episode's 5, discounted 5 steps); PPO (notebook 03) computes both with "
            "GAE, this sum with the value function's estimates folded in, V_ext on the first, V_int on the second.",
        )
    )


# --- notebook 03: PPO on intrinsic reward ---
CLIPPED_SURROGATE_MISTAKES: dict[str, tuple[Callable[[torch.Tensor, torch.Tensor, float], torch.Tensor], str]] = {
    "the objective, not the loss": (
        lambda r, a, c: -clipped_surrogate_loss(r, a, c),
        "that is the surrogate PPO maximises; an optimiser minimises, so return its negative.",
    ),
    "max instead of min": (
        lambda r, a, c: -torch.max(r * a, r.clamp(1 - c, 1 + c) * a).mean(),
        "the min makes the objective a pessimistic bound: a step is never paid for pushing the ratio "
        "past 1 +- eps in the direction the advantage favours; the max would pay it.",
    ),
    "no clipping": (
        lambda r, a, c: -(r * a).mean(),
        "that is the unclipped surrogate, which lets one update move the policy as far as it likes.",
    ),
    "only the clipped term": (
        lambda r, a, c: -(r.clamp(1 - c, 1 + c) * a).mean(),
        "with only the clipped term, a ratio that has moved the wrong way past the clip gets no "
        "gradient to come back; the min keeps the unclipped term where it is the smaller.",
    ),
    "the advantage clipped": (
        lambda r, a, c: -torch.min(r * a, r * a.clamp(1 - c, 1 + c)).mean(),
        "eps clips the probability ratio pi / pi_old, not the advantage.",
    ),
}


def check_clipped_surrogate(candidate: Callable[[torch.Tensor, torch.Tensor, float], torch.Tensor]) -> CheckResult:
    """Check a learner's PPO policy loss `candidate(ratio [B], advantage [B], clip) -> scalar`: minus the mean of
    min(ratio * A, clip(ratio, 1 - eps, 1 + eps) * A): `ppo.clipped_surrogate_loss`, which the trainer minimises."""
    generator = torch.Generator().manual_seed(0)
    ratio, advantage = torch.exp(0.4 * torch.randn(64, generator=generator)), torch.randn(64, generator=generator)
    expected = clipped_surrogate_loss(ratio, advantage, 0.1)
    answer, failed = _attempt(candidate, ratio.clone(), advantage.clone(), 0.1, what="your loss")
    if failed is not None:
        return _report(failed)
    if not torch.is_tensor(answer) or answer.numel() != 1:
        return _report(CheckResult(False, "Return one number, the loss averaged over the batch, as a torch tensor."))
    if torch.allclose(answer.float(), expected, atol=1e-6):
        return _report(
            CheckResult(
                True,
                "Correct: the clip stops paying a step once the ratio has left [1 - eps, 1 + eps] on "
                "the side the advantage favours, so one rollout cannot pull the policy far.",
                why="clipped_loss",
            )
        )
    for name, (mistake, hint) in CLIPPED_SURROGATE_MISTAKES.items():
        if torch.allclose(answer.float(), mistake(ratio, advantage, 0.1), atol=1e-6):
            return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
    return _report(
        CheckResult(
            False,
            f"Not yet: the loss is {expected.item():.4f}, not {answer.item():.4f}. Take both terms, "
            "ratio * A and the clipped ratio times A, their min per sample, then minus the mean.",
        )
    )


STICKY_ERROR_MISTAKES: dict[str, tuple[Callable[[float], float], str]] = {
    "summed over the cells": (
        lambda p: 2 * p * (1 - p),
        "that is the error summed over the two cells; minilib's rewards average over the feature dims, as "
        "notebook 01's eq. 1 does: the mean over the cells of p_i (1 - p_i).",
    ),
    "the probability": (
        lambda p: p,
        "the chance of a repeat is not the error: the best prediction is the mean "
        "(1 - p) * new + p * old, and both outcomes are some distance from it.",
    ),
    "a perfect model errs not": (
        lambda p: 0.0,
        "a model can learn the mean outcome but not which outcome the coin gives: "
        "the squared error of the mean is the outcome's variance, and it stays.",
    ),
}


def check_sticky_rewards(candidate: Callable[[float], tuple[float, float]]) -> CheckResult:
    """Check a learner's `candidate(p) -> (prediction error, disagreement)`: the two rewards of a transition whose
    next state is one of two one-hot cells ("the new action ran", chance 1 - p; "the old one repeated", chance p),
    once every forward model has converged to the squared-error optimum; both averaged over the two cells, as
    `minilib.rewards` averages over feature dims."""
    for p in (0.25, 0.1, 0.5):
        answer, failed = _attempt(candidate, p, what="your two formulas")
        if failed is not None:
            return _report(failed)
        prediction_error, disagreement_value = map(float, answer)
        if abs(disagreement_value) > 1e-9:
            return _report(
                CheckResult(
                    False,
                    f"Not yet (disagreement {disagreement_value:.4g} at p = {p}): every member has converged to "
                    "the squared-error optimum of the same outcomes. What is that optimum, and how far apart are the "
                    "members then?",
                )
            )
        if abs(prediction_error - p * (1 - p)) < 1e-9:
            continue
        for name, (mistake, hint) in STICKY_ERROR_MISTAKES.items():
            if abs(prediction_error - mistake(p)) < 1e-9:
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        return _report(
            CheckResult(
                False,
                f"Not yet: at p = {p} the prediction error is not {prediction_error:.4f}. Hint: the best "
                "prediction is the mean outcome; its error is the expected squared distance to it.",
            )
        )
    return _report(
        CheckResult(
            True,
            "Correct: prediction error p(1 - p) (0.1875 at p = 0.25), for ever, wherever a new action "
            "is taken; disagreement 0 once the members have seen enough. Sticky actions pay the "
            "prediction-error agent for changing its mind, and the disagreement agent nothing.",
            why="sticky_rewards",
        )
    )


# --- notebook 04: differentiable exploration on a tabletop ---
def check_straight_through(candidate: Callable[[torch.Tensor], torch.Tensor]) -> CheckResult:
    """Check a learner's straight-through sample `candidate(logits [B, A]) -> [B, A]`: forward an exact one-hot sample
    of softmax(logits), backward the gradient of softmax(logits) (as `nets.straight_through`)."""
    generator = torch.Generator().manual_seed(0)
    logits = torch.randn(256, 6, generator=generator, requires_grad=True)
    weights = torch.randn(256, 6, generator=generator)
    sample, failed = _attempt(candidate, logits, what="your sample")
    if failed is None:
        flat, failed = _attempt(candidate, torch.zeros(2000, 4, requires_grad=True), what="your sample")
    if failed is not None:
        return _report(failed)
    if not isinstance(sample, torch.Tensor) or sample.shape != logits.shape:
        return _report(
            CheckResult(False, f"Return a tensor of the logits' shape {tuple(logits.shape)}, one one-hot row per state.")
        )
    values = sample.detach()
    if not (torch.all((values == 0) | (values == 1)) and torch.all(values.sum(-1) == 1)):
        if torch.allclose(values, torch.softmax(logits, -1).detach(), atol=1e-6):
            return _report(
                CheckResult(
                    False,
                    "Not yet (the probabilities): forward, the sample must be an exact one-hot action, "
                    "the one the agent takes; only its gradient is the softmax's.",
                )
            )
        return _report(CheckResult(False, "Not yet: forward, every row must be one-hot (one 1, the rest 0)."))
    if len(torch.unique(flat.detach().argmax(-1))) == 1:
        return _report(
            CheckResult(
                False,
                "Not yet (argmax): with equal logits every action is as likely, yet your rows all pick "
                "the same one; draw the action from the softmax (torch.multinomial).",
            )
        )
    if not sample.requires_grad:
        return _report(
            CheckResult(
                False,
                "Not yet (no gradient): a one-hot has no gradient of its own; add "
                "probs - probs.detach(), which is zero forward and the softmax's gradient backward.",
            )
        )
    (grad,) = torch.autograd.grad((sample * weights).sum(), logits)
    (softmax_grad,) = torch.autograd.grad((torch.softmax(logits, -1) * weights).sum(), logits)
    (log_softmax_grad,) = torch.autograd.grad((torch.log_softmax(logits, -1) * weights).sum(), logits)
    if torch.allclose(grad, log_softmax_grad, atol=1e-5):
        return _report(
            CheckResult(
                False,
                "Not yet (log-probabilities): that is REINFORCE's gradient; straight-through passes "
                "the gradient of the probabilities themselves, softmax(logits).",
            )
        )
    if not torch.allclose(grad, softmax_grad, atol=1e-5):
        return _report(CheckResult(False, "Not yet: the forward pass is right, the gradient is not that of softmax(logits)."))
    return _report(
        CheckResult(
            True,
            "Correct: the agent takes a real action, and the gradient tells every action's logit how "
            "the objective would change with its probability.",
        )
    )


EXPECTED_DISAGREEMENT_MISTAKES: dict[str, tuple[Callable[[torch.Tensor, torch.Tensor], torch.Tensor], str]] = {
    "logits as weights": (
        lambda d, logits: (logits * d).sum(-1),
        "the weights must be the policy's probabilities, softmax(logits), which are positive and sum to 1.",
    ),
    "log-probabilities as weights": (
        lambda d, logits: (torch.log_softmax(logits, -1) * d).sum(-1),
        "that is REINFORCE's log pi times a reward; eq. 2's objective weighs each action's disagreement by pi itself.",
    ),
    "mean over actions": (
        lambda d, logits: d.mean(-1),
        "the plain mean over actions does not depend on the policy, so it gives the policy no gradient.",
    ),
}


def check_expected_disagreement(candidate: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]) -> CheckResult:
    """Check a learner's E_{a ~ pi(x)} r(x, a) for disagreements [B, A] and policy logits [B, A]: its values
    [B] and its gradient in the logits must be minilib's `differentiable.expected_disagreement`'s."""
    from minilib.differentiable import expected_disagreement

    generator = torch.Generator().manual_seed(0)
    disagreements = torch.rand(3, 10, generator=generator) ** 3
    logits = torch.randn(3, 10, generator=generator, requires_grad=True)
    expected = expected_disagreement(disagreements, logits)
    (expected_grad,) = torch.autograd.grad(expected.sum(), logits)
    answer, failed = _attempt(candidate, disagreements, logits, what="your objective")
    if failed is not None:
        return _report(failed)
    if not isinstance(answer, torch.Tensor) or answer.shape != expected.shape:
        return _report(
            CheckResult(
                False,
                f"Return one number per state, a tensor of shape {tuple(expected.shape)}; got "
                f"{tuple(answer.shape) if isinstance(answer, torch.Tensor) else type(answer).__name__}.",
            )
        )
    if not torch.allclose(answer.detach(), expected.detach(), atol=1e-6):
        for name, (mistake, hint) in EXPECTED_DISAGREEMENT_MISTAKES.items():
            if torch.allclose(answer.detach(), mistake(disagreements, logits.detach()), atol=1e-6):
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        return _report(
            CheckResult(
                False,
                "Not yet: the values differ. Weigh each action's disagreement by the policy's "
                "probability of it and sum over actions.",
            )
        )
    if not answer.requires_grad:
        return _report(
            CheckResult(
                False,
                "The values are right but carry no gradient to the logits: did you sample an "
                "action, detach, or use NumPy? The policy learns through this gradient.",
            )
        )
    (answer_grad,) = torch.autograd.grad(answer.sum(), logits)
    if not torch.allclose(answer_grad, expected_grad, atol=1e-6):
        return _report(
            CheckResult(False, "The values are right but the gradient is not: keep the whole computation in torch.")
        )
    return _report(
        CheckResult(
            True,
            "Correct: sum_a softmax(logits)_a r(x, a). Its gradient raises the logit of every "
            "action whose disagreement is above the policy's average, all from one state.",
        )
    )


# --- notebook 05: straight-through and beyond ---
def _straight_through_direction(probs: torch.Tensor, cov: torch.Tensor) -> torch.Tensor:
    return 2 * cov @ probs


STRAIGHT_THROUGH_DIRECTION_MISTAKES: dict[str, tuple[Callable[[torch.Tensor, torch.Tensor], torch.Tensor], str]] = {
    "the exact gradient": (
        lambda p, c: torch.diagonal(c),
        "diag(C) is the gradient of the exact expectation sum_j pi_j C_jj in pi; the straight-through "
        "estimate differentiates r(a) = a^T C a itself, at the one-hot a = e_j it sampled.",
    ),
    "no covariances": (
        lambda p, c: 2 * p * torch.diagonal(c),
        "the gradient of a^T C a at e_j is 2 C e_j: a component for every action i, 2 C_ij, the covariance of "
        "action i's predictions with action j's, not only for j itself.",
    ),
    "the factor 2": (lambda p, c: c @ p, "a^T C a is quadratic in a: its gradient is 2 C a."),
    "one sample": (
        lambda p, c: 2 * c[:, int(p.argmax())],
        "that is the gradient at the likeliest action; the expectation "
        "weighs the gradient at each e_j by the chance pi_j of sampling it.",
    ),
}


def check_straight_through_direction(candidate: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]) -> CheckResult:
    """Check a learner's `candidate(probs [A], cov [A, A]) -> [A]`: the straight-through gradient of the disagreement
    r(a) = a^T C a in the action a, at a one-hot e_j, in expectation over j ~ probs: 2 C pi."""
    generator = torch.Generator().manual_seed(0)
    for n_actions in (5, 8):
        spread = torch.randn(n_actions, 3, generator=generator)
        cov = spread @ spread.T / 3  # the members' covariances between actions: symmetric, positive semi-definite
        probs = torch.softmax(torch.randn(n_actions, generator=generator), dim=0)
        answer, failed = _attempt(candidate, probs.clone(), cov.clone(), what="your expectation")
        if failed is not None:
            return _report(failed)
        if not torch.is_tensor(answer) or answer.shape != probs.shape:
            return _report(CheckResult(False, f"Return one number per action, a tensor of shape {tuple(probs.shape)}."))
        if torch.allclose(answer.float(), _straight_through_direction(probs, cov), atol=1e-5):
            continue
        for name, (mistake, hint) in STRAIGHT_THROUGH_DIRECTION_MISTAKES.items():
            if torch.allclose(answer.float(), mistake(probs, cov), atol=1e-5):
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        return _report(
            CheckResult(
                False, "Not yet: differentiate a^T C a in a, evaluate it at e_j, and average over j with weights pi_j."
            )
        )
    return _report(
        CheckResult(
            True,
            "Correct: 2 C pi, against the exact diag(C). They point alike when the covariances "
            "between different actions vanish and the policy is near uniform; where actions' "
            "predictions move together, the straight-through gradient spreads over them.",
            why="st_direction",
        )
    )


def _two_step(ensemble, policy, feat: torch.Tensor, discount: float) -> torch.Tensor:
    from minilib.differentiable import multi_step_disagreement

    return multi_step_disagreement(ensemble, policy, feat, horizon=2, discount=discount)


def _imagined(ensemble, policy, feat: torch.Tensor, discount: float, next_state: Callable) -> torch.Tensor:
    """Two imagined steps with `next_state(predictions)` as x_1: the mistakes' version of `_two_step`."""
    from minilib.nets import straight_through

    first = ensemble(feat, straight_through(policy(feat)))
    state = next_state(first)
    return disagreement(first) + discount * disagreement(ensemble(state, straight_through(policy(state))))


TWO_STEP_MISTAKES: dict[str, tuple[Callable, str]] = {
    "no discount": (lambda e, p, f, g: _two_step(e, p, f, 1.0), "the second step's disagreement counts `discount` times."),
    "one member's prediction": (
        lambda e, p, f, g: _imagined(e, p, f, g, lambda preds: preds[0]),
        "the imagined next state is the ensemble's mean prediction, not one member's.",
    ),
    "the state detached": (
        lambda e, p, f, g: _imagined(e, p, f, g, lambda preds: preds.mean(0).detach()),
        "the value is right, but the first action gets no gradient from the second step: the "
        "imagined state must stay differentiable, so that a_0 is pushed towards where the models "
        "will disagree next.",
    ),
}


def check_two_step_disagreement(candidate: Callable) -> CheckResult:
    """Check a learner's two-step objective of section 3.3, `candidate(ensemble, policy, feat [B, D], discount) -> [B]`:
    r(x_0, a_0) + discount * r(x_1, a_1) with straight-through actions (`nets.straight_through`, drawn in that order from
    torch's global generator) and x_1 the ensemble's mean prediction; values and the policy's gradient must be
    `differentiable.multi_step_disagreement`'s at horizon 2."""
    from minilib.ensemble import ForwardEnsemble
    from minilib.nets import mlp

    with torch.random.fork_rng():
        torch.manual_seed(0)
        ensemble = ForwardEnsemble(k=3, feat_dim=4, n_actions=3, hidden=16, n_blocks=1)
        policy = mlp(4, 16, 3, n_hidden=1)
        feat = torch.randn(6, 4)

        def value_and_grad(objective: Callable) -> tuple[torch.Tensor, torch.Tensor]:
            torch.manual_seed(1)
            value = objective(ensemble, policy, feat, 0.9)
            weights = list(policy.parameters())
            grads = (
                torch.autograd.grad(value.sum(), weights, allow_unused=True) if value.requires_grad else [None] * len(weights)
            )
            return value.detach(), torch.cat(
                [(g if g is not None else torch.zeros_like(w)).flatten() for g, w in zip(grads, weights)]
            )

        expected, expected_grad = value_and_grad(_two_step)
        answered, failed = _attempt(value_and_grad, candidate, what="your two steps")
        if failed is not None:
            return _report(failed)
        answer, answer_grad = answered
        if answer.shape != expected.shape:
            return _report(
                CheckResult(
                    False, f"Return one number per start state, shape {tuple(expected.shape)}; got {tuple(answer.shape)}."
                )
            )
        close = lambda a, b: torch.allclose(a, b, atol=1e-6, rtol=1e-4)
        if close(answer, expected) and close(answer_grad, expected_grad):
            return _report(
                CheckResult(
                    True,
                    "Correct: the imagined trajectory is differentiable end to end, so the first action "
                    "is pushed towards states where the models will disagree, not only where they do now. Detach "
                    "the imagined x_1 and the value stays the same, but a_0 no longer learns from the second step.",
                )
            )
        for name, (mistake, hint) in TWO_STEP_MISTAKES.items():
            wrong, wrong_grad = value_and_grad(mistake)
            if close(answer, wrong) and close(answer_grad, wrong_grad):
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        if close(answer, expected):
            return _report(
                CheckResult(
                    False,
                    "The values are right, the policy's gradient is not: keep every step in torch, "
                    "with straight-through actions.",
                )
            )
    return _report(
        CheckResult(
            False,
            "Not yet: the values differ. Step 0: a_0 = straight_through(policy(x_0)), predictions "
            "of the ensemble, their disagreement; x_1 = their mean; step 1 the same from x_1.",
        )
    )


# --- notebook 09: why disagreement scores lower where nothing is random ---
def _scoring_cases() -> list[tuple[np.ndarray, np.ndarray]]:
    """Rollouts [T, N] of rewards and scores: a score that also falls (a negative r_ext), scoring steps paid more."""
    rng = np.random.default_rng(9)
    cases = []
    for scale in (1.0, 0.01):
        r_ext = rng.choice([0.0, 0.0, 0.0, 1.0, -1.0], size=(16, 4))
        r_int = scale * (rng.exponential(size=(16, 4)) + 2.0 * (r_ext != 0))
        cases.append((r_int, r_ext))
    return cases


SCORING_MISTAKES: dict[str, tuple[Callable[[np.ndarray, np.ndarray], float], str]] = {
    "the other way up": (
        lambda r, e: r[e == 0].mean() / r[e != 0].mean(),
        "that is the others' mean over the scoring transitions' mean: the scoring transitions go on top.",
    ),
    "gains only": (
        lambda r, e: r[e > 0].mean() / r[e <= 0].mean(),
        "a score that falls (r_ext = -1) is a scoring event too: mark every transition whose r_ext is not 0.",
    ),
    "over the whole mean": (
        lambda r, e: r[e != 0].mean() / r.mean(),
        "that divides by the mean over every transition, the scoring ones included: divide by the others' mean.",
    ),
    "a difference": (
        lambda r, e: r[e != 0].mean() - r[e == 0].mean(),
        "a difference depends on the reward's scale, which shrinks as the models learn: take the ratio.",
    ),
}


def check_scoring_ratio(candidate: Callable[[np.ndarray, np.ndarray], float]) -> CheckResult:
    """Check a learner's `candidate(r_int, r_ext) -> float`: one rollout's mean intrinsic reward on the transitions
    whose score changed over its mean on the others (`ppo.reward_ratio_on` of r_ext != 0)."""

    def scoring_ratio(r_int: np.ndarray, r_ext: np.ndarray) -> float:
        return reward_ratio_on(r_ext != 0, r_int)

    return _check_formula(
        candidate,
        _scoring_cases(),
        scoring_ratio,
        SCORING_MISTAKES,
        lambda answer, r, e: f"Not yet: on a rollout whose ratio is {scoring_ratio(r, e):.4f} yours gives {answer:.4f}.",
        "Correct: above 1, the reward pays more for a transition that changed the score than for the others.",
    )


# --- notebook 06: the differentiable term in PPO ---
def _welch_cases() -> list[tuple[np.ndarray, np.ndarray]]:
    """Two groups of seeds' scores: equal sizes with unequal spreads (where pooling errs), then unequal sizes."""
    rng = np.random.default_rng(6)
    return [(rng.normal(3, 0.5, 5), rng.normal(2, 2.0, 5)), (rng.normal(1, 1.0, 5), rng.normal(1.5, 0.3, 3))]


def _student_pooled(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    dof = len(a) + len(b) - 2
    pooled = ((len(a) - 1) * a.var(ddof=1) + (len(b) - 1) * b.var(ddof=1)) / dof
    half = stdtrit(dof, 0.975) * np.sqrt(pooled * (1 / len(a) + 1 / len(b)))
    return a.mean() - b.mean(), a.mean() - b.mean() - half, a.mean() - b.mean() + half


def _welch_with(a: np.ndarray, b: np.ndarray, quantile: float | None, ddof: int = 1) -> tuple[float, float, float]:
    """Welch's interval with a given quantile (None: t at the Welch-Satterthwaite dof) and variances of `ddof`."""
    parts = np.array([a.var(ddof=ddof) / len(a), b.var(ddof=ddof) / len(b)])
    if quantile is None:
        dof = parts.sum() ** 2 / (parts[0] ** 2 / (len(a) - 1) + parts[1] ** 2 / (len(b) - 1))
        quantile = stdtrit(dof, 0.975)
    half = quantile * np.sqrt(parts.sum())
    return a.mean() - b.mean(), a.mean() - b.mean() - half, a.mean() - b.mean() + half


WELCH_MISTAKES: dict[str, tuple[Callable[[np.ndarray, np.ndarray], tuple], str]] = {
    "pooled variance": (
        _student_pooled,
        "that is Student's interval, which pools the two groups' variances; a run with the term need not vary as "
        "much as one without: keep each group's variance over its own size.",
    ),
    "a normal quantile": (
        lambda a, b: _welch_with(a, b, ndtri(0.975)),
        "1.96 is the normal's quantile; with five seeds a variance is itself uncertain: take Student's t at the "
        "Welch-Satterthwaite degrees of freedom.",
    ),
    "the population variance": (
        lambda a, b: _welch_with(a, b, None, ddof=0),
        "the variance of a sample of seeds divides by n - 1 (ddof=1), not n.",
    ),
}


def check_welch_difference(candidate: Callable[[np.ndarray, np.ndarray], tuple[float, float, float]]) -> CheckResult:
    """Check a learner's `candidate(a, b) -> (estimate, low, high)`: mean(a) - mean(b) and its Welch 95% interval
    (`statistics.difference`), as every claim of the course is read."""
    for a, b in _welch_cases():
        answer, failed = _attempt(candidate, a, b, what="the estimate and the interval's two ends")
        if failed is not None:
            return _report(failed)
        try:
            answer = np.asarray(answer, dtype=float).reshape(3)
        except (TypeError, ValueError):
            return _report(CheckResult(False, f"return three numbers, (estimate, low, high); got {answer!r}"))
        expected = difference(a, b)
        if np.allclose(answer, (expected.estimate, expected.low, expected.high), atol=1e-9):
            continue
        if abs(answer[0] - expected.estimate) > 1e-9:
            return _report(CheckResult(False, "Not yet: the estimate is the difference of the two groups' means."))
        for name, (mistake, hint) in WELCH_MISTAKES.items():
            if np.allclose(answer[1:], mistake(a, b)[1:], atol=1e-9):
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        return _report(
            CheckResult(
                False,
                "Not yet: the ends differ; the half-width is t(0.975, dof) x the standard error, dof by Welch-Satterthwaite.",
            )
        )
    return _report(
        CheckResult(True, "Correct: Welch's interval, each group with its own variance, as `statistics.difference` gives it.")
    )


# --- notebook 07: the tabletop's method or setup ---
def _reach_cases() -> list[tuple[list[dict], float]]:
    """Runs' rows of (samples, interaction_rate): one that reaches the goal and falls back, one that first meets it
    exactly, one that never gets there."""

    def rows(*rates: float) -> list[dict]:
        return [{"samples": 40 * (i + 1), "interaction_rate": r} for i, r in enumerate(rates)]

    return [(rows(0.1, 0.3, 0.6, 0.4, 0.7), 0.5), (rows(0.2, 0.5, 0.7, 0.9), 0.5), (rows(0.1, 0.3, 0.2), 0.5)]


def _reached(rows: list[dict], rate: float) -> float:
    return next((float(row["samples"]) for row in rows if row["interaction_rate"] >= rate), float("inf"))


REACH_MISTAKES: dict[str, tuple[Callable[[list[dict], float], float], str]] = {
    "the last crossing": (
        lambda rows, rate: next(
            (float(row["samples"]) for row in reversed(rows) if row["interaction_rate"] >= rate), float("inf")
        ),
        "the run reached the goal the first time it got there; a later dip does not undo it.",
    ),
    "strictly above": (
        lambda rows, rate: next((float(row["samples"]) for row in rows if row["interaction_rate"] > rate), float("inf")),
        "a block at exactly the goal's rate has reached it: >=, not >.",
    ),
    "zero for never": (
        lambda rows, rate: _reached(rows, rate) if _reached(rows, rate) < float("inf") else 0.0,
        "a run that never gets there needs more samples than it had, not none: return inf, which a ratio of "
        "samples then treats as censored at the run's length.",
    ),
    "the row's index": (
        lambda rows, rate: next((float(i) for i, row in enumerate(rows) if row["interaction_rate"] >= rate), float("inf")),
        "count samples (the row's `samples`), not rows.",
    ),
}


def check_samples_to_reach(candidate: Callable[[list[dict], float], float]) -> CheckResult:
    """Check a learner's `candidate(rows, rate) -> float`: the samples after which a run's logged interaction rate
    first reaches `rate`, inf if never (`tabletop.samples_to_reach`)."""
    for rows, rate in _reach_cases():
        answer, failed = _attempt(candidate, rows, rate)
        if failed is not None:
            return _report(failed)
        if float(answer) == _reached(rows, rate):
            continue
        for name, (mistake, hint) in REACH_MISTAKES.items():
            if float(answer) == mistake(rows, rate):
                return _report(CheckResult(False, f"Not yet ({name}): {hint}"))
        return _report(
            CheckResult(
                False,
                f"Not yet: for the goal {rate} yours gives {float(answer):g}; walk the rows "
                "in order and stop at the first one at or above the goal.",
            )
        )
    return _report(CheckResult(True, "Correct: the first block at or above the goal, inf where a run never gets there."))


# --- notebook 08: the scale curve read through a band ---
BAND_MISTAKES: dict[str, tuple[Callable[[int, float], float], str]] = {
    "the level shared out": (
        lambda n, level: level / n,
        "each interval must be *more* confident than one alone, not less: share out the error, 1 - level.",
    ),
    "the error multiplied": (
        lambda n, level: 1 - (1 - level) * n,
        "the error allowed in all of them together is 1 - level; each interval gets its n-th part of it.",
    ),
    "one interval's level": (
        lambda n, level: level,
        "at one interval's level, each of n windows may show a chance verdict: about n (1 - level) of them.",
    ),
}


def check_band_level(candidate: Callable[[int, float], float]) -> CheckResult:
    """Check a learner's `candidate(n_windows, level) -> float`: the level of each window's interval for all of
    them to hold at once with probability at least `level`, Bonferroni's (`statistics.simultaneous_level`)."""
    return _check_formula(
        candidate,
        [(30, 0.95), (4, 0.9), (1, 0.95)],
        simultaneous_level,
        BAND_MISTAKES,
        lambda answer, n, level: (
            f"Not yet: for {n} windows at {level} yours gives {answer:.6g}; the chance that "
            "any one of n intervals misses is at most the sum of their chances."
        ),
        "Correct: 1 - (1 - level) / n, Bonferroni's: it needs no assumption on how the windows are correlated.",
    )


# --- notebook 10: what holds ---
CHANCE_MISTAKES: dict[str, tuple[Callable[[int, float], float], str]] = {
    "the level, not its error": (
        lambda n, level: level * n,
        "a claim whose effect is 0 is decided when its interval misses 0, which a 95% interval does 5% of the time.",
    ),
    "the chance of any": (
        lambda n, level: 1 - level**n,
        "that is the chance that at least one claim is decided (for independent claims); the question asks how many.",
    ),
}


def check_chance_verdicts(candidate: Callable[[int, float], float]) -> CheckResult:
    """Check a learner's `candidate(n_claims, level) -> float`: how many of n claims chance alone would decide, were
    no effect real, each read by its own interval at `level` (`synthesis.chance_verdicts`)."""
    return _check_formula(
        candidate,
        [(38, 0.95), (10, 0.9)],
        lambda n, level: (1 - level) * n,  # synthesis.chance_verdicts (the test checks they agree)
        CHANCE_MISTAKES,
        lambda answer, n, level: (
            f"Not yet: for {n} claims at {level} yours gives {answer:.4g}; what share of intervals misses a true 0?"
        ),
        "Correct: (1 - level) a claim, in expectation, whatever the claims' correlation.",
    )
