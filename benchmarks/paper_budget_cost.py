"""What one run of the paper's own budget costs on this CPU: ALE Breakout, sticky actions, disagreement, the `paper`
budget's sizes (128 envs x 128 steps a rollout, the reference CNNs, 5 forward models of 4 residual blocks of 512).

Times `UPDATES` PPO updates after the observation statistics (10,000 random steps) and the first update (warm-up),
then extrapolates to the paper's 1e8 agent steps; also the agent steps a second that a machine must sustain to
finish such a run in a day, and ALE's own speed here (the emulation alone, one thread), which bounds how many
cores the emulation of 128 envs needs. Run: .venv/bin/python benchmarks/paper_budget_cost.py (writes
benchmarks/results/paper_budget_cost.json; about 10 minutes on 2 cores).
"""

import time

import numpy as np
from _lib.record import write_results

from minilib.envs.atari import AtariVector
from minilib.experiments.atari import AtariConfig, AtariRun

GAME, UPDATES, PAPER_STEPS, DAY = "Breakout", 2, 100_000_000, 24 * 3600


def emulation_steps_per_second(n_steps: int = 2000) -> float:
    """ALE's agent steps a second (4 frames each, sticky, preprocessed) for one env on one thread, random actions."""
    envs = AtariVector(GAME, 1, sticky=True)
    envs.reset(seed=0)
    actions = np.random.default_rng(0).integers(envs.single_action_space.n, size=(n_steps, 1))
    start = time.perf_counter()
    for action in actions:
        envs.step(action)
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    config = AtariConfig.for_budget("paper", game=GAME, reward="disagreement", sticky=True, total_steps=(UPDATES + 1) * 16384)
    start = time.perf_counter()
    run = AtariRun(config)
    set_up = time.perf_counter() - start
    run.next_row()  # warm-up: the allocator's first pages, the kernels' first calls
    seconds = []
    for _ in range(UPDATES):
        start = time.perf_counter()
        run.next_row()
        seconds.append(time.perf_counter() - start)
    batch = run.trainer.config.batch_size
    steps_per_second = batch / float(np.median(seconds))
    emulation = emulation_steps_per_second()
    results = {
        "agent_steps_per_second": steps_per_second,
        "seconds_per_update": float(np.median(seconds)),
        "set_up_seconds": set_up,
        "days_per_paper_run": PAPER_STEPS / steps_per_second / DAY,
        "steps_per_second_for_a_run_a_day": PAPER_STEPS / DAY,
        "speed_up_needed_for_a_run_a_day": PAPER_STEPS / DAY / steps_per_second,
        "emulation_steps_per_second_one_thread": emulation,
        "emulation_threads_for_a_run_a_day": PAPER_STEPS / DAY / emulation,
        "reward_module_share": run.rows[-1]["reward_module_share"],
    }
    for name, value in results.items():
        print(f"{name:40s} {value:12.3f}")
    write_results(
        __file__, results, {"game": GAME, "reward": "disagreement", "budget": "paper", "batch": batch, "updates": UPDATES}
    )


if __name__ == "__main__":
    main()
