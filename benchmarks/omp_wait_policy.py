"""Whether torch's OpenMP threads, waiting after each forward pass, hold the cores that ale-py's threads step the envs
on: `rollout_overlap.py` finds the rollout in turn (act on all 8 envs, then step all 8) slower than its stepping
alone and its forward passes alone added up, and `cleanrl_side_by_side.py` finds plain PPO short of 0.8 of its
compute-only limit.

torch's OpenMP (libgomp) lets a thread that waits spin before it sleeps: 300,000 spins when neither OMP_WAIT_POLICY
nor GOMP_SPINCOUNT is set, none under OMP_WAIT_POLICY=PASSIVE, GOMP_SPINCOUNT's number where given (libgomp's manual,
"GOMP_SPINCOUNT"). It counts its own threads only: ale-py's are not its concern.

Hypothesis 1 (PASSIVE): in the rollout in turn ale-py's threads step the envs on cores that torch's spinning threads
hold. Prediction: under OMP_WAIT_POLICY=PASSIVE the rollout in turn takes at least 0.1 s less (the median over
rounds), the forward passes alone no more than that slower. Refuted if the rollout in turn gains less.

Hypothesis 2 (a short spin): the spinning after a forward pass's last parallel region holds a core from ale-py's
threads, but a thread that sleeps at once pays a wake-up in every one of the forward pass's and the update's
back-to-back parallel regions, which PASSIVE does; GOMP_SPINCOUNT=1000 spins across the gaps between regions and
sleeps soon after the last. Prediction: with GOMP_SPINCOUNT=1000, plain PPO at CleanRL's sizes
(`cleanrl_side_by_side.minilib_trainer`) makes its updates at least 5% faster (the median of the rounds' ratios to
the default in the same round) and the compute-only limit's no more than 2% slower. Refuted otherwise: the spin
count is not what holds plain PPO back from its limit.

Each setting is read when torch loads its OpenMP, so each round measures `rollout_overlap.measure` once and both
trainers' speeds in a process of each setting, the order rotating between rounds.

Run: .venv/bin/python benchmarks/omp_wait_policy.py [rounds] (writes benchmarks/results/omp_wait_policy.json)
"""

import json
import os
import subprocess
import sys

import numpy as np
from _lib.record import write_results
from _lib.waiting import SHORT_SPIN, environment

SETTINGS = {  # libgomp's default: neither variable set
    "libgomp's default": {},
    "PASSIVE": {"OMP_WAIT_POLICY": "PASSIVE"},
    "GOMP_SPINCOUNT=1000": SHORT_SPIN,
}
TIMED_UPDATES = 3  # each trainer's, after one warm-up update
CHILD = f"""
import json, time, rollout_overlap
from cleanrl_side_by_side import minilib_trainer
measured = {{way: seconds[0] for way, seconds in rollout_overlap.measure(1).items()}}
for name, replayed in (("plain PPO", False), ("compute-only limit", True)):
    trainer = minilib_trainer(channels_last=True, replayed=replayed)
    trainer.run_update()
    start = time.perf_counter()
    for _ in range({TIMED_UPDATES}):
        trainer.run_update()
    measured[name + " agent steps/s"] = {TIMED_UPDATES} * trainer.config.batch_size / (time.perf_counter() - start)
print(json.dumps(measured))
"""


def measured_in_a_process(setting: str) -> dict[str, float]:
    """One round in a process started with `setting`: each rollout way's seconds and each trainer's speed."""
    done = subprocess.run(
        [sys.executable, "-c", CHILD],
        cwd=os.path.dirname(__file__),
        env=environment(SETTINGS[setting]),
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(rounds: int = 5) -> None:
    names = list(SETTINGS)
    measured = {setting: [] for setting in names}
    for round_ in range(rounds):
        for setting in names[round_ % len(names) :] + names[: round_ % len(names)]:
            measured[setting].append(measured_in_a_process(setting))
            print(f"round {round_ + 1}: {setting:20s} {measured[setting][-1]}", flush=True)
    median = {s: {what: float(np.median([r[what] for r in runs])) for what in runs[0]} for s, runs in measured.items()}

    def median_ratio(setting: str, what: str) -> float:  # each round's measurement over the default's in that round
        return float(np.median([r[what] / d[what] for r, d in zip(measured[setting], measured["libgomp's default"])]))

    gained = median["libgomp's default"]["in turn"] - median["PASSIVE"]["in turn"]
    forward_cost = median["PASSIVE"]["forward alone"] - median["libgomp's default"]["forward alone"]
    passive = "supported" if gained >= 0.1 and forward_cost <= gained else "refuted"
    ppo_speedup = median_ratio("GOMP_SPINCOUNT=1000", "plain PPO agent steps/s")
    limit_speedup = median_ratio("GOMP_SPINCOUNT=1000", "compute-only limit agent steps/s")
    short_spin = "supported" if ppo_speedup >= 1.05 and limit_speedup >= 0.98 else "refuted"
    for setting, values in median.items():
        print(f"{setting:20s} " + ", ".join(f"{what} {value:.3f}" for what, value in values.items()))
    print(f"1. PASSIVE: the rollout in turn {gained:+.3f} s faster, the forward passes alone {forward_cost:+.3f} s slower")
    print(f"   hypothesis 1 is {passive} (prediction: in turn >= 0.1 s faster, forward alone no more slower than that)")
    print(f"2. GOMP_SPINCOUNT=1000: plain PPO x{ppo_speedup:.3f}, the compute-only limit x{limit_speedup:.3f}")
    print(f"   hypothesis 2 is {short_spin} (prediction: plain PPO x1.05 or more, the limit x0.98 or more)")
    write_results(
        __file__,
        {
            "measured": measured,
            "median": median,
            "passive_in_turn_gained_s": gained,
            "hypothesis_1_passive": passive,
            "short_spin_plain_ppo_speedup": ppo_speedup,
            "short_spin_limit_speedup": limit_speedup,
            "hypothesis_2_short_spin": short_spin,
        },
        {
            "rollout": "rollout_overlap.py's, one round a process",
            "trainers": f"cleanrl_side_by_side.minilib_trainer, channels-last, {TIMED_UPDATES} updates after a warm-up",
            "rounds": rounds,
            "settings": SETTINGS,
        },
    )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
