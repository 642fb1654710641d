"""The experiments of the command line, by name: the modules of this package that declare `EXPERIMENT`.

The experiments import what they are built from (`command`'s flags, `runs`, the results `store`); this module
imports the experiments, and `results` and the driver (`minilib.__main__`) import this one: the dependency runs
one way, and no module below asks for an experiment by name. A new suite's module is named here once (a test
fails where a module declares an EXPERIMENT that is not).
"""

from __future__ import annotations

from minilib.experiments import atari, minatar, noisy_tv, random_agent, tabletop
from minilib.experiments.command import Experiment

EXPERIMENT_MODULES = (atari, minatar, noisy_tv, random_agent, tabletop)


def experiments() -> dict[str, Experiment]:
    """Every experiment of the command line, by name."""
    return dict(sorted((module.EXPERIMENT.name, module.EXPERIMENT) for module in EXPERIMENT_MODULES))


def experiment(name: str) -> Experiment:
    """The experiment called `name`; an unknown name is a ValueError naming the known ones."""
    known = experiments()
    if name not in known:
        raise ValueError(f"unknown experiment {name!r}: choose one of {', '.join(known)}")
    return known[name]
