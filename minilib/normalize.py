"""Running statistics: observation normalisation and the intrinsic-reward scaling of the reference code.

The reference standardises observations by a random agent's per-pixel mean and one scalar std, the mean of
the per-pixel stds; it divides intrinsic rewards by the running std of a discounted return that a per-env
forward filter accumulates forward in time and keeps across updates; no mean is subtracted.
"""

from __future__ import annotations

import numpy as np


def observation_mean_std(observations: np.ndarray) -> tuple[np.ndarray, float]:
    """The reference's observation statistics of `observations` [N, ...]: the per-pixel mean [...] and one scalar
    std, the mean over pixels of each pixel's std over the N samples (`np.std(obs, 0).mean()` in
    large-scale-curiosity's `random_agent_ob_mean_std`).

    One std over all pixels and samples instead would count the fixed differences between pixels (a wall
    against the floor) as variation: 4-12x larger on Atari and in the maze, which shrinks every standardised
    input, and the random features' informative part with it, by as much.
    """
    observations = np.asarray(observations, dtype=np.float32)
    if observations.ndim < 2 or len(observations) < 2:
        raise ValueError(f"observations must be [N, ...] with N >= 2 samples, got shape {observations.shape}")
    return observations.mean(axis=0), float(observations.std(axis=0).mean())


class RunningMeanStd:
    """Mean and (population) variance of everything seen so far, merged batch by batch (Chan et al.)."""

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4):
        self.mean = np.zeros(shape, dtype=np.float64)
        self.var = np.ones(shape, dtype=np.float64)
        self.count = epsilon

    def update(self, batch: np.ndarray) -> None:
        """Merge a batch whose first axis indexes samples."""
        batch = np.asarray(batch, dtype=np.float64)
        if batch.shape[1:] != self.mean.shape:
            raise ValueError(f"batch must be [N, *{self.mean.shape}], got {batch.shape}")
        if not np.all(np.isfinite(batch)):
            raise FloatingPointError("RunningMeanStd.update got a NaN or infinite value")
        n = batch.shape[0]
        if n == 0:
            return
        batch_mean, batch_var = batch.mean(axis=0), batch.var(axis=0)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var)


class RewardForwardFilter:
    """Per-env discounted sum R <- gamma * R + r, run forward in time and kept across rollouts."""

    def __init__(self, gamma: float):
        self.gamma = gamma
        self.returns: np.ndarray | None = None

    def update(self, rewards_now: np.ndarray) -> np.ndarray:
        """Take one time step's rewards [n_envs]; return the filtered returns [n_envs]."""
        rewards_now = np.asarray(rewards_now, dtype=np.float64)
        self.returns = rewards_now.copy() if self.returns is None else self.returns * self.gamma + rewards_now
        return self.returns.copy()


class IntrinsicRewardScaler:
    """Divide a rollout's intrinsic rewards [T, n_envs] (time first) by the running std of their forward-filtered returns."""

    def __init__(self, gamma: float = 0.99):
        self.filter = RewardForwardFilter(gamma)
        self.returns_stats = RunningMeanStd(())

    def __call__(self, rewards_time_major: np.ndarray) -> np.ndarray:
        rewards_time_major = np.asarray(rewards_time_major, dtype=np.float64)
        if rewards_time_major.ndim != 2:
            raise ValueError(f"intrinsic rewards must be [T, n_envs] (time first), got shape {rewards_time_major.shape}")
        filtered = np.stack([self.filter.update(step) for step in rewards_time_major])
        self.returns_stats.update(filtered.reshape(-1))
        return rewards_time_major / self.scale

    @property
    def scale(self) -> float:
        """What the rewards are divided by: the running std of the forward-filtered returns."""
        return float(np.sqrt(self.returns_stats.var + 1e-8))


class RolloutStdScaler:
    """Divide a rollout's intrinsic rewards by their own std over the rollout: a scale that forgets the past, so a
    reward that shrinks as its models converge keeps the same spread, update after update (a tuning alternative to
    the reference's running std, notebook 09's H2)."""

    def __call__(self, rewards_time_major: np.ndarray) -> np.ndarray:
        rewards_time_major = np.asarray(rewards_time_major, dtype=np.float64)
        return rewards_time_major / np.sqrt(rewards_time_major.var() + 1e-8)


class Unscaled:
    """The intrinsic rewards as the reward module gives them (PPO's advantage is still normalised over the batch)."""

    def __call__(self, rewards_time_major: np.ndarray) -> np.ndarray:
        return np.asarray(rewards_time_major, dtype=np.float64)


# how PPO scales the intrinsic reward before its GAE: the reference's running std of the forward-filtered return, the
# rollout's own std, or not at all
REWARD_NORMS = ("running_std", "rollout_std", "none")


def reward_scaler(norm: str, gamma: float):
    """The intrinsic-reward scaler called `norm` (one of REWARD_NORMS), a callable on rewards [T, n_envs]."""
    scalers = {"running_std": lambda: IntrinsicRewardScaler(gamma), "rollout_std": RolloutStdScaler, "none": Unscaled}
    if norm not in scalers:
        raise ValueError(f"unknown reward normalisation {norm!r}: choose one of {', '.join(REWARD_NORMS)}")
    return scalers[norm]()
