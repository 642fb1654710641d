import dataclasses
import pickle
from functools import partial

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from minilib import differentiable, ppo, rewards
from minilib.envs.vector import make_vector_env


def test_defaults_are_the_reference_codes():
    c = ppo.PPOConfig()
    assert (c.n_envs, c.n_steps, c.epochs, c.n_minibatches) == (128, 128, 3, 8)
    assert (c.lr, c.gamma, c.gae_lambda, c.clip, c.ent_coef, c.vf_coef) == (1e-4, 0.99, 0.95, 0.1, 0.001, 0.5)
    assert (c.ext_coef, c.int_coef, c.total_steps) == (0.0, 1.0, 100_000_000)
    assert ppo.PPOConfig.for_budget("paper") == c


def test_budgets_scale_the_rollout_and_keep_overrides():
    quick = ppo.PPOConfig.for_budget("quick", total_steps=4096, ext_coef=1.0)
    assert quick.batch_size < ppo.PPOConfig.for_budget("course").batch_size < ppo.PPOConfig().batch_size
    assert quick.ext_coef == 1.0 and quick.n_updates == 4096 // quick.batch_size


def test_bad_configs_say_what_is_wrong():
    with pytest.raises(ValueError, match="must divide into n_minibatches"):
        ppo.PPOConfig(n_envs=3, n_steps=5, n_minibatches=4)
    with pytest.raises(ValueError, match="less than one rollout"):
        ppo.PPOConfig(total_steps=10)


def test_gae_on_a_hand_computed_rollout():
    rewards_ = np.array([[1.0], [0.0], [2.0]])
    values = np.array([[0.5], [0.2], [0.1]])
    last = np.array([0.4])
    gamma, lam = 0.9, 0.5
    ends = np.array([[False], [True], [False]])
    adv, ret = ppo.gae(rewards_, values, last, ends, gamma, lam)
    d2 = 2.0 + gamma * 0.4 - 0.1
    d1 = 0.0 - 0.2  # the episode ended after step 1: no bootstrap
    d0 = 1.0 + gamma * 0.2 - 0.5
    expected = np.array([[d0 + gamma * lam * d1], [d1], [d2]])
    assert np.allclose(adv, expected) and np.allclose(ret, expected + values)
    non_episodic, _ = ppo.gae(rewards_, values, last, np.zeros_like(ends), gamma, lam)
    assert non_episodic[1, 0] == pytest.approx(0.0 + gamma * 0.1 - 0.2 + gamma * lam * d2)


def _cartpole(n_envs):
    return make_vector_env(partial(gym.make, "CartPole-v1"), n_envs)


def _random_return(n_episodes=40, seed=0):
    env, rng, total = gym.make("CartPole-v1"), np.random.default_rng(seed), []
    for episode in range(n_episodes):
        env.reset(seed=seed + episode)
        done, ret = False, 0.0
        while not done:
            _, r, term, trunc, _ = env.step(int(rng.integers(2)))
            ret, done = ret + r, term or trunc
        total.append(ret)
    return float(np.mean(total))


def test_it_learns_ppo_beats_a_random_policy_on_cartpole():
    config = ppo.PPOConfig.for_budget(
        "quick",
        total_steps=61_440,
        n_envs=8,
        n_steps=128,
        n_minibatches=4,
        epochs=4,
        lr=1e-3,
        clip=0.2,
        ent_coef=0.01,
        ext_coef=1.0,
        int_coef=0.0,
        seed=1,
    )
    history = ppo.PPOTrainer(_cartpole(config.n_envs), config).train(progress=False)
    learned = np.nanmean([row["extrinsic_return"] for row in history[-5:]])
    random_policy = _random_return()
    assert learned > 3 * random_policy, (learned, random_policy)
    assert {
        "steps",
        "extrinsic_return",
        "intrinsic_reward",
        "policy_loss",
        "value_loss",
        "entropy",
        "steps_per_second",
    } <= history[-1].keys()


def _disagreement_builder(obs_mean, obs_std, device):
    return rewards.make(
        "disagreement", encoder=nn.Identity(), feat_dim=4, n_actions=2, hidden=16, n_blocks=1, lr=1e-3, device=device
    )


def test_the_reward_module_is_trained_on_every_rollout_and_scores_it():
    config = ppo.PPOConfig.for_budget("quick", total_steps=1024, n_envs=4, n_steps=64, n_minibatches=4)
    trainer = ppo.PPOTrainer(_cartpole(4), config, _disagreement_builder)  # CartPole states are features already
    before = [p.clone() for p in trainer.reward.parameters()]
    row = trainer.run_update()
    assert any(not torch.equal(a, b) for a, b in zip(before, trainer.reward.parameters()))
    assert row["intrinsic_reward"] > 0 and "forward_loss" in row and 0 < row["reward_module_share"] < 1


