"""minilib: the library behind the notebooks that reproduce Self-Supervised Exploration via Disagreement.

Layers, bottom to top (a module imports only from layers below it):
0 budget, seeding, memory, data, statistics, visits, explanations; 1 envs, nets, normalize; 2 ensemble; 3 rewards;
4 differentiable; 5 ppo, explorers; 6 experiments, plotting, checks, course; 7 the command line (python -m minilib,
`__main__`).

OPENMP_WAITING is how torch's OpenMP threads wait, as the environment sets it (OMP_WAIT_POLICY, GOMP_SPINCOUNT; None:
libgomp's default, a spin of 300,000 before a waiting thread sleeps), which every session of a manifest records beside
its speed. minilib sets neither: a short spin, meant to leave the cores to ale-py's threads after a rollout's forward
pass, changed plain PPO's speed by less than the machine's drift, round by round (the earlier runs of
benchmarks/cleanrl_side_by_side.py, after benchmarks/omp_wait_policy.py had found it faster in one run). How a
thread waits changes no number a run computes.
"""

import os

__version__ = "0.1.0"

OPENMP_WAITING = {name: os.environ.get(name) for name in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}  # None: unset
