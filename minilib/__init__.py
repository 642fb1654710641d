"""minilib: the library behind the notebooks that reproduce Self-Supervised Exploration via Disagreement.

Layers, bottom to top (a module imports only from layers below it):
0 budget, seeding, memory, data, statistics; 1 envs, nets, normalize; 2 ensemble; 3 rewards; 4 ppo, differentiable;
5 experiments, plotting, checks and the command line (python -m minilib).
"""

__version__ = "0.1.0"