def test_a_trainer_saved_while_its_reward_module_and_scaler_were_its_own_attributes_goes_on_as_it_would_have():
    config = ppo.PPOConfig.for_budget("quick", total_steps=1024, n_envs=4, n_steps=64, n_minibatches=4)
    trainer = ppo.PPOTrainer(_cartpole(4), config, _disagreement_builder)
    trainer.run_update()
    state = dict(trainer.__dict__)
    learner = state.pop("intrinsic")
    earlier = pickle.loads(pickle.dumps(state | {"reward": learner.module, "scaler": learner.scaler}))  # that layout
    loaded, same = object.__new__(ppo.PPOTrainer), pickle.loads(pickle.dumps(trainer))
    loaded.__setstate__(earlier)
    with torch.random.fork_rng():
        np_state = np.random.get_state()
        expected = same.run_update()
        np.random.set_state(np_state)
    timings = {"steps_per_second": 0, "reward_module_share": 0}
    np.testing.assert_equal(loaded.run_update() | timings, expected | timings)  # NaN where NaN


class CountingIdentity(nn.Module):
    def __init__(self):
        super().__init__()
        self.calls, self.rows = 0, 0

    def forward(self, x):
        self.calls += 1
        self.rows += len(x)
        return x.float()


@pytest.mark.parametrize("name, encodes_once", [("disagreement", True), ("prediction_error", True), ("icm", False)])
def test_fixed_features_are_encoded_once_per_rollout_not_once_per_minibatch(name, encodes_once):
    config = ppo.PPOConfig.for_budget("quick", total_steps=256, n_envs=4, n_steps=64, n_minibatches=4)
    encoder = CountingIdentity()
    build = lambda m, s, device: rewards.make(name, encoder=encoder, feat_dim=4, n_actions=2, hidden=16, n_blocks=1, lr=1e-3)
    trainer = ppo.PPOTrainer(_cartpole(4), config, build)
    trainer.run_update()
    minibatch_steps = config.epochs * config.n_minibatches
    assert (encoder.calls == 2) if encodes_once else (encoder.calls == 2 + 2 * minibatch_steps)


def test_rollout_features_encode_each_observation_once_and_equal_encoding_every_next_observation():
    config = ppo.PPOConfig.for_budget("quick", total_steps=512, n_envs=4, n_steps=128, n_minibatches=4)
    encoder = CountingIdentity()
    build = lambda m, s, device: rewards.make(
        "disagreement", encoder=encoder, feat_dim=4, n_actions=2, hidden=16, n_blocks=1, lr=1e-3
    )
    trainer = ppo.PPOTrainer(_cartpole(4), config, build)
    rollout = trainer.collect()
    assert rollout.done.any(), "the rollout must hold episode ends for the test to mean anything"
    feats = rewards.rollout_features(trainer.reward, rollout.obs, rollout.next_obs, rollout.done)
    T, N = rollout.action.shape
    assert encoder.rows == T * N + N + rollout.done[:-1].sum()
    torch.testing.assert_close(feats.next_obs, torch.as_tensor(rollout.next_obs.reshape(T * N, -1)))
    torch.testing.assert_close(feats.obs, torch.as_tensor(rollout.obs.reshape(T * N, -1)))


class NaNRewardEnv(gym.Env):
    observation_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), float("nan"), False, False, {}


def test_a_nan_in_training_stops_the_run_and_names_the_quantity_and_update():
    config = ppo.PPOConfig.for_budget(
        "quick", total_steps=256, n_envs=2, n_steps=64, n_minibatches=2, ext_coef=1.0, clip_ext_reward=False
    )
    trainer = ppo.PPOTrainer(make_vector_env(NaNRewardEnv, 2), config)
    with pytest.raises(FloatingPointError, match="PPO update 1: the extrinsic reward from the environment holds NaN"):
        trainer.run_update()


@pytest.mark.parametrize("head, name", [("value_ext", "extrinsic value"), ("value_int", "intrinsic value")])
def test_a_nan_value_head_names_the_value(head, name):
    config = ppo.PPOConfig.for_budget("quick", total_steps=256, n_envs=2, n_steps=64, n_minibatches=2, ext_coef=1.0)
    trainer = ppo.PPOTrainer(_cartpole(2), config)
    with torch.no_grad():
        getattr(trainer.agent, head).bias.fill_(float("nan"))
    with pytest.raises(FloatingPointError, match=f"PPO update 1: the {name} holds NaN"):
        trainer.run_update()


class ScoreChanged(gym.Wrapper):
    """The same game with another score: the reward times -3, plus noise of its own (the dynamics untouched)."""

    def __init__(self, env):
        super().__init__(env)
        self.noise = np.random.default_rng(0)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, -3.0 * reward + float(self.noise.normal()), terminated, truncated, info


