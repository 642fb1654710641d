"""The paper's differentiable objectives (sections 3.3 and 4): eq. 2's policy term, by straight-through samples or
in exact expectation, the multi-step objective, and the term that PPO adds to its loss (section 5.3 A). The tabletop
explorers that use them, with their replay buffer and the REINFORCE baselines, are `minilib.explorers`.

The disagreement r(x, a) = Var_k f_k(x, a) (eq. 1) does not depend on the next state, so it is a
differentiable function of the action, and with a straight-through sample of the policy's action
(Bengio et al. 2013) a differentiable function of the policy's parameters. Eq. 2 alternates two steps:

    min over theta_1..k of  sum_k || f_k(x_t, a_t) - phi(x_{t+1}) ||^2   (policy frozen; observed transitions)
    max over theta_P    of  Var_k f_k(x_t, a_t),  a_t = pi(x_t; theta_P)  (ensemble frozen)

The policy step needs no new sample: every state seen so far can be asked "which action would the
models disagree on?", and the answer is a gradient for every action at once, not one scalar per sample
as REINFORCE gets.
"""

from __future__ import annotations

from typing import Callable

import torch
from torch.nn import functional as F

from minilib import rewards
from minilib.ensemble import ForwardEnsemble
from minilib.nets import straight_through
from minilib.rewards import disagreement


def policy_disagreement(
    ensemble: ForwardEnsemble, inputs: torch.Tensor, logits: torch.Tensor, generator: torch.Generator | None = None
) -> torch.Tensor:
    """The one-step objective of eq. 2 for each state [B]: the disagreement of the policy's own
    straight-through action, differentiable in the policy's logits."""
    return disagreement(ensemble(inputs, straight_through(logits, generator)))


def outcome_maps(ensemble: ForwardEnsemble, inputs: torch.Tensor) -> torch.Tensor:
    """Every member's prediction for every action, [K, B, A, D], in one pass each (`ActionMapForwardNet`);
    without gradients: in the policy's step the ensemble is a constant."""
    with torch.no_grad():
        return torch.stack([member.outcome_map(inputs) for member in ensemble.members])


def disagreement_map(maps: torch.Tensor) -> torch.Tensor:
    """r(x, a) of eq. 1 for every action, [B, A], from `outcome_maps` [K, B, A, D]."""
    return disagreement(maps.flatten(1, 2)).view(maps.shape[1], maps.shape[2])


def straight_through_disagreement(
    maps: torch.Tensor,
    logits: torch.Tensor,
    samples: int,
    generator: torch.Generator | None = None,
    sample: Callable[[torch.Tensor], torch.Tensor] | None = None,
) -> torch.Tensor:
    """`policy_disagreement` from `outcome_maps`, `samples` straight-through actions per state, [B, samples]:
    f_k(x, a) = onehot(a) . F_k(x), so the maps are computed once for all the samples. `sample(logits)` draws the
    straight-through actions (None: `nets.straight_through` from `generator`)."""
    batch, n_actions = logits.shape
    repeated = logits.repeat_interleave(samples, 0)
    drawn = straight_through(repeated, generator) if sample is None else sample(repeated)
    actions = drawn.view(batch, samples, n_actions)
    preds = torch.einsum("bsa,kbad->kbsd", actions, maps).flatten(1, 2)
    return disagreement(preds).view(batch, samples)


def expected_disagreement(disagreements: torch.Tensor, logits: torch.Tensor) -> torch.Tensor:
    """E_{a ~ pi(x)} r(x, a) = sum_a pi(a | x) r(x, a) for each state [B]: eq. 2's objective in expectation over
    the policy's action, exact when r is known for every action, so its gradient has no sampling noise.
    The straight-through estimate (`policy_disagreement`) is a biased one of this gradient, as r is quadratic
    in the one-hot action: at a sampled action it follows the members' covariances, not each action's r."""
    return (F.softmax(logits, dim=-1) * disagreements).sum(dim=-1)


