import numpy as np
import pytest
import torch
from torch import nn

from minilib import differentiable
from minilib.ensemble import ForwardEnsemble
from minilib.nets import PixelActionForwardNet, RotatedFCNPolicy
from minilib.rewards import disagreement


def test_a_straight_through_sample_is_one_hot_and_carries_the_gradient_of_the_probabilities():
    logits = torch.randn(6, 5, requires_grad=True)
    sample = differentiable.straight_through(logits, torch.Generator().manual_seed(0))
    assert torch.equal(sample.detach().sum(-1), torch.ones(6)) and set(sample.detach().unique().tolist()) <= {0.0, 1.0}
    weights = torch.randn(6, 5)
    (sample * weights).sum().backward()
    probs = torch.softmax(logits.detach(), -1)
    expected = probs * (weights - (probs * weights).sum(-1, keepdim=True))  # d/d logits of sum(softmax * w)
    torch.testing.assert_close(logits.grad, expected)


def _tiny_problem(seed=0):
    torch.manual_seed(seed)
    ensemble = ForwardEnsemble(k=3, feat_dim=4, n_actions=3, hidden=8, n_blocks=1)
    policy = nn.Linear(4, 3)
    feat = torch.randn(5, 4)
    return ensemble, policy, feat


def test_the_policy_gradient_of_the_disagreement_is_nonzero_and_matches_finite_differences():
    ensemble, policy, feat = _tiny_problem()
    hard = differentiable.straight_through(policy(feat), torch.Generator().manual_seed(1)).detach()
    params = [policy.weight, policy.bias]
    start = [p.detach().clone() for p in params]

    def objective():  # the straight-through path, with the hard sample of the start held fixed
        probs = torch.softmax(policy(feat), -1)
        return disagreement(ensemble(feat, hard + probs - probs_start)).sum()

    with torch.no_grad():
        probs_start = torch.softmax(policy(feat), -1)
    policy.zero_grad()
    with differentiable.frozen(ensemble):
        objective().backward()
    analytic = torch.cat([p.grad.flatten() for p in params])
    assert analytic.abs().max() > 1e-4, "no gradient reached the policy"
    assert all(p.grad is None for p in ensemble.parameters()), "the frozen ensemble took a gradient"

    numeric, eps = torch.zeros_like(analytic), 1e-3
    flat_index = 0
    for p, p0 in zip(params, start):
        for i in range(p.numel()):
            with torch.no_grad():
                p.view(-1)[i] = p0.view(-1)[i] + eps
                up = objective().item()
                p.view(-1)[i] = p0.view(-1)[i] - eps
                down = objective().item()
                p.view(-1)[i] = p0.view(-1)[i]
            numeric[flat_index] = (up - down) / (2 * eps)
            flat_index += 1
    torch.testing.assert_close(analytic, numeric, rtol=1e-2, atol=1e-5)


def test_it_learns_the_policy_moves_to_the_action_the_members_disagree_on():
    torch.manual_seed(0)
    ensemble = ForwardEnsemble(k=5, feat_dim=2, n_actions=4, hidden=16, n_blocks=1)
    feat = torch.zeros(64, 2)
    for _ in range(300):  # members agree (predict 0) on actions 0-2 and are trained to different targets on action 3
        act = torch.randint(4, (64,))
        loss = 0
        for i, member in enumerate(ensemble.members):
            target = torch.where((act == 3)[:, None], torch.full((64, 2), float(i - 2)), torch.zeros(64, 2))
            loss = loss + ((member(feat, act) - target) ** 2).mean()
        ensemble.zero_grad()
        loss.backward()
        with torch.no_grad():
            for p in ensemble.parameters():
                p -= 0.05 * p.grad
    logits = torch.zeros(4, requires_grad=True)
    optimiser = torch.optim.Adam([logits], lr=0.05)
    with differentiable.frozen(ensemble):
        for _ in range(100):
            objective = differentiable.policy_disagreement(ensemble, feat, logits.expand(64, 4)).mean()
            optimiser.zero_grad()
            (-objective).backward()
            optimiser.step()
    assert torch.softmax(logits, -1)[3] > 0.9


def test_multi_step_disagreement_is_the_one_step_objective_at_horizon_one_and_reaches_every_step():
    ensemble, policy, feat = _tiny_problem()
    torch.manual_seed(3)
    one = differentiable.multi_step_disagreement(ensemble, policy, feat, horizon=1)
    torch.manual_seed(3)
    same = disagreement(ensemble(feat, differentiable.straight_through(policy(feat))))
    torch.testing.assert_close(one, same)
    torch.manual_seed(3)
    undiscounted_later = differentiable.multi_step_disagreement(ensemble, policy, feat, horizon=3, discount=0.0)
    torch.testing.assert_close(undiscounted_later, one)  # with discount 0 only the first step counts
    torch.manual_seed(3)
    three = differentiable.multi_step_disagreement(ensemble, policy, feat, horizon=3, discount=0.9)
    assert three.shape == (5,) and (three > one).all()  # same first step, then imagined steps add disagreement
    policy.zero_grad()
    three.sum().backward()
    assert policy.weight.grad.abs().max() > 0
    with pytest.raises(ValueError, match="horizon"):
        differentiable.multi_step_disagreement(ensemble, policy, feat, horizon=0)


def test_the_pixel_action_model_sees_the_action_at_its_pixel_and_the_policy_scores_every_action():
    obs_shape, rotations = (4, 16, 16), 4
    policy = RotatedFCNPolicy(obs_shape, rotations)
    logits = policy(torch.rand(3, *obs_shape))
    assert logits.shape == (3, 2 * rotations * 16 * 16)
    model = PixelActionForwardNet(obs_shape, 2 * rotations, width=8)
    obs = torch.rand(2, *obs_shape)
    left, right = model(obs, torch.tensor([0, 0])), model(obs, torch.tensor([15, 15]))
    assert not torch.allclose(left, right)  # a push at pixel (0, 0) and one at (0, 15) predict different outcomes
    with pytest.raises(ValueError, match="observations must have shape"):
        model(torch.rand(2, 3, 16, 16), torch.tensor([0, 0]))


def test_reinforce_refuses_a_reward_it_does_not_know_or_models_that_do_not_fit_it():
    obs_shape = (4, 8, 8)
    policy, target = RotatedFCNPolicy(obs_shape, 2), nn.Sequential(nn.Flatten(), nn.Linear(256, 4))
    single = differentiable.ForwardModel(PixelActionForwardNet(obs_shape, 4, 4))
    with pytest.raises(ValueError, match="choose one of prediction_error, disagreement"):
        differentiable.Reinforce(policy, single, target, 1e-3, 1e-3, reward="surprise")
    with pytest.raises(ValueError, match="ForwardEnsemble"):
        differentiable.Reinforce(policy, single, target, 1e-3, 1e-3, reward="disagreement")