def _agent_after_one_update(ext_coef, change_score):
    make = (lambda: ScoreChanged(gym.make("CartPole-v1"))) if change_score else partial(gym.make, "CartPole-v1")
    config = ppo.PPOConfig.for_budget(
        "quick", total_steps=512, n_envs=4, n_steps=128, n_minibatches=4, ext_coef=ext_coef, seed=3
    )
    trainer = ppo.PPOTrainer(make_vector_env(make, 4), config, _disagreement_builder)
    trainer.run_update()
    return trainer.agent


@pytest.mark.parametrize("ext_coef", [0.0, 0.5])
def test_with_intrinsic_reward_alone_the_score_reaches_no_parameter_of_the_agent(ext_coef):
    # the same seed, the same dynamics, two different scores: with ext_coef 0 every parameter ends equal, as if
    # the agent had never been shown a score; with ext_coef > 0 the score counts, through V_ext and the advantage
    agents = [_agent_after_one_update(ext_coef, change_score) for change_score in (False, True)]
    same = [torch.equal(a, b) for a, b in zip(*(agent.state_dict().values() for agent in agents))]
    if ext_coef == 0:
        assert agents[0].value_ext is None and all(same)
    else:
        assert agents[0].value_ext is not None and not all(same)


def test_the_trainer_demands_same_step_autoreset_and_matching_env_count():
    next_step = gym.vector.SyncVectorEnv([partial(gym.make, "CartPole-v1")] * 2)
    config = ppo.PPOConfig.for_budget("quick", total_steps=256, n_envs=2, n_steps=64, n_minibatches=2)
    with pytest.raises(ValueError, match="SAME_STEP"):
        ppo.PPOTrainer(next_step, config)
    with pytest.raises(ValueError, match="has 3 envs but config.n_envs = 2"):
        ppo.PPOTrainer(_cartpole(3), config)


def _differentiable_trainer(coef):
    config = ppo.PPOConfig.for_budget(
        "quick", total_steps=256, n_envs=4, n_steps=64, n_minibatches=4, differentiable_coef=coef
    )
    return ppo.PPOTrainer(_cartpole(4), config, _disagreement_builder)


def _minibatch_losses(trainer, size=64):
    # the losses of one minibatch of a fresh rollout, as run_update computes them
    rollout = trainer.collect()
    raw_int, feats = trainer.intrinsic_rewards(rollout)
    B = trainer.config.batch_size
    targets = ppo.Targets(np.random.default_rng(0).normal(size=B).astype(np.float32), np.zeros(B, np.float32), None)
    return trainer.losses(rollout.flattened(), targets, np.arange(size), feats)


def test_the_differentiable_disagreement_term_sends_a_gradient_to_the_policy_and_none_to_the_ensemble():
    trainer = _differentiable_trainer(1.0)
    row = trainer.run_update()
    assert row["differentiable_disagreement"] > 0
    losses = _minibatch_losses(trainer)
    trainer.agent.zero_grad()
    trainer.reward.ensemble.zero_grad(set_to_none=True)
    losses["differentiable_term"].backward()
    assert trainer.agent.logits.weight.grad.abs().max() > 0
    assert all(p.grad is None for p in trainer.reward.ensemble.parameters())


@pytest.mark.parametrize("coef", [1.0, 0.1])
def test_the_differentiable_term_weighs_on_the_policy_as_much_as_its_coefficient_says(coef):
    # the raw disagreement's gradient norm is whatever the ensemble's scale makes it; at coefficient 1 the term's
    # gradient norm on the agent's parameters is of the order of the surrogate's, at 0.1 ten times less
    trainer = _differentiable_trainer(coef)
    row = trainer.run_update()
    losses = _minibatch_losses(trainer)
    params = list(trainer.agent.parameters())
    raw = differentiable.gradient_ratio(losses["differentiable_disagreement"], losses["policy_loss"], params)
    weighted = differentiable.gradient_ratio(coef * losses["differentiable_term"], losses["policy_loss"], params)
    assert 0.2 * coef < weighted < 5 * coef and abs(np.log(weighted / coef)) < abs(np.log(raw / coef)), (raw, weighted)
    assert 0.2 * coef < row["differentiable_grad_ratio"] < 5 * coef  # logged in every row


def test_the_differentiable_term_refuses_a_reward_that_needs_the_next_state():
    config = ppo.PPOConfig.for_budget("quick", total_steps=256, n_envs=4, n_steps=64, differentiable_coef=1.0)
    build = lambda m, s, device: rewards.make(
        "prediction_error", encoder=nn.Identity(), feat_dim=4, n_actions=2, hidden=16, n_blocks=1, lr=1e-3
    )
    with pytest.raises(
        ValueError, match="differentiable_coef needs a reward differentiable in the action alone .disagreement."
    ):
        ppo.PPOTrainer(_cartpole(4), config, build)


