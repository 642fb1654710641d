import numpy as np
import pytest
import torch
from torch import nn

from minilib import differentiable, explorers
from minilib.ensemble import ForwardEnsemble
from minilib.nets import ActionMapForwardNet, RotatedFCNPolicy, frozen, straight_through
from minilib.rewards import disagreement


def test_a_straight_through_sample_is_one_hot_and_carries_the_gradient_of_the_probabilities():
    logits = torch.randn(6, 5, requires_grad=True)
    sample = straight_through(logits, torch.Generator().manual_seed(0))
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
    hard = straight_through(policy(feat), torch.Generator().manual_seed(1)).detach()
    params = [policy.weight, policy.bias]
    start = [p.detach().clone() for p in params]

    def objective():  # the straight-through path, with the hard sample of the start held fixed
        probs = torch.softmax(policy(feat), -1)
        return disagreement(ensemble(feat, hard + probs - probs_start)).sum()

    with torch.no_grad():
        probs_start = torch.softmax(policy(feat), -1)
    policy.zero_grad()
    with frozen(ensemble):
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
    with frozen(ensemble):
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
    same = disagreement(ensemble(feat, straight_through(policy(feat))))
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


def _map_ensemble(obs_shape=(4, 16, 16), rotations=4, seed=0):
    torch.manual_seed(seed)
    return ForwardEnsemble(
        k=3,
        feat_dim=2,
        n_actions=2 * rotations * obs_shape[1] * obs_shape[2],
        member=lambda: ActionMapForwardNet(obs_shape, rotations, width=8, outputs=2),
    )


def test_the_action_map_model_predicts_each_action_from_its_row_of_the_outcome_map():
    obs_shape, rotations = (4, 16, 16), 4
    model = _map_ensemble(obs_shape, rotations).members[0]
    obs, actions = torch.rand(6, *obs_shape), torch.tensor([0, 15, 300, 1023, 1500, 2047])
    every = model.outcome_map(obs)
    assert every.shape == (6, 2 * rotations * 16 * 16, 2)
    rows = every[torch.arange(6), actions]
    torch.testing.assert_close(model(obs, actions), rows)  # one rotated copy per action gives the same outcome
    torch.testing.assert_close(model(obs, nn.functional.one_hot(actions, every.shape[1]).float()), rows)  # so does a one-hot
    assert not torch.allclose(rows[0], rows[1])  # a push at pixel (0, 0) and one at (0, 15) predict different outcomes
    with pytest.raises(ValueError, match="observations must have shape"):
        model(torch.rand(2, 3, 16, 16), torch.tensor([0, 0]))
    with pytest.raises(ValueError, match="actions must lie in"):
        model(obs[:1], torch.tensor([every.shape[1]]))
    assert RotatedFCNPolicy(obs_shape, rotations)(obs).shape == (6, every.shape[1])  # the policy scores every action


def test_the_disagreement_map_is_eq_1_for_every_action_and_zero_where_members_agree():
    ensemble, obs = _map_ensemble(), torch.rand(2, 4, 16, 16)
    maps = differentiable.outcome_maps(ensemble, obs)
    actions = torch.tensor([7, 1234])
    every = differentiable.disagreement_map(maps)
    torch.testing.assert_close(every[torch.arange(2), actions], disagreement(ensemble(obs, actions)))
    assert (every >= 0).all() and every.max() > 0
    assert differentiable.disagreement_map(maps[:1].expand(3, -1, -1, -1)).abs().max() == 0  # identical members


def test_straight_through_from_the_maps_is_the_straight_through_of_the_ensemble():
    ensemble, obs = _map_ensemble(), torch.rand(2, 4, 16, 16)
    logits = torch.randn(2, ensemble.n_actions, requires_grad=True)
    from_maps = differentiable.straight_through_disagreement(
        differentiable.outcome_maps(ensemble, obs), logits, 3, torch.Generator().manual_seed(5)
    )
    with frozen(ensemble):
        direct = differentiable.policy_disagreement(
            ensemble, obs.repeat_interleave(3, 0), logits.repeat_interleave(3, 0), torch.Generator().manual_seed(5)
        )
    torch.testing.assert_close(from_maps.flatten(), direct)
    (grad_maps,) = torch.autograd.grad(from_maps.sum(), logits)
    (grad_direct,) = torch.autograd.grad(direct.sum(), logits)
    torch.testing.assert_close(grad_maps, grad_direct)
    assert grad_maps.abs().max() > 0


