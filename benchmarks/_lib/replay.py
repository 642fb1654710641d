"""A vector env that costs nothing to step, for the compute-only limit of PPO: what its networks and the Python
around them allow on a CPU, with the environment taken out."""

import gymnasium as gym
import numpy as np


class ReplayedObservations(gym.vector.VectorEnv):
    """A vector env that costs nothing to step: it replays observations recorded from a real one, no episode ends."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, envs: gym.vector.VectorEnv, n_recorded: int = 32):
        self.num_envs = envs.num_envs
        self.single_observation_space, self.single_action_space = envs.single_observation_space, envs.single_action_space
        self.observation_space, self.action_space = envs.observation_space, envs.action_space
        rng = np.random.default_rng(0)
        self.recorded = [envs.reset(seed=0)[0]] + [
            envs.step(rng.integers(self.single_action_space.n, size=self.num_envs))[0] for _ in range(n_recorded - 1)
        ]
        self.t = 0
        self.nothing = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed=None, options=None):
        return self.recorded[0], {}

    def step(self, actions):
        self.t += 1
        return self.recorded[self.t % len(self.recorded)], np.zeros(self.num_envs), self.nothing, self.nothing, {}
