"""minilib: the library behind the notebooks that reproduce Self-Supervised Exploration via Disagreement.

Layers, bottom to top (a module imports only from layers below it):
0 budget, seeding, memory, data, statistics, visits, explanations; 1 envs, nets, normalize; 2 ensemble; 3 rewards;
4 differentiable; 5 ppo, explorers; 6 experiments, plotting, checks, course; 7 the command line (python -m minilib,
`__main__`).
"""

__version__ = "0.1.0"