def test_the_expected_disagreement_has_the_exact_gradient_and_a_policy_climbs_it_to_the_most_uncertain_action():
    disagreements = torch.tensor([[0.1, 0.2, 3.0, 0.0]])
    logits = torch.zeros(1, 4, requires_grad=True)
    objective = differentiable.expected_disagreement(disagreements, logits)
    torch.testing.assert_close(objective, disagreements.mean(-1))  # uniform policy: the mean over actions
    objective.sum().backward()
    probs = torch.full((1, 4), 0.25)
    torch.testing.assert_close(logits.grad, probs * (disagreements - (probs * disagreements).sum()))  # d/d logits of E_pi r
    optimiser = torch.optim.Adam([logits], lr=0.1)
    for _ in range(100):
        optimiser.zero_grad()
        (-differentiable.expected_disagreement(disagreements, logits).sum()).backward()
        optimiser.step()
    assert torch.softmax(logits, -1)[0, 2] > 0.9


def test_the_image_change_is_zero_for_an_untouched_table_and_tells_a_move_from_a_removal():
    before = np.zeros((2, 4, 8, 8), dtype=np.uint8)
    before[:, :, 2:4, 2:4] = 200
    moved, removed = before.copy(), before.copy()
    moved[0, :, 2:4, 2:4], moved[0, :, 2:4, 4:6] = 0, 200
    removed[1, :, 2:4, 2:4] = 0
    assert explorers.image_change(before, before).abs().max() == 0
    change = explorers.image_change(before, np.stack([moved[0], removed[1]]))
    assert change.shape == (2, 8) and (change[:, :4] > 0).all()
    assert change[0, 4:].abs().max() < 1e-6 and (change[1, 4:] < 0).all()  # a move keeps the sum, a removal lowers it


def test_every_minibatch_of_the_models_holds_the_newest_transitions():
    buffer = explorers.ReplayBuffer((1, 2, 2), capacity=10)
    for step in range(4):  # 12 transitions into 10 places: the newest three lie at 9, 0, 1
        buffer.add(np.full((3, 1, 2, 2), step, np.uint8), np.arange(3) + 3 * step, np.zeros((3, 1, 2, 2), np.uint8))
    index = buffer.sample(8, np.random.default_rng(0), with_latest=True)
    assert list(index[:3]) == [1, 0, 9] and set(buffer.actions[index[:3]]) == {9, 10, 11}
    assert len(index) == 8 and (index < buffer.size).all()


def test_reinforce_refuses_a_reward_it_does_not_know_or_models_that_do_not_fit_it():
    obs_shape = (4, 8, 8)
    policy = RotatedFCNPolicy(obs_shape, 2)
    single = explorers.ForwardModel(ActionMapForwardNet(obs_shape, 2, 4, outputs=8))
    with pytest.raises(ValueError, match="choose one of prediction_error, disagreement"):
        explorers.Reinforce(policy, single, explorers.image_change, 1e-3, 1e-3, reward="surprise")
    with pytest.raises(ValueError, match="ForwardEnsemble"):
        explorers.Reinforce(policy, single, explorers.image_change, 1e-3, 1e-3, reward="disagreement")


def test_the_straight_through_gradient_points_the_exact_ones_way_where_actions_do_not_covary():
    # each action's predictions vary in a dimension of its own, so the covariance between different actions is 0
    # and, under a uniform policy, the straight-through gradient's expectation 2 C pi is parallel to the exact diag(C)
    n_actions, batch = 8, 3
    spread = torch.rand(4, batch, n_actions, generator=torch.Generator().manual_seed(0)) + 0.1
    maps = torch.diag_embed(spread * torch.tensor([1.0, -1.0, 2.0, -2.0])[:, None, None])  # [K, B, A, D = A]
    policy = nn.Linear(5, n_actions)
    nn.init.zeros_(policy.weight), nn.init.zeros_(policy.bias)
    obs = torch.randn(batch, 5)
    in_logits, in_weights = differentiable.gradient_cosines(policy, maps, obs, 4_000, torch.Generator().manual_seed(1))
    assert in_logits.shape == (batch,) and (in_logits > 0.95).all() and in_weights > 0.95
    # one sample a state: the gradient at one action mostly points elsewhere
    one, _ = differentiable.gradient_cosines(policy, maps, obs, 1, torch.Generator().manual_seed(1))
    assert (one < in_logits).all()
