import pytest
import torch
from torch.profiler import ProfilerActivity, profile

from minilib.ensemble import ForwardEnsemble
from minilib.nets import ConvTrunk, ResidualForwardNet, Standardize, one_hot_actions


def test_residual_forward_net_matches_the_reference_layout():
    feat, n_actions, hidden, n_blocks = 512, 18, 512, 4
    net = ResidualForwardNet(feat, n_actions, hidden, n_blocks)
    linear_shapes = [tuple(m.weight.shape) for m in net.modules() if isinstance(m, torch.nn.Linear)]
    assert linear_shapes[0] == (hidden, feat + n_actions)
    assert linear_shapes[1:-1] == [(hidden, hidden + n_actions)] * (2 * n_blocks)  # the action at every layer
    assert linear_shapes[-1] == (feat, hidden + n_actions)
    expected = (
        (feat + n_actions + 1) * hidden + 2 * n_blocks * (hidden + n_actions + 1) * hidden + (hidden + n_actions + 1) * feat
    )
    assert sum(p.numel() for p in net.parameters()) == expected


def test_the_action_changes_the_prediction():
    net = ResidualForwardNet(6, 3, hidden=16, n_blocks=1)
    feat = torch.randn(4, 6).repeat(3, 1)
    act = torch.arange(3).repeat_interleave(4)
    out = net(feat, act)
    assert not torch.allclose(out[:4], out[4:8])


def test_one_hot_actions_accepts_integers_and_differentiable_floats():
    assert torch.equal(one_hot_actions(torch.tensor([2, 0]), 3), torch.tensor([[0.0, 0, 1], [1, 0, 0]]))
    soft = torch.rand(2, 3, requires_grad=True)
    assert one_hot_actions(soft, 3) is soft
    with pytest.raises(ValueError, match=r"lie in \[0, 3\)"):
        one_hot_actions(torch.tensor([3]), 3)
    with pytest.raises(ValueError, match=r"\[B, 3\]"):
        one_hot_actions(torch.rand(2, 4), 3)


def test_ensemble_shape_dtype_and_members_differ_at_init():
    ensemble = ForwardEnsemble(k=5, feat_dim=8, n_actions=2, hidden=16, n_blocks=1)
    preds = ensemble(torch.randn(7, 8), torch.zeros(7, dtype=torch.long))
    assert preds.shape == (5, 7, 8) and preds.dtype == torch.float32
    assert all(not torch.allclose(preds[0], preds[i]) for i in range(1, 5))


def test_masks_keep_about_keep_prob_scaled_and_differ_between_members():
    ensemble = ForwardEnsemble(k=5, feat_dim=4, n_actions=1, hidden=8, n_blocks=1, keep_prob=0.8)
    masks = ensemble.masks(20000)
    assert set(masks.unique().tolist()) == {0.0, 1 / 0.8}
    assert abs((masks > 0).float().mean().item() - 0.8) < 0.01
    assert abs(masks.mean().item() - 1.0) < 0.02  # the 1/keep scale keeps the loss unbiased
    assert all(not torch.equal(masks[0], masks[i]) for i in range(1, 5))
    assert not torch.equal(masks, ensemble.masks(20000))  # fresh every minibatch


def test_a_masked_out_sample_sends_no_gradient_to_that_member(monkeypatch):
    ensemble = ForwardEnsemble(k=3, feat_dim=4, n_actions=1, hidden=8, n_blocks=1)
    fixed = torch.tensor([[1.25, 0.0], [0.0, 1.25], [1.25, 1.25]])  # member 0 keeps sample 0 only, member 1 sample 1
    monkeypatch.setattr(ensemble, "masks", lambda batch_size, device=None: fixed)
    feat, act, target = torch.randn(2, 4), torch.zeros(2, dtype=torch.long), torch.randn(2, 4)
    gradients = []
    for second_target in (target, target + torch.tensor([[0.0], [5.0]])):  # move sample 1's target only
        ensemble.zero_grad()
        ensemble.loss(feat, act, second_target).backward()
        gradients.append([member.out.weight.grad.clone() for member in ensemble.members])
    assert torch.allclose(gradients[0][0], gradients[1][0])  # member 0 never saw sample 1
    assert not torch.allclose(gradients[0][1], gradients[1][1])
    assert not torch.allclose(gradients[0][2], gradients[1][2])


def test_loss_is_the_sum_of_member_losses_not_their_mean():
    ensemble = ForwardEnsemble(k=4, feat_dim=3, n_actions=1, hidden=8, n_blocks=1, keep_prob=1.0)
    feat, act, target = torch.randn(10, 3), torch.zeros(10, dtype=torch.long), torch.randn(10, 3)
    preds = ensemble(feat, act)
    per_member = ((preds - target) ** 2).mean(dim=(1, 2))
    assert torch.allclose(ensemble.loss(feat, act, target), per_member.sum())


