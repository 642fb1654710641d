"""What an experiment declares to be run from the command line: its flags, its config from them, its run.

An experiment module of this package that defines `EXPERIMENT = Experiment(...)`, named in `catalog`, is a command
of `python -m minilib`, with its results in data/results/<name>/<budget>/. Its config
dataclass declares the flags (`add_flags`), builds itself from them (`from_flags`) and names the run
(`run_name`); the run class makes the rows. The driver, `minilib.__main__`, knows none of them by name.

The flags are declared by hand with argparse rather than derived from the config dataclass (as `tyro` does):
a config has some twenty fields, most of which a run must not change if it is to stay comparable with the
grid's other runs; the command line offers the few that a grid varies, each with the budget's default.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from minilib.seeding import MAX_SEED


@dataclass(frozen=True)
class Experiment:
    """A command of `python -m minilib`: `config` has `add_flags(parser)`, `from_flags(flags, budget)` and
    `run_name`; `run(config)` builds the run (`runs.ResumableRun`) that makes its rows."""

    name: str  # the command and the results folder
    config: Any  # the config dataclass
    run: Callable[[Any], Any]  # config -> ResumableRun
    help: str
    grids: dict[str, list[list[str]]] = field(default_factory=dict)  # `python -m minilib sweep <grid>`: each a list of argv


def at_least(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: a whole number of at least `low` (and at most `high`)."""

    def whole_number(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low or (high is not None and value > high):
            span = f"of at least {low}" if high is None else f"from {low} to {high}"
            raise argparse.ArgumentTypeError(f"must be a whole number {span}, got {text!r}")
        return value

    return whole_number


def _finite(text: str, admits: Callable[[float], bool], wanted: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or not admits(value):
        raise argparse.ArgumentTypeError(f"must be a finite number {wanted}, got {text!r}")
    return value


def coefficient(text: str) -> float:
    """An argparse type: a finite number of at least 0."""
    return _finite(text, lambda value: value >= 0, "of at least 0")


def step_size(text: str) -> float:
    """An argparse type: a finite number above 0 (a learning rate)."""
    return _finite(text, lambda value: value > 0, "above 0")


# a run's length: no machine makes 10^12 steps, frames or samples, and every count below it fits numpy's int64, which
# the rows and the schedules are computed in (a longer one would overflow there, mid-run)
MAX_LENGTH = 10**12
SEED, COUNT, RUN_LENGTH = at_least(0, MAX_SEED), at_least(1), at_least(1, MAX_LENGTH)


def gpu_share(text: str) -> float:
    """An argparse type: the GPUs a run asks of a Ray cluster, as Ray can grant them: 0, a share of one GPU down to
    a ten-thousandth (Ray's resolution), or a whole number of GPUs (Ray grants no fraction above one)."""
    value = _finite(text, lambda value: value >= 0, "of at least 0")
    if value and not (value >= 1e-4 and round(value, 4) == value and (value <= 1 or value.is_integer())):
        raise argparse.ArgumentTypeError(
            f"must be 0, a share of one GPU from 0.0001 to 1 in steps of 0.0001, or a whole number of GPUs, got {text!r}"
        )
    return value


def folder(text: str) -> Path:
    """An argparse type: a folder's path, not empty (an empty one would be the current folder, unasked)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty path")
    return Path(text)


def given(flags: argparse.Namespace, **fields: str) -> dict:
    """The config fields of the flags that were given: {field: flags.<flag>} for each field=flag not None
    (a flag left out keeps the budget's value)."""
    return {field: getattr(flags, flag) for field, flag in fields.items() if getattr(flags, flag) is not None}
