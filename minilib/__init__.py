"""minilib: the library behind the notebooks that reproduce Self-Supervised Exploration via Disagreement.

Layers, bottom to top (a module imports only from layers below it):
0 budget, seeding, memory, data, statistics, visits, explanations; 1 envs, nets, normalize; 2 ensemble; 3 rewards;
4 differentiable; 5 ppo, explorers; 6 experiments, plotting, checks, course; 7 the command line (python -m minilib,
`__main__`).

Importing minilib before torch gives torch's OpenMP threads a short spin (SHORT_SPIN): libgomp lets a waiting thread
spin 300,000 times before it sleeps, and after a PPO rollout's forward pass those spins hold the cores on which
ale-py's threads step the envs next (benchmarks/omp_wait_policy.py, benchmarks/cleanrl_side_by_side.py). libgomp
reads GOMP_SPINCOUNT once, when torch loads it, so it is set only where torch is not loaded yet and the caller set
none; how a thread waits changes no number a run computes. OPENMP_WAITING is what libgomp read, for the manifests.
"""

import os
import sys

__version__ = "0.1.0"

SHORT_SPIN = "1000"
if "torch" not in sys.modules:
    os.environ.setdefault("GOMP_SPINCOUNT", SHORT_SPIN)
OPENMP_WAITING = {name: os.environ.get(name) for name in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}  # None: unset
