"""Whether torch's OpenMP threads, waiting at their barrier after each forward pass, hold the cores that ale-py's
threads step the envs on: `rollout_overlap.py` finds the rollout in turn (act on all 8 envs, then step all 8) slower
than its stepping alone and its forward passes alone added up, by 0.3-0.4 s of about 1.2 s on the 2-core AMD EPYC.

Hypothesis: torch's OpenMP (libgomp) keeps its threads spinning for a while after each parallel region, its default
wait policy; in the rollout in turn ale-py's threads then step the envs on cores that those threads hold. Prediction:
with OMP_WAIT_POLICY=PASSIVE, whose threads sleep at once, the rollout in turn takes at least 0.1 s less (the median
over rounds), the forward passes alone no more than that slower. Refuted if the rollout in turn gains less: the time
is not lost to torch's waiting threads. The policy is read when torch loads its OpenMP, so each round measures
`rollout_overlap.measure` once in a process of each policy, the order alternating between rounds.

Run: .venv/bin/python benchmarks/omp_wait_policy.py [rounds] (writes benchmarks/results/omp_wait_policy.json)
"""

import json
import os
import subprocess
import sys

import numpy as np
from _lib.record import write_results

POLICIES = ("default", "PASSIVE")  # default: the variable unset, libgomp's own policy


def measured_in_a_process(policy: str) -> dict[str, float]:
    """One round of `rollout_overlap.measure` in a process started with `policy`: each way's seconds."""
    env = {key: value for key, value in os.environ.items() if key != "OMP_WAIT_POLICY"}
    if policy != "default":
        env["OMP_WAIT_POLICY"] = policy
    child = "import json, rollout_overlap; print(json.dumps({k: v[0] for k, v in rollout_overlap.measure(1).items()}))"
    done = subprocess.run(
        [sys.executable, "-c", child], cwd=os.path.dirname(__file__), env=env, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(rounds: int = 6) -> None:
    seconds = {policy: [] for policy in POLICIES}
    for round_ in range(rounds):
        for policy in POLICIES[round_ % 2 :] + POLICIES[: round_ % 2]:
            seconds[policy].append(measured_in_a_process(policy))
    median = {policy: {way: float(np.median([r[way] for r in runs])) for way in runs[0]} for policy, runs in seconds.items()}
    for policy, ways in median.items():
        print(f"{policy:8s} " + ", ".join(f"{way} {value:.3f} s" for way, value in ways.items()))
    gained = median["default"]["in turn"] - median["PASSIVE"]["in turn"]
    forward_cost = median["PASSIVE"]["forward alone"] - median["default"]["forward alone"]
    verdict = "supported" if gained >= 0.1 and forward_cost <= gained else "refuted"
    print(f"PASSIVE: the rollout in turn {gained:+.3f} s faster, the forward passes alone {forward_cost:+.3f} s slower")
    print(f"the hypothesis is {verdict} (prediction: in turn >= 0.1 s faster, forward alone no more slower than that)")
    write_results(
        __file__,
        {"seconds": seconds, "median_seconds": median, "in_turn_gained_s": gained, "hypothesis": verdict},
        {"rollout": "rollout_overlap.py's, one round a process", "rounds": rounds, "policies": list(POLICIES)},
    )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