def test_a_run_is_rounded_up_to_whole_rollouts_never_shorter_than_asked():
    config = ppo.PPOConfig.for_budget("quick", n_envs=4, n_steps=64)
    assert dataclasses.replace(config, total_steps=256).n_updates == 1
    assert dataclasses.replace(config, total_steps=257).n_updates == 2


@pytest.mark.parametrize("experiment", ["atari", "minatar", "noisy_tv"])
def test_every_network_of_an_experiments_trainer_lives_on_the_trainers_device(monkeypatch, experiment):
    # no GPU here: the "meta" device stands in for one, so a module left on the CPU (the reward module was, once) shows
    from minilib.experiments import atari, minatar, noisy_tv

    monkeypatch.setattr(ppo, "pick_device", lambda name: torch.device("meta"))
    make = {
        "atari": lambda: atari.AtariRun(atari.AtariConfig.for_budget("quick", reward="disagreement")),
        "minatar": lambda: minatar.MinAtarRun(minatar.MinAtarConfig.for_budget("quick", reward="icm")),
        "noisy_tv": lambda: noisy_tv.NoisyTVRun(noisy_tv.NoisyTVConfig.for_budget("quick", reward="dropout_disagreement")),
    }
    trainer = make[experiment]().trainer
    modules = (trainer.agent, trainer.reward)
    assert {t.device.type for m in modules for t in (*m.parameters(), *m.buffers())} == {"meta"}
    assert trainer.reward.device == trainer.device


@pytest.mark.parametrize(
    "reward, coef", [("disagreement", 0.0), ("disagreement", 1.0), ("icm", 0.0), ("prediction_error", 0.0)]
)
def test_under_bf16_features_and_rewards_stay_fp32_and_every_network_still_takes_its_steps(reward, coef):
    # autocast runs on any CPU (slowly without bf16 hardware): one MinAtar update of each path bf16 touches, the
    # fixed features, ICM's learned ones and the differentiable term
    from minilib.experiments import minatar

    config = minatar.MinAtarConfig.for_budget(
        "quick", reward=reward, differentiable_coef=coef, total_steps=512, ppo=dict(bf16=True)
    )
    trainer = minatar.MinAtarRun(config).trainer
    r_int, features = trainer.intrinsic_rewards(trainer.collect())
    assert r_int.dtype == np.float32 and np.isfinite(r_int).all() and (r_int > 0).any()
    assert {f.dtype for f in features} == {torch.float32}
    trained = [p for module in (trainer.agent, trainer.reward) for p in module.parameters() if p.requires_grad]
    before = [p.detach().clone() for p in trained]
    row = trainer.run_update()
    assert all(np.isfinite(row[name]) for name in ("policy_loss", "value_loss", "forward_loss", "intrinsic_reward"))
    assert all(p.dtype == torch.float32 and not torch.equal(p, old) for p, old in zip(trained, before))


def test_a_trainer_built_or_loaded_from_a_checkpoint_sets_the_allocator_to_reuse_freed_memory(monkeypatch):
    calls = []
    monkeypatch.setattr(ppo, "keep_freed_memory", lambda: calls.append(1) or True)
    config = ppo.PPOConfig(n_envs=2, n_steps=8, n_minibatches=2, total_steps=16, hidden=8, obs_norm_steps=8)
    trainer = ppo.PPOTrainer(_cartpole(2), config)
    assert len(calls) == 1
    pickle.loads(pickle.dumps(trainer))  # what the command line's checkpoints do (torch.save / torch.load)
    assert len(calls) == 2


@pytest.mark.parametrize("target", ["final", "reset"])
def test_where_an_episode_ends_the_reward_is_given_its_final_observation_or_as_the_authors_the_reset(target):
    from minilib.envs.minatar import make_minatar

    envs = make_vector_env(partial(make_minatar, "breakout", 0.25, episode_cap=5), 3)
    config = ppo.PPOConfig.for_budget(
        "quick", n_envs=3, n_steps=20, n_minibatches=2, total_steps=60, episode_end_target=target
    )
    rollout = ppo.PPOTrainer(envs, config).collect()
    ends = rollout.done[:-1]
    assert ends.sum() >= 6
    next_is_reset = (rollout.next_obs[:-1] == rollout.obs[1:]).all(axis=(2, 3, 4))  # s' is the next step's s
    assert next_is_reset[ends].all() if target == "reset" else not next_is_reset[ends].all()
    assert next_is_reset[~ends].all()  # within an episode s' is always the next s
    with pytest.raises(ValueError, match="choose one of final, reset"):
        ppo.PPOConfig(episode_end_target="next")
