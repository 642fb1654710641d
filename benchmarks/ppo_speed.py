"""Speed of intrinsic-reward PPO at the course sizes, on ALE Atari, the noisy-TV maze and MinAtar, side by side.

For each experiment it measures, in one run: the env ceiling (random actions in the vector env PPO steps),
the compute-only limit (the same PPO update with disagreement, its env replaced by one that replays recorded
observations at no cost: what the networks and the Python around them allow; itself measured, so as noisy as
the rest), and PPO + disagreement on the real env in each setting: "before", fp32 in NCHW layout with glibc's
allocator as it comes (the code before the allocator setting, channels_last and the input converted once; fused
Adam, the uint8 cast and the encoder's chunks it has); fp32 NCHW with the allocator reusing freed memory
(`memory.keep_freed_memory`, which PPOTrainer sets); fp32 channels_last (the default); and bf16 autocast (only
where the CPU has AVX512-BF16 or AMX). Each as agent steps per second, as shares of the ceiling and of the limit,
and as a ratio to "before".

The allocator belongs to the process, so each setting runs in a process of its own. The settings take turns,
one update each in a rotating order, for `rounds` rounds after a warm-up update, and each is reported as its
median over the rounds: a machine whose speed drifts by 20% within minutes (a shared host) slows every setting
alike, so the ratios between them hold where one timing each would not. Memory: one trainer per setting,
about 1 GB each on ALE, 5 GB in all (the maze and MinAtar far less): more than a 4 GB laptop has.
Run: .venv/bin/python benchmarks/ppo_speed.py [rounds] (writes benchmarks/results/ppo_speed.json)
"""

import multiprocessing
import sys
import time
from collections import defaultdict
from dataclasses import replace
from functools import partial
from typing import NamedTuple

import gymnasium as gym
import numpy as np
import torch
from _lib.record import write_results
from _lib.replay import ReplayedObservations

from minilib import ppo
from minilib.envs.atari import AtariVector
from minilib.envs.minatar import make_minatar
from minilib.envs.vector import make_vector_env
from minilib.experiments import noisy_tv
from minilib.experiments.atari import AtariConfig
from minilib.experiments.minatar import MinAtarConfig
from minilib.experiments.runs import reward_builder
from minilib.seeding import has_fast_bf16


def env_ceiling(envs: gym.vector.VectorEnv, n_steps: int = 200) -> float:
    envs.reset(seed=0)
    actions = np.random.default_rng(0).integers(envs.single_action_space.n, size=(n_steps, envs.num_envs))
    start = time.perf_counter()
    for batch in actions:
        envs.step(batch)
    return n_steps * envs.num_envs / (time.perf_counter() - start)


EXPERIMENTS = {
    "ALE Breakout": (
        lambda: AtariConfig.for_budget("course", game="Breakout"),
        lambda n: AtariVector("Breakout", n, sticky=True),
    ),
    "noisy-TV maze": (
        lambda: noisy_tv.NoisyTVConfig.for_budget("course"),
        lambda n: make_vector_env(partial(noisy_tv.make_maze, True, 200, None), n),
    ),
    "MinAtar Breakout": (
        lambda: MinAtarConfig.for_budget("course", game="breakout"),
        lambda n: make_vector_env(partial(make_minatar, "breakout", 0.25), n),
    ),
}


class Setting(NamedTuple):
    reuse_freed_memory: bool  # memory.keep_freed_memory, as PPOTrainer sets it; False: glibc's allocator as it comes
    replayed: bool  # replayed observations instead of the env: the compute-only limit
    ppo_settings: dict  # over the experiment's PPOConfig


LIMIT, BEFORE = "limit", "before: fp32 NCHW, glibc's allocator"
SETTINGS = {
    LIMIT: Setting(True, True, {}),
    BEFORE: Setting(False, False, dict(channels_last=False)),
    "fp32 NCHW": Setting(True, False, dict(channels_last=False)),
    "fp32 channels_last": Setting(True, False, dict(channels_last=True)),
    "bf16 autocast": Setting(True, False, dict(channels_last=True, bf16=True)),
}


