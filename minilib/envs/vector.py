"""The vector env that every trainer of the project steps: synchronous, each finished episode reset in the same step."""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np


def make_vector_env(env_fn: Callable[[], gym.Env], n_envs: int) -> gym.vector.SyncVectorEnv:
    """`n_envs` copies of `env_fn()` that reset a finished episode in the same step (its last observation in
    info["final_obs"]), what `ppo.PPOTrainer` and the tabletop runs need.

    Pass a picklable `env_fn` (a module-level function or functools.partial) so that checkpoints work.
    """
    return gym.vector.SyncVectorEnv([env_fn] * n_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def step_values(info: dict, key: str, done: np.ndarray) -> np.ndarray | None:
    """What each env's step reported under `key` in a same-step vector env's `info`, [N]: a finished episode's from
    its "final_info" (the reset's info stands in its place); None where no env reported it."""
    final = info.get("final_info", {})
    if key not in info and key not in final:
        return None
    values = np.array(info[key]) if key in info else np.zeros(len(done), dtype=np.asarray(final[key]).dtype)
    if done.any() and key in final:
        values[done] = np.asarray(final[key])[done]
    return values
