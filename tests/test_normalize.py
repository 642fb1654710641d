import gymnasium as gym
import numpy as np
import pytest

from minilib import ppo
from minilib.envs.vector import make_vector_env
from minilib.normalize import IntrinsicRewardScaler, RewardForwardFilter, RunningMeanStd, observation_mean_std


def test_running_mean_std_matches_the_whole_data_seen_at_once(rng):
    stats = RunningMeanStd((3,), epsilon=0.0)
    batches = [rng.normal(loc=2.0, scale=3.0, size=(n, 3)) for n in (5, 50, 1, 200)]
    for batch in batches:
        stats.update(batch)
    everything = np.concatenate(batches)
    assert np.allclose(stats.mean, everything.mean(0)) and np.allclose(stats.var, everything.var(0))


def test_running_mean_std_rejects_wrong_shapes_and_nan():
    stats = RunningMeanStd((3,))
    with pytest.raises(ValueError, match=r"\[N, \*\(3,\)\]"):
        stats.update(np.zeros((4, 2)))
    with pytest.raises(FloatingPointError, match="NaN"):
        stats.update(np.full((2, 3), np.nan))


def test_forward_filter_runs_forward_in_time_and_persists():
    forward = RewardForwardFilter(gamma=0.5)
    assert np.allclose(forward.update([1.0, 0.0]), [1.0, 0.0])
    assert np.allclose(forward.update([0.0, 2.0]), [0.5, 2.0])
    assert np.allclose(forward.update([0.0, 0.0]), [0.25, 1.0])


def test_scaler_filters_along_the_time_axis_and_divides_without_centring():
    gamma = 0.9
    rewards = np.array([[1.0, 0.0, 3.0], [0.0, 0.0, 1.0], [2.0, 5.0, 0.0], [0.0, 1.0, 1.0]])  # [T=4, n_envs=3]
    scaler = IntrinsicRewardScaler(gamma)
    scaled = scaler(rewards)
    returns, expected = np.zeros(3), []
    for step in rewards:  # by hand: one update per time step, per env
        returns = returns * gamma + step
        expected.append(returns.copy())
    std = np.concatenate(expected).std()
    assert np.allclose(scaled, rewards / std, rtol=1e-3)
    assert np.all(scaled[rewards == 0] == 0)  # no mean is subtracted
    filtered_over_envs = IntrinsicRewardScaler(gamma)(rewards.T.copy()).T  # the wrong axis gives another scale
    assert not np.allclose(filtered_over_envs, scaled)


def test_scaler_demands_time_major_rollouts():
    with pytest.raises(ValueError, match=r"\[T, n_envs\]"):
        IntrinsicRewardScaler()(np.zeros(5))


def test_observation_std_is_the_mean_of_per_pixel_stds_as_the_reference_computes_it():
    # two pixels: one alternates 0, 2 (std 1), the other 100, 104 (std 2); the reference's std is their mean, 1.5,
    # where one std over all pixels and samples, std({0, 2, 100, 104}), would be about 51
    frames = np.array([[[0, 100]], [[2, 104]], [[0, 100]], [[2, 104]]], dtype=np.uint8)  # [N=4, 1, 2]
    mean, std = observation_mean_std(frames)
    assert np.allclose(mean, [[1.0, 102.0]]) and std == pytest.approx(1.5)
    assert frames.std() > 30 * std
    with pytest.raises(ValueError, match="N >= 2"):
        observation_mean_std(frames[:1])


class _AlternatingFrames(gym.Env):
    observation_space = gym.spaces.Box(0, 255, (1, 2), np.uint8)
    action_space = gym.spaces.Discrete(2)
    frames = np.array([[[0, 100]], [[2, 104]]], dtype=np.uint8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.frames[0], {}

    def step(self, action):
        self.t += 1
        return self.frames[self.t % 2], 0.0, False, False, {}


def test_the_ppo_trainer_standardises_by_the_references_statistics_of_a_random_agent():
    envs = make_vector_env(_AlternatingFrames, 2)
    mean, std = ppo.observation_stats(envs, n_steps=6, seed=0)  # 4 observations per env: 0, 1, 0, 1
    assert np.allclose(mean, [[1.0, 102.0]]) and std == pytest.approx(1.5)
