import numpy as np
import pytest
import torch
from torch import nn

from minilib import rewards


def test_disagreement_is_the_population_variance_on_a_hand_computed_case():
    # two dims, three members: dim 0 values 1, 2, 3 -> variance 2/3; dim 1 values 0, 0, 3 -> variance 2
    preds = torch.tensor([[[1.0, 0.0]], [[2.0, 0.0]], [[3.0, 3.0]]])
    assert torch.allclose(rewards.disagreement(preds), torch.tensor([(2 / 3 + 2) / 2]))


def test_disagreement_is_non_negative_shaped_b_and_order_invariant():
    generator = torch.Generator().manual_seed(0)
    preds = torch.randn(5, 32, 16, generator=generator) * 4
    value = rewards.disagreement(preds)
    assert value.shape == (32,) and value.dtype == torch.float32 and (value >= 0).all()
    shuffled = preds[torch.randperm(5, generator=generator)]
    assert torch.allclose(rewards.disagreement(shuffled), value)


def test_disagreement_is_zero_when_members_agree():
    one = torch.randn(1, 8, 4)
    assert torch.equal(rewards.disagreement(one.repeat(5, 1, 1)), torch.zeros(8))


def test_disagreement_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"\[K, B, D\]"):
        rewards.disagreement(torch.randn(5, 4))
    with pytest.raises(ValueError, match="at least 2 members"):
        rewards.disagreement(torch.randn(1, 4, 3))


def test_prediction_error_is_the_mean_squared_error_per_sample():
    pred, target = torch.tensor([[1.0, 2.0], [0.0, 0.0]]), torch.tensor([[1.0, 0.0], [3.0, 1.0]])
    assert torch.allclose(rewards.prediction_error(pred, target), torch.tensor([2.0, 5.0]))
    with pytest.raises(ValueError, match=r"\[B, D\]"):
        rewards.prediction_error(pred, target[:, :1])


def test_unknown_reward_lists_the_known_ones():
    with pytest.raises(ValueError, match="disagreement, dropout_disagreement, icm, pred_error_variance, prediction_error"):
        rewards.make("novelty")


def _make(name, **kw):
    return rewards.make(name, encoder=nn.Identity(), feat_dim=4, n_actions=2, hidden=16, n_blocks=1, lr=1e-3, **kw)


def test_disagreement_reward_ignores_the_next_state():
    model = _make("disagreement")
    obs, act = torch.randn(6, 4), torch.tensor([0, 1, 0, 1, 0, 1])
    assert torch.equal(model.reward(obs, act, torch.randn(6, 4)), model.reward(obs, act, None))


@pytest.mark.parametrize("name", sorted(rewards.REWARDS))
def test_update_lowers_the_loss_and_accepts_numpy(name):
    torch.manual_seed(0)
    model = _make(name)
    obs = np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32)
    act, next_obs = np.zeros(64, dtype=np.int64), obs[:, ::-1].copy()
    losses = [model.update(obs, act, next_obs)["forward_loss"] for _ in range(100)]
    assert losses[-1] < 0.5 * losses[0]
    assert model.reward(obs, act, next_obs).shape == (64,)


def test_a_nan_in_training_stops_with_the_quantity_named():
    model = _make("disagreement")
    obs = torch.full((4, 4), float("nan"))
    with pytest.raises(FloatingPointError, match="forward_loss is nan"):
        model.update(obs, torch.zeros(4, dtype=torch.long), obs)


def test_wrong_feature_width_is_reported():
    model = _make("prediction_error")
    with pytest.raises(ValueError, match=r"features \[B, 4\]"):
        model.reward(torch.randn(3, 5), torch.zeros(3, dtype=torch.long), torch.randn(3, 5))


def test_it_learns_disagreement_vanishes_on_noise_while_prediction_error_stays_at_the_noise():
    """A deterministic and a noisy transition: the ensemble learns both means and stops disagreeing;
    the single model's error on the noisy one cannot fall below the noise variance."""
    torch.manual_seed(0)
    noise_var = 1.0
    start = {"deterministic": torch.tensor([1.0, 0, 0, 0]), "noisy": torch.tensor([0.0, 1, 0, 0])}
    deterministic_next, noisy_mean = torch.tensor([1.0, -1.0, 0.5, 0.0]), torch.tensor([-0.5, 0.5, 0.0, 1.0])

    def transitions(n, kind=None):
        noisy = torch.rand(n) < 0.5 if kind is None else torch.full((n,), kind == "noisy")
        obs = torch.where(noisy[:, None], start["noisy"], start["deterministic"])
        next_obs = torch.where(
            noisy[:, None], noisy_mean + noise_var**0.5 * torch.randn(n, 4), deterministic_next.expand(n, 4)
        )
        return obs, torch.zeros(n, dtype=torch.long), next_obs

    common = dict(encoder=nn.Identity(), feat_dim=4, n_actions=1, hidden=64, n_blocks=1, lr=1e-3)
    ensemble, single = rewards.make("disagreement", **common), rewards.make("prediction_error", **common)
    held_out = {kind: transitions(4000, kind) for kind in start}
    before = {kind: ensemble.reward(*held_out[kind]).mean().item() for kind in start}
    for _ in range(1000):
        batch = transitions(64)
        ensemble.update(*batch)
        single.update(*batch)
    for kind in start:
        after = ensemble.reward(*held_out[kind]).mean().item()
        assert after < 0.01 * noise_var and after < 0.1 * before[kind], (kind, before[kind], after)
    assert single.reward(*held_out["noisy"]).mean().item() > 0.8 * noise_var
    assert single.reward(*held_out["deterministic"]).mean().item() < 0.05 * noise_var


