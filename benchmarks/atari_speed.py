"""Speed of PPO on Atari, as ratios to the preprocessed ALE measured in the same process.

Prints random-action steps per second of the preprocessed ALE for the number of envs PPO uses: ale-py's
threaded vector env (`AtariVector`, what PPO steps: the ceiling) and gymnasium's wrappers in a synchronous
vector env; then PPO without an intrinsic reward and PPO with disagreement at the course sizes, and the
share of each update spent in the reward module. Run: .venv/bin/python benchmarks/atari_speed.py [Game]
"""

import sys
import time
from functools import partial

import numpy as np
import torch

from minilib import ppo
from minilib.envs.atari import AtariVector, make_atari
from minilib.experiments.atari import AtariConfig, AtariRun

N_UPDATES = 3


def random_steps_per_second(envs, n_actions: int, n_steps: int = 300) -> float:
    envs.reset(seed=0)
    actions = np.random.default_rng(0).integers(n_actions, size=(n_steps, envs.num_envs))
    start = time.perf_counter()
    for batch in actions:
        envs.step(batch)
    return n_steps * envs.num_envs / (time.perf_counter() - start)


def ppo_speed(game: str, reward: str | None) -> tuple[float, float]:
    run = AtariRun(AtariConfig.for_budget("course", game=game, reward=reward or "disagreement"))
    if reward is None:
        run.trainer.reward = None
    rows = [run.trainer.run_update() for _ in range(N_UPDATES)][1:]  # the first update warms up
    return float(np.mean([r["steps_per_second"] for r in rows])), float(np.mean([r["reward_module_share"] for r in rows]))


def main(game: str = "Breakout") -> None:
    n_envs = AtariConfig.for_budget("course", game=game).ppo_config().n_envs
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {game}, {n_envs} envs, sticky actions")
    threaded = AtariVector(game, n_envs, sticky=True)
    ceiling = random_steps_per_second(threaded, threaded.single_action_space.n)
    wrappers = ppo.make_vector_env(partial(make_atari, game, True), n_envs)
    gymnasium = random_steps_per_second(wrappers, wrappers.single_action_space.n)
    plain, _ = ppo_speed(game, None)
    with_disagreement, share = ppo_speed(game, "disagreement")
    print(f"ale-py threaded AtariVector (ceiling): {ceiling:8.0f} agent steps/s")
    print(f"ALE + gymnasium wrappers, sync:        {gymnasium:8.0f} agent steps/s  = {gymnasium / ceiling:.2f} of the ceiling")
    print(f"PPO, no intrinsic reward:              {plain:8.0f} agent steps/s  = {plain / ceiling:.3f} of the ceiling")
    print(f"PPO + disagreement:                    {with_disagreement:8.0f} agent steps/s  = {with_disagreement / ceiling:.3f} of the ceiling")
    print(f"share of each update in the reward module (disagreement): {share:.2f}")

if __name__ == "__main__":
    main(*sys.argv[1:2])
