"""Every experiment's run, as the command line builds it and after a row, is a checkpoint that loads weights-only:
what its state holds is what `checkpoints.permitted` allows, and it comes back as it was saved."""

import numpy as np
import pytest
import torch

from minilib.__main__ import parser
from minilib.experiments import checkpoints
from minilib.experiments.catalog import experiments
from minilib.experiments.tabletop import METHODS
from minilib.rewards import REWARDS

# one run of each experiment, and each kind of state a run can hold: every reward of a PPO run, every tabletop
# method on each table (networks, optimizers, replay buffers, NumPy and torch generators, each suite's envs)
RUNS = [
    ["noisy_tv", "--reward", "disagreement"],
    ["atari", "--game", "breakout", "--reward", "disagreement"],
    *(["minatar", "--game", "breakout", "--reward", reward] for reward in sorted(REWARDS)),
    *(["tabletop", "--table", "2d", "--method", method, "--policy-steps", "1"] for method in METHODS),
    ["tabletop", "--table", "3d", "--method", "reinforce_plain"],
    ["random_agent", "--suite", "minatar", "--game", "breakout", "--episodes", "4"],
]


def test_the_runs_cover_every_experiment():
    assert {argv[0] for argv in RUNS} == set(experiments())


def _same(saved, loaded, seen: set) -> bool:
    """Whether `loaded` holds what `saved` does: tensors and arrays equal, generators in the same state."""
    if id(saved) in seen:
        return True
    seen.add(id(saved))
    if type(saved) is not type(loaded):
        return False
    if isinstance(saved, (torch.Tensor, np.ndarray)):
        return saved.shape == loaded.shape and saved.dtype == loaded.dtype and bool((saved == loaded).all() or saved.size == 0)
    if isinstance(saved, np.random.Generator):
        return saved.bit_generator.state == loaded.bit_generator.state
    if isinstance(saved, dict):
        return len(saved) == len(loaded) and all(
            _same(key, other_key, seen) and _same(value, other_value, seen)
            for (key, value), (other_key, other_value) in zip(saved.items(), loaded.items())
        )
    if isinstance(saved, (list, tuple)):
        return len(saved) == len(loaded) and all(_same(a, b, seen) for a, b in zip(saved, loaded))
    if hasattr(saved, "__dict__") and not isinstance(saved, type):
        return _same(vars(saved), vars(loaded), seen)
    return saved == loaded or saved != saved  # NaN holds NaN


@pytest.mark.parametrize("argv", RUNS, ids=lambda argv: "-".join(argv[::2]))
def test_a_run_after_its_first_row_comes_back_from_a_weights_only_checkpoint(argv, tmp_path):
    flags = parser().parse_args(["--budget", "quick", *argv])
    experiment = experiments()[argv[0]]
    run = experiment.run(experiment.config.from_flags(flags, "quick"))
    run.next_row()
    path = tmp_path / "run.pt"
    path.write_bytes(checkpoints.save(run))
    loaded = checkpoints.load(path)
    assert loaded.rows_done == run.rows_done == 1 and _same(run.config, loaded.config, set())
    assert _same(run.rows, loaded.rows, set())
