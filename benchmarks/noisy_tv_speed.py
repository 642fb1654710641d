"""Speed of the noisy-TV experiment, as ratios to the maze's own speed measured in the same run.

Prints: raw maze steps per second (one env, and the vector env PPO uses: the ceiling), PPO steps per
second without an intrinsic reward and with disagreement at the course sizes, and the share of each
update spent in the reward module. Run: .venv/bin/python benchmarks/noisy_tv_speed.py
"""

import time
from functools import partial

import numpy as np
import torch

from minilib import ppo
from minilib.envs import NoisyTVMaze
from minilib.experiments import noisy_tv

N_UPDATES = 6


def raw_steps_per_second(n_steps: int = 50_000) -> float:
    maze, actions = NoisyTVMaze(), np.random.default_rng(0).integers(5, size=n_steps)
    maze.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = maze.step(int(action))
        if terminated or truncated:
            maze.reset()
    return n_steps / (time.perf_counter() - start)


def vector_steps_per_second(n_envs: int, n_steps: int = 2_000) -> float:
    envs = ppo.make_vector_env(partial(noisy_tv.make_maze, True, 200, None), n_envs)
    envs.reset(seed=0)
    actions = np.random.default_rng(0).integers(5, size=(n_steps, n_envs))
    start = time.perf_counter()
    for batch in actions:
        envs.step(batch)
    return n_steps * n_envs / (time.perf_counter() - start)


def ppo_speed(reward: str | None) -> tuple[float, float]:
    """Steps per second and reward-module share of PPO at the course sizes (first update, the warm-up, left out)."""
    config = noisy_tv.NoisyTVConfig.for_budget("course", reward=reward or "disagreement")
    agent = noisy_tv.NoisyTVRun(config)
    if reward is None:
        agent.trainer.reward = None  # extrinsic reward only: the PPO ceiling without a reward module
    rows = [agent.trainer.run_update() for _ in range(N_UPDATES)][1:]
    return float(np.mean([r["steps_per_second"] for r in rows])), float(np.mean([r["reward_module_share"] for r in rows]))


def main() -> None:
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    raw = raw_steps_per_second()
    n_envs = noisy_tv.NoisyTVConfig.for_budget("course").ppo_config().n_envs
    ceiling = vector_steps_per_second(n_envs)
    plain, _ = ppo_speed(None)
    with_disagreement, share = ppo_speed("disagreement")
    print(f"maze, one env:                 {raw:10.0f} steps/s")
    print(f"maze, vector of {n_envs} (ceiling): {ceiling:10.0f} steps/s")
    print(f"PPO, no intrinsic reward:      {plain:10.0f} steps/s  = {plain / ceiling:.3f} of the ceiling")
    print(f"PPO + disagreement:            {with_disagreement:10.0f} steps/s  = {with_disagreement / ceiling:.3f} of the ceiling")
    print(f"share of each update in the reward module (disagreement): {share:.2f}")


if __name__ == "__main__":
    main()
