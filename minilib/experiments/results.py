"""The finished runs of the command line read back by experiment name, for the notebooks: `load_runs("minatar")`.

It finds the experiment's config dataclass by its name (`catalog`) and reads the runs back with it
(`finished.read_runs`); the experiments read their own runs there with their own dataclass, so that no module
below this one asks for an experiment by name.
"""

from __future__ import annotations

from pathlib import Path

from minilib.experiments import catalog
from minilib.experiments.finished import Run, read_runs
from minilib.experiments.store import RESULTS_DIR

__all__ = ["RESULTS_DIR", "Run", "load_runs"]


def load_runs(experiment: str, budget: str = "course", results_dir: Path | None = None, **where) -> list[Run]:
    """Every complete run of `python -m minilib --budget <budget> <experiment>` whose config matches `where`
    (`Run.matches`: seed=(1, 2, 3), game="breakout", ...), in the order of their seeds, then names."""
    return read_runs(experiment, catalog.experiment(experiment).config, budget, results_dir, **where)
