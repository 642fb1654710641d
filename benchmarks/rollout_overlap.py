"""How much of a PPO rollout's ALE stepping could hide behind the policy's forward passes: the decisive measurement
before a double-buffered rollout is built (`cleanrl_side_by_side.py` finds plain PPO short of 0.8 of its compute-only
limit, which leaves the stepping out: the stepping between the policy's passes is a part of that gap).

A rollout of 128 steps in 8 ALE Breakout envs (CleanRL's sizes, sticky off), five ways, with minilib's PPO agent at
the side by side's sizes (`cleanrl_side_by_side.minilib_config`) choosing the actions:
- stepping alone: the 8 envs stepped with random actions, no forward pass;
- forward alone: the agent's `act` on the 8 observations, no stepping;
- in turn, as `PPOTrainer.collect` steps today: act on all 8, then step all 8;
- double-buffered: two vector envs of 4, each stepped by ale-py's threads after `send` while the agent acts on the
  other half's observations, then `recv`: the same actions from the same observations per env, in another order;
- double-buffered on a core each: the same, each half stepped by one ale-py thread and the agent's passes made by one
  torch thread, so that the half being stepped and the pass each hold one of the two cores.
Hypothesis: the stepping runs on ale-py's threads while the agent's forward pass runs in torch's, so the
double-buffered rollout hides part of the stepping. Prediction: it takes at least 0.4 of the stepping's time less than
the rollout in turn (what plain PPO needs to reach 0.8 of the limit). Refuted if it saves less: the two compete for
the same two cores, and a double-buffered rollout would not reach the goal. (Refuted: it was slower than the rollout
in turn, with ale-py's two threads and torch's two on two cores.)
Second hypothesis, written after the side by side found its rollout bound (the limit and the stepping added up)
below twice CleanRL's speed, before this way's first run: on a core each, the threads no longer crowd each other, and
the stepping of one half hides behind the pass on the other. Prediction: it saves at least the share of the stepping's
time that would lift the side by side's bound to twice CleanRL's speed (`needed_share`, read from its results file).
Refuted if it saves less: no double-buffered rollout of these halves on two cores takes plain PPO past the bound to
the goal. The ways take turns, one measurement each a round, and the median over rounds is reported.

Run: .venv/bin/python benchmarks/rollout_overlap.py [rounds] (writes benchmarks/results/rollout_overlap.json)
"""

import json
import sys
import time
from dataclasses import replace

import numpy as np
import torch
from _lib.record import RESULTS, write_results
from cleanrl_side_by_side import ENVS, GOAL, STEPS, minilib_config

ON_A_CORE_EACH = "double-buffered on a core each"


def needed_share() -> float:
    """The share of the stepping's time a rollout must hide to lift the side by side's rollout bound to GOAL x
    CleanRL's speed: with the limit L and the bound B (their medians, as multiples of CleanRL's speed), an agent step
    costs 1 / L of compute and 1 / B - 1 / L of stepping, and GOAL needs 1 / L + (1 - share)(1 / B - 1 / L) = 1 / GOAL.
    Above 1 where the limit itself is below GOAL x. The share of the medians, not a median of the rounds' shares."""
    found = json.loads((RESULTS / "cleanrl_side_by_side.json").read_text())["results"]
    limit, bound = found["limit_over_cleanrl"], found["bound_over_cleanrl"]["median"]
    return 1 - (1 / GOAL - 1 / limit) / (1 / bound - 1 / limit)


def measure(rounds: int) -> dict[str, list[float]]:
    """Each way's seconds a rollout, one measurement a round after a warm-up of each, the ways taking turns."""
    from minilib import ppo
    from minilib.envs.atari import AtariVector

    whole = AtariVector("Breakout", ENVS, sticky=False)
    halves = {
        threads: [AtariVector("Breakout", ENVS // 2, sticky=False, threads=threads) for _ in range(2)] for threads in (0, 1)
    }
    trainer = ppo.PPOTrainer(whole, replace(minilib_config(), channels_last=True))
    rng = np.random.default_rng(0)
    obs = whole.reset(seed=0)[0]
    half_obs = {threads: [half.reset(seed=10 * i)[0] for i, half in enumerate(pair)] for threads, pair in halves.items()}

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

    def double_buffered(threads: int = 0):
        pair, observed = halves[threads], half_obs[threads]
        for half, seen in zip(pair, observed):
            half.send(trainer.act(seen)[0].numpy())
        for _ in range(STEPS - 1):
            for i, half in enumerate(pair):
                observed[i] = half.recv()[0]
                half.send(trainer.act(observed[i])[0].numpy())
        for i, half in enumerate(pair):
            observed[i] = half.recv()[0]

    def on_a_core_each():
        torch_threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            double_buffered(threads=1)
        finally:
            torch.set_num_threads(torch_threads)

    ways = {"stepping alone": stepping_alone, "forward alone": forward_alone, "in turn": in_turn}
    ways |= {"double-buffered": double_buffered, ON_A_CORE_EACH: on_a_core_each}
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


def main(rounds: int = 9) -> None:
    needed = needed_share()
    predictions = {"double-buffered": 0.4, ON_A_CORE_EACH: needed}  # the least share of the stepping each way hides
    seconds = measure(rounds)
    median = {name: float(np.median(values)) for name, values in seconds.items()}
    saved = {way: (median["in turn"] - median[way]) / median["stepping alone"] for way in predictions}
    verdicts = {way: "supported" if saved[way] >= least else "refuted" for way, least in predictions.items()}
    for name, value in median.items():
        print(f"{name:32s} {value:6.3f} s a rollout of {STEPS} x {ENVS} steps")
    for way, least in predictions.items():
        print(
            f"{way} saves {saved[way]:.2f} of the stepping's time: its hypothesis is {verdicts[way]} (prediction {least:.2f})"
        )
    write_results(
        __file__,
        {
            "seconds": seconds,
            "median_seconds": median,
            "share_of_stepping_saved": saved,
            "needed_share": needed,
            "hypotheses": verdicts,
        },
        {"rollout": f"{STEPS} steps x {ENVS} envs, ALE Breakout, sticky off", "rounds": rounds},
    )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
