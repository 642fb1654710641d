"""The vector env that every trainer of the project steps: synchronous, each finished episode reset in the same step."""

from __future__ import annotations

from typing import Callable

import gymnasium as gym


def make_vector_env(env_fn: Callable[[], gym.Env], n_envs: int) -> gym.vector.SyncVectorEnv:
    """`n_envs` copies of `env_fn()` that reset a finished episode in the same step (its last observation in
    info["final_obs"]), what `ppo.PPOTrainer` and the tabletop runs need.

    Pass a picklable `env_fn` (a module-level function or functools.partial) so that checkpoints work.
    """
    return gym.vector.SyncVectorEnv([env_fn] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