def test_pred_error_variance_is_zero_when_members_err_equally_though_they_disagree(monkeypatch):
    model = _make("pred_error_variance", k=2)
    target = torch.zeros(3, 4)
    opposite = torch.stack([torch.ones(3, 4), -torch.ones(3, 4)])  # same error, opposite predictions
    monkeypatch.setattr(model.ensemble, "forward", lambda feat, act: opposite)
    act = torch.zeros(3, dtype=torch.long)
    assert torch.equal(model.reward(torch.randn(3, 4), act, target), torch.zeros(3))
    assert (rewards.disagreement(opposite) > 0).all()
    uneven = torch.stack([torch.ones(3, 4), 3 * torch.ones(3, 4)])
    monkeypatch.setattr(model.ensemble, "forward", lambda feat, act: uneven)
    assert torch.allclose(model.reward(torch.randn(3, 4), act, target), torch.full((3,), 16.0))  # errors 1 and 9


def test_dropout_disagreement_uses_one_network_and_its_dropout_masks():
    model = _make("dropout_disagreement", dropout=0.3, n_samples=8)
    assert not hasattr(model, "ensemble")
    obs, act = torch.randn(16, 4), torch.zeros(16, dtype=torch.long)
    assert (model.reward(obs, act) > 0).all()
    model.forward_model.drop.p = 0.0  # without dropout every sample is the same network: no disagreement
    assert torch.equal(model.reward(obs, act), torch.zeros(16))
    with pytest.raises(ValueError, match="strictly between 0 and 1"):
        _make("dropout_disagreement", dropout=0.0)


class _Linear(nn.Module):
    def __init__(self):
        super().__init__()
        self.layer = nn.Linear(4, 4)

    def forward(self, x):
        return self.layer(x.float())


def test_icm_learns_its_features_while_the_other_rewards_keep_them_fixed():
    torch.manual_seed(0)
    obs, act = torch.randn(32, 4), torch.randint(2, (32,))
    next_obs = obs + torch.where(act[:, None] == 1, 1.0, -1.0)  # the action is visible in s' - s
    for name in sorted(rewards.REWARDS):
        encoder = _Linear()
        before = encoder.layer.weight.clone()
        model = rewards.make(name, encoder=encoder, feat_dim=4, n_actions=2, hidden=16, n_blocks=1, lr=1e-2)
        losses = [model.update(obs, act, next_obs) for _ in range(30)]
        changed = not torch.equal(before, encoder.layer.weight)
        assert changed == (name == "icm"), name
    assert losses[-1].keys() == {"forward_loss"}
    icm = rewards.make("icm", encoder=_Linear(), feat_dim=4, n_actions=2, hidden=16, n_blocks=1, lr=1e-2)
    inverse = [icm.update(obs, act, next_obs)["inverse_loss"] for _ in range(60)]
    assert inverse[-1] < 0.5 * inverse[0]  # the inverse model learns to read the action from (s, s')


@pytest.mark.parametrize("name", ["prediction_error", "icm", "pred_error_variance"])
def test_rewards_built_on_the_next_state_depend_on_it(name):
    model = _make(name)
    obs, act = torch.randn(6, 4), torch.zeros(6, dtype=torch.long)
    assert not torch.allclose(model.reward(obs, act, torch.randn(6, 4)), model.reward(obs, act, torch.randn(6, 4)))


@pytest.mark.parametrize("name", ["prediction_error", "icm", "pred_error_variance"])
def test_rewards_of_the_next_state_refuse_to_score_without_it(name):
    with pytest.raises(ValueError, match="needs next_obs"):
        _make(name).reward(torch.randn(3, 4), torch.zeros(3, dtype=torch.long))


def test_icm_built_as_the_experiments_build_it_learns_its_cnn_from_the_inverse_loss_alone():
    # make_on_random_features hands every reward a CNN built frozen (nets.random_feature_encoder); ICM must train it
    torch.manual_seed(0)
    obs = torch.randint(0, 256, (64, 1, 16, 32), dtype=torch.uint8)
    act = torch.randint(5, (64,))
    next_obs = torch.roll(obs, shifts=1, dims=-1)
    built = {
        name: rewards.make_on_random_features(
            name, (1, 16, 32), 5, np.full((1, 16, 32), 128.0), 60.0, feat_dim=16, hidden=16, n_blocks=1, lr=1e-3
        )
        for name in ("icm", "prediction_error")
    }
    before = {name: [p.clone() for p in model.encoder.parameters()] for name, model in built.items()}
    for model in built.values():
        for _ in range(3):
            model.update(obs, act, next_obs)
    changed = {
        name: any(not torch.equal(a, b) for a, b in zip(before[name], model.encoder.parameters()))
        for name, model in built.items()
    }
    assert changed == {"icm": True, "prediction_error": False}
    icm = built["icm"]
    losses = icm.losses(obs, act, next_obs)
    from_forward = torch.autograd.grad(losses["forward_loss"], list(icm.encoder.parameters()), allow_unused=True)
    from_inverse = torch.autograd.grad(losses["inverse_loss"], list(icm.encoder.parameters()), allow_unused=True)
    assert all(g is None for g in from_forward)  # the forward model sees detached features
    assert all(g is not None for g in from_inverse) and any(g.abs().max() > 0 for g in from_inverse)
