"""How much of a PPO rollout's ALE stepping could hide behind the policy's forward passes: the decisive measurement
before a double-buffered rollout is built (`cleanrl_side_by_side.py` finds plain PPO short of 0.8 of its compute-only
limit, by about the stepping's time).

A rollout of 128 steps in 8 ALE Breakout envs (CleanRL's sizes, sticky off), four ways, with minilib's PPO agent at
the side by side's sizes (`cleanrl_side_by_side.minilib_config`) choosing the actions:
- stepping alone: the 8 envs stepped with random actions, no forward pass;
- forward alone: the agent's `act` on the 8 observations, no stepping;
- in turn, as `PPOTrainer.collect` steps today: act on all 8, then step all 8;
- double-buffered: two vector envs of 4, each stepped by ale-py's threads after `send` while the agent acts on the
  other half's observations, then `recv`: the same actions from the same observations per env, in another order.
Hypothesis: the stepping runs on ale-py's threads while the agent's forward pass runs in torch's, so the
double-buffered rollout hides part of the stepping. Prediction: it takes at least 0.4 of the stepping's time less than
the rollout in turn (what plain PPO needs to reach 0.8 of the limit). Refuted if it saves less: the two compete for
the same two cores, and a double-buffered rollout would not reach the goal. The ways take turns, one measurement each
a round, and the median over rounds is reported.

Run: .venv/bin/python benchmarks/rollout_overlap.py [rounds] (writes benchmarks/results/rollout_overlap.json)
"""

import sys
import time
from dataclasses import replace

import numpy as np
from _lib.record import write_results
from cleanrl_side_by_side import minilib_config

STEPS, ENVS = 128, 8


def measure(rounds: int) -> dict[str, list[float]]:
    """Each way's seconds a rollout, one measurement a round after a warm-up of each, the ways taking turns."""
    from minilib import ppo
    from minilib.envs.atari import AtariVector

    whole = AtariVector("Breakout", ENVS, sticky=False)
    halves = [AtariVector("Breakout", ENVS // 2, sticky=False) for _ in range(2)]
    trainer = ppo.PPOTrainer(whole, replace(minilib_config(), channels_last=True))
    rng = np.random.default_rng(0)
    obs = whole.reset(seed=0)[0]
    half_obs = [half.reset(seed=10 * i)[0] for i, half in enumerate(halves)]

    def stepping_alone():
        for _ in range(STEPS):
            whole.step(rng.integers(4, size=ENVS))

    def forward_alone():
        for _ in range(STEPS):
            trainer.act(obs)

    def in_turn():
        nonlocal obs
        for _ in range(STEPS):
            action = trainer.act(obs)[0].numpy()
            obs = whole.step(action)[0]

    def double_buffered():
        for half, observed in zip(halves, half_obs):
            half.send(trainer.act(observed)[0].numpy())
        for _ in range(STEPS - 1):
            for i, half in enumerate(halves):
                half_obs[i] = half.recv()[0]
                half.send(trainer.act(half_obs[i])[0].numpy())
        for i, half in enumerate(halves):
            half_obs[i] = half.recv()[0]

    ways = {"stepping alone": stepping_alone, "forward alone": forward_alone, "in turn": in_turn}
    ways["double-buffered"] = double_buffered
    seconds = {name: [] for name in ways}
    for way in ways.values():  # a warm-up of each
        way()
    for round_ in range(rounds):
        names = list(ways)[round_ % len(ways) :] + list(ways)[: round_ % len(ways)]
        for name in names:
            start = time.perf_counter()
            ways[name]()
            seconds[name].append(time.perf_counter() - start)
    return seconds


def main(rounds: int = 5) -> None:
    seconds = measure(rounds)
    median = {name: float(np.median(values)) for name, values in seconds.items()}
    saved = (median["in turn"] - median["double-buffered"]) / median["stepping alone"]
    for name, value in median.items():
        print(f"{name:16s} {value:6.3f} s a rollout of {STEPS} x {ENVS} steps")
    verdict = "supported" if saved >= 0.4 else "refuted"
    print(f"double-buffering saves {saved:.2f} of the stepping's time: the hypothesis is {verdict} (prediction >= 0.4)")
    write_results(
        __file__,
        {"seconds": seconds, "median_seconds": median, "share_of_stepping_saved": saved, "hypothesis": verdict},
        {"rollout": f"{STEPS} steps x {ENVS} envs, ALE Breakout, sticky off", "rounds": rounds},
    )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