def build_trainer(config, envs, **ppo_settings) -> ppo.PPOTrainer:
    """PPO + disagreement of the experiment's `config` on `envs`, with `ppo_settings` over its PPO config, warmed up
    by one update."""
    ppo_config = replace(config.ppo_config(), **ppo_settings)
    rewards = reward_builder(config, envs.single_observation_space.shape, envs.single_action_space.n)
    trainer = ppo.PPOTrainer(envs, ppo_config, rewards)
    trainer.run_update()
    return trainer


def setting_worker(experiment: str, label: str, connection) -> None:
    """A process of its own for one setting: builds its trainer, then times one update each time it is asked."""
    setting = SETTINGS[label]
    if not setting.reuse_freed_memory:
        ppo.keep_freed_memory = lambda: False  # glibc's allocator as it comes, for this process only
    make_config, make_envs = EXPERIMENTS[experiment]
    config = make_config()
    envs = make_envs(config.ppo_config().n_envs)
    trainer = build_trainer(config, ReplayedObservations(envs) if setting.replayed else envs, **setting.ppo_settings)
    connection.send("ready")
    while connection.recv() == "update":
        start = time.perf_counter()
        trainer.run_update()
        connection.send(trainer.config.batch_size / (time.perf_counter() - start))


def main(rounds: int = 5) -> None:
    labels = [label for label in SETTINGS if label != "bf16 autocast" or has_fast_bf16()]
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"CPU capability {torch.backends.cpu.get_cpu_capability()}; "
        f"PPO + disagreement at the course sizes, the median of {rounds} rounds, one update of each setting a round"
    )
    spawn = multiprocessing.get_context("spawn")
    results = {}
    for name, (make_config, make_envs) in EXPERIMENTS.items():
        n_envs = make_config().ppo_config().n_envs
        ceiling_envs = make_envs(n_envs)
        workers = {}
        for label in labels:  # built one at a time, so that no build competes with another for the cores
            ours, theirs = spawn.Pipe()
            process = spawn.Process(target=setting_worker, args=(name, label, theirs), daemon=True)
            process.start()
            theirs.close()  # the worker's end: closed here, so that a worker that dies ends recv() with EOFError
            if ours.recv() != "ready":
                raise RuntimeError(f"the {label!r} worker of {name} did not start")
            workers[label] = (process, ours)
        speeds = defaultdict(list)
        order = list(labels)
        for _ in range(rounds):
            speeds["ceiling"].append(env_ceiling(ceiling_envs))
            for label in order:
                workers[label][1].send("update")
                speeds[label].append(workers[label][1].recv())
            order = order[1:] + order[:1]  # each setting takes each place in a round in turn
        for process, connection in workers.values():
            connection.send("stop")
            process.join()
        median = {label: float(np.median(values)) for label, values in speeds.items()}
        ceiling, limit, before = median["ceiling"], median[LIMIT], median[BEFORE]
        print(
            f"\n{name}: {n_envs} envs; env ceiling {ceiling:,.0f} agent steps/s; "
            f"compute-only limit (fp32 channels_last) {limit:,.0f}"
        )
        results[name] = {"n_envs": n_envs, "env_ceiling": ceiling, "compute_only_limit": limit, "settings": {}}
        for label in (label for label in labels if label != LIMIT):
            speed = median[label]
            spread = f"{min(speeds[label]):,.0f}-{max(speeds[label]):,.0f}"
            print(
                f"  {label:37s} {speed:7,.0f} agent steps/s (rounds {spread:>13s}) = {speed / ceiling:.3f} of the ceiling, "
                f"{speed / limit:.2f} of the limit, {speed / before:.2f}x before"
            )
            results[name]["settings"][label] = {
                "median": speed,
                "min": min(speeds[label]),
                "max": max(speeds[label]),
                "of_ceiling": speed / ceiling,
                "of_limit": speed / limit,
                "x_before": speed / before,
            }
    write_results(
        __file__,
        results,
        {
            "unit": "agent steps/s, the median over the rounds (min, max: the rounds' spread)",
            "rounds": rounds,
            "budget": "course",
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "fast_bf16": has_fast_bf16(),
            "compared_settings": {label: SETTINGS[label]._asdict() for label in labels},
        },
    )


if __name__ == "__main__":
    main(*map(int, sys.argv[1:2]))