def multi_step_disagreement(
    ensemble: ForwardEnsemble,
    policy: Callable[[torch.Tensor], torch.Tensor],
    feat: torch.Tensor,
    horizon: int,
    discount: float = 1.0,
) -> torch.Tensor:
    """The multi-step objective of section 3.3 for each start [B]: sum_t discount^t r(x_t, a_t), where x_0 = feat,
    a_t is a straight-through sample of policy(x_t) and x_{t+1} is the ensemble's mean prediction.

    The whole imagined trajectory is differentiable, so every action is pushed towards future disagreement.
    """
    if horizon < 1:
        raise ValueError(f"horizon must be at least 1, got {horizon}")
    total, state = torch.zeros(feat.shape[0], device=feat.device), feat
    for t in range(horizon):
        preds = ensemble(state, straight_through(policy(state)))
        total = total + discount**t * disagreement(preds)
        state = preds.mean(dim=0)
    return total


def gradient_cosines(
    policy: torch.nn.Module, maps: torch.Tensor, obs: torch.Tensor, samples: int, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, float]:
    """How far the straight-through gradient of eq. 2's objective (`samples` actions a state) points the way of
    the exact expectation's: the cosine of the two gradients in each state's logits [B], and in the policy's
    parameters for the whole batch (the direction a policy step takes), from `outcome_maps` [K, B, A, D].

    The policy's parameters are shared by every action and every state, so a gradient that is noisy action
    by action can still point the right way for the weights."""
    logits = policy(obs)
    exact = expected_disagreement(disagreement_map(maps), logits).mean()
    estimate = straight_through_disagreement(maps, logits, samples, generator).mean()
    weights = [w for w in policy.parameters() if w.requires_grad]
    (exact_logits, *exact_weights), (estimate_logits, *estimate_weights) = (
        torch.autograd.grad(objective, [logits, *weights], retain_graph=True) for objective in (exact, estimate)
    )
    flat = lambda grads: torch.cat([g.flatten() for g in grads])
    in_logits = F.cosine_similarity(exact_logits, estimate_logits, dim=-1)
    return in_logits, F.cosine_similarity(flat(exact_weights), flat(estimate_weights), dim=0).item()


def allows_term(reward) -> bool:
    """Whether a reward (a class of `rewards.REWARDS` or a module built from one) can give PPO the differentiable
    term: it must not depend on the next state, and be differentiable in the action (`differentiable_reward`)."""
    return hasattr(reward, "differentiable_reward") and not reward.uses_next_state


TERM_REWARDS = tuple(name for name, reward in rewards.REWARDS.items() if allows_term(reward))  # disagreement


def balanced_disagreement_term(
    reward: rewards.DisagreementReward,
    feat: torch.Tensor,
    logits: torch.Tensor,
    policy_loss: torch.Tensor,
    head_weight: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """The term PPO adds to its loss (section 5.3 A): the disagreement of the policy's own straight-through actions
    on the minibatch's states `feat` (mean over states), weighted so that its gradient on the policy has the norm
    of the surrogate's.

    The raw disagreement's gradient is a small fraction of the surrogate's, so at weight 1 "PPO + differentiable"
    would be PPO; balanced on every minibatch, PPO's differentiable_coef says how much it counts against the
    surrogate (1: as much). Both reach the policy's parameters only through the logits, so their gradients on
    the logits layer's weight `head_weight`, one matrix product each, measure them; the ratio on all the
    parameters is logged once an update (`gradient_ratio`).
    """
    term = reward.differentiable_reward(feat, straight_through(logits)).mean()
    (surrogate_grad,) = torch.autograd.grad(policy_loss, head_weight, retain_graph=True)
    (term_grad,) = torch.autograd.grad(term, head_weight, retain_graph=True)
    weight = surrogate_grad.norm() / term_grad.norm().clamp_min(1e-12)
    return {
        "differentiable_disagreement": term,
        "differentiable_weight": weight.detach(),
        "differentiable_term": weight.detach() * term,
    }


def gradient_ratio(loss: torch.Tensor, reference: torch.Tensor, parameters) -> float:
    """||d loss / d theta|| / ||d reference / d theta|| over the `parameters` theta that require a gradient."""
    params = [p for p in parameters if p.requires_grad]
    norms = [
        torch.sqrt(
            sum((g**2).sum() for g in torch.autograd.grad(x, params, retain_graph=True, allow_unused=True) if g is not None)
        )
        for x in (loss, reference)
    ]
    return float(norms[0] / norms[1].clamp_min(1e-12))