def test_ensemble_rejects_bad_shapes_and_sizes():
    ensemble = ForwardEnsemble(k=2, feat_dim=3, n_actions=1, hidden=4, n_blocks=1)
    with pytest.raises(ValueError, match=r"\[B, 3\]"):
        ensemble(torch.randn(5, 4), torch.zeros(5, dtype=torch.long))
    with pytest.raises(ValueError, match="next features"):
        ensemble.loss(torch.randn(5, 3), torch.zeros(5, dtype=torch.long), torch.randn(5, 2))
    with pytest.raises(ValueError, match="at least 2 members"):
        ForwardEnsemble(k=1, feat_dim=3)
    with pytest.raises(ValueError, match="keep_prob"):
        ForwardEnsemble(k=2, feat_dim=3, keep_prob=0.0)


def test_standardize_gives_uint8_pixels_the_numbers_of_the_fused_pass_on_them_and_of_x_minus_mean_over_std():
    generator = torch.Generator().manual_seed(0)
    pixels = torch.randint(0, 256, (16, 4, 84, 84), dtype=torch.uint8, generator=generator)
    mean, std = torch.rand(4, 84, 84, generator=generator) * 255, 37.5
    standardize = Standardize(mean, std)
    former = torch.addcmul(
        -standardize.mean / standardize.std, pixels, 1 / standardize.std
    )  # the fused pass on the uint8 pixels (slow)
    assert torch.equal(standardize(pixels), former) and torch.equal(standardize(pixels), standardize(pixels.float()))
    torch.testing.assert_close(standardize(pixels), (pixels.float() - mean) / std, rtol=0, atol=1e-5)
    assert standardize(pixels).dtype == torch.float32


def _copies_of(batch: torch.Tensor, run) -> int:
    """How many aten::copy_ calls of a tensor of `batch`'s shape `run()` makes (layout conversions and casts)."""
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        run()
    return sum(
        1
        for event in prof.events()
        if event.name == "aten::copy_" and event.input_shapes and event.input_shapes[0] == list(batch.shape)
    )


def test_a_channels_last_trunk_converts_an_nchw_batch_once_for_both_passes_with_the_same_numbers():
    torch.manual_seed(0)
    trunk = ConvTrunk((4, 84, 84), 32, ((8, 8, 4), (8, 4, 2))).to(memory_format=torch.channels_last)
    batch = torch.randn(16, 4, 84, 84)

    def forward_backward(forward):
        trunk.zero_grad()
        out = forward(batch)
        out.square().sum().backward()
        return out.detach(), [p.grad.clone() for p in trunk.parameters()]

    def unconverted(x):  # the convolutions given the NCHW batch as it is: mkldnn converts it in each pass
        return trunk.linear(trunk.convs(x))

    assert _copies_of(batch, lambda: forward_backward(trunk)) == 1
    assert _copies_of(batch, lambda: forward_backward(unconverted)) == 2
    (out, grads), (out_before, grads_before) = forward_backward(trunk), forward_backward(unconverted)
    assert torch.equal(out, out_before) and all(torch.equal(g, h) for g, h in zip(grads, grads_before))
    assert _copies_of(batch, lambda: ConvTrunk((4, 84, 84), 32, ((8, 8, 4),))(batch)) == 0  # NCHW weights: nothing to convert


@pytest.mark.parametrize("reward", ["disagreement", "prediction_error", "icm", "dropout_disagreement"])
def test_the_experiments_forward_models_start_as_the_authors_dense_layers(reward):
    # built the way the grid's runs build them (runs.reward_builder): every dense layer of the forward models, and
    # ICM's inverse head, Glorot-uniform (U(-b, b), b = sqrt(6 / (fan_in + fan_out)), variance b^2 / 3) with zero
    # biases, as tf.layers.dense in the authors' dynamics.py; the fixed feature CNN keeps its own init
    from minilib.experiments.minatar import MinAtarConfig
    from minilib.experiments.runs import reward_builder

    torch.manual_seed(0)
    config = MinAtarConfig.for_budget("course", game="breakout", reward=reward, forward_hidden=256)
    module = reward_builder(config, (4, 10, 10), 3)(torch.zeros(4, 10, 10), 1.0, device="cpu")
    heads = [module.ensemble] if reward == "disagreement" else [module.forward_model]
    heads += [module.inverse_model] if reward == "icm" else []
    layers = [m for head in heads for m in head.modules() if isinstance(m, torch.nn.Linear)]
    assert len(layers) >= 4
    for layer in layers:
        bound = (6 / sum(layer.weight.shape)) ** 0.5
        assert layer.weight.abs().max() <= bound
        assert layer.weight.var().item() == pytest.approx(bound**2 / 3, rel=0.1)
        assert torch.count_nonzero(layer.bias) == 0


def test_the_runs_made_before_the_init_was_a_setting_read_back_as_pytorchs():
    from minilib.experiments import settings
    from minilib.experiments.minatar import MinAtarConfig

    made = settings.plain(MinAtarConfig.for_budget("course", game="breakout"))
    del made["forward_init"]  # a manifest written before the field existed
    assert settings.rebuilt(MinAtarConfig, made).forward_init == "pytorch"
    assert not settings.same_settings(made, MinAtarConfig.for_budget("course", game="breakout"))
    with pytest.raises(ValueError, match="choose one of glorot, pytorch"):
        MinAtarConfig.for_budget("course", game="breakout", forward_init="xavier")
