"""Checkpoints that cannot run code: a whole run pickled, loaded back by torch's weights-only unpickler.

A checkpoint holds the whole run (its trainer, reward module, envs and their generators), so that a resume
makes the rows an unbroken run makes, bit for bit. Plain `torch.load` unpickles whatever a file names, and
unpickling can call any function: a checkpoint from elsewhere could run code. `torch.load(weights_only=True)`
builds only tensors, plain containers and the classes and functions it is told are safe. The safe ones are
named by a rule, `permitted`: the classes and functions of minilib's run-state modules (networks, rewards,
envs, trainers, the experiments' runs: none of them touches a file or starts a process) and the torch, NumPy,
gymnasium and MinAtar types that a run holds. A checkpoint naming anything else (`os.system`, say) is refused
before a byte of it is unpickled, with `ForeignCheckpoint` naming it.

A run's checkpoint file (`CheckpointFile`) holds its state with the Python, NumPy and torch generators, and is
replaced whole after every row; a full disk during the write leaves the last one in place.

The weights-only unpickler fills no `defaultdict` (torch's optimizers keep their state in one), so a
defaultdict is saved as its factory and its items and rebuilt by `_defaultdict`.
"""

from __future__ import annotations

import collections
import importlib
import inspect
import io
import pickle
import random
import sys
from pathlib import Path

import numpy as np
import torch

from minilib.experiments import files
from minilib.experiments.files import RunRefused

# where a run's state lives: packages and modules whose classes and functions are safe to build and call
_RUN_STATE = (
    "minilib.ensemble",
    "minilib.envs",
    "minilib.experiments.atari",
    "minilib.experiments.minatar",
    "minilib.experiments.noisy_tv",
    "minilib.experiments.random_agent",
    "minilib.experiments.tabletop",
    "minilib.explorers",
    "minilib.nets",
    "minilib.normalize",
    "minilib.ppo",
    "minilib.rewards",
    "minilib.visits",
    "torch.nn.modules",
    "torch.optim",
    "numpy.random",
    "gymnasium.spaces",
    "gymnasium.vector",
    "minatar.environment",
    "minatar.environments",
)
# single names a run's state holds outside those: containers, a NumPy array's own reconstruction, torch's generator
_NAMED = {
    "builtins.dict",
    "functools.partial",
    "numpy.dtype",
    "numpy.ndarray",
    "numpy._core.multiarray._reconstruct",
    "numpy._core.multiarray.scalar",
    "torch._C.Generator",
    f"{__name__}._defaultdict",
}


# classes whose instances a named function makes (numpy.dtype a numpy.dtypes one, NumPy's generators' pickle
# constructors a RandomState or Generator): the unpickler checks their type, but the checkpoint never names them
_BUILT_UNNAMED = [
    (kind, f"{module.__name__}.{kind.__name__}")
    for module in (np.dtypes, np.random)
    for kind in vars(module).values()
    if inspect.isclass(kind)
]


class ForeignCheckpoint(Exception):
    """A checkpoint that names a class or function no run of minilib holds: it is not unpickled."""


class EarlierCheckpoint(ForeignCheckpoint):
    """A checkpoint that minilib wrote before its checkpoints loaded weights-only: it holds its optimizers'
    defaultdicts as such, which only a full unpickler, one that could run code, reads."""


def _defaultdict(default_factory, items: dict) -> collections.defaultdict:
    """A defaultdict rebuilt from what `Pickler` saved of it."""
    return collections.defaultdict(default_factory, items)


class Pickler(pickle.Pickler):
    """The pickler of `save`: this module is the pickle module that torch.save is given."""

    def reducer_override(self, obj):
        if type(obj) is collections.defaultdict:
            return _defaultdict, (obj.default_factory, dict(obj))
        return NotImplemented


def save(state: object) -> bytes:
    """`state` as the bytes of a checkpoint (torch's zip format), pickled in memory."""
    pickled = io.BytesIO()
    torch.save(state, pickled, pickle_module=sys.modules[__name__])
    return pickled.getvalue()


def _within(module: str, packages) -> bool:
    return any(module == package or module.startswith(package + ".") for package in packages)


def permitted(name: str, also: tuple[str, ...] = ()) -> object | None:
    """The class or function that a checkpoint's global `name` ("module.qualname") stands for, or None where it
    is not one a checkpoint may hold: one of `_NAMED`, or a class or function defined in a module of
    `_RUN_STATE` or of `also` (defined there, not imported: `minilib.ppo.os.system` is refused)."""
    run_state = _RUN_STATE + also
    parts = name.split(".")
    for split in range(len(parts) - 1, 0, -1):
        module = ".".join(parts[:split])
        if name not in _NAMED and not _within(module, run_state):
            continue
        try:
            found = importlib.import_module(module)
        except ImportError:
            continue
        for attribute in parts[split:]:
            found = getattr(found, attribute, None)
            if inspect.ismodule(found):  # a module imported by the module: not defined there
                return None
        if name in _NAMED:
            return found
        defined = getattr(found, "__module__", None) or ""
        if (inspect.isclass(found) or inspect.isroutine(found)) and _within(defined, run_state):
            return found
        return None
    return None


def load(path, also: tuple[str, ...] = ()) -> object:
    """What `save` wrote to `path`, unpickled by torch's weights-only unpickler with the globals it names allowed;
    `ForeignCheckpoint` where it names one that `permitted` refuses. `also`: further run-state modules (an
    experiment's own, outside minilib: the code that the command line imports to run it)."""
    names = torch.serialization.get_unsafe_globals_in_checkpoint(path)
    if "collections.defaultdict" in names:
        raise EarlierCheckpoint("collections.defaultdict")
    allowed = []
    for name in names:
        found = permitted(name, also)
        if found is None:
            raise ForeignCheckpoint(name)
        allowed.append((found, name))
    with torch.serialization.safe_globals(allowed + _BUILT_UNNAMED):
        return torch.load(path, weights_only=True)


class CheckpointFile:
    """The checkpoint of one run, at `path`."""

    def __init__(self, path: Path):
        self.path = path

    def save(self, state: object) -> None:
        """Pickle `state` with the Python, NumPy and torch generators, replacing the last checkpoint whole."""
        rngs = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
        # pickled in memory, so that a full disk is Python's OSError, not torch's own error
        files.replace_whole(self.path, save({"state": state, "rngs": rngs}))  # the module's `save`

    def load(self, run_modules: tuple[str, ...] = ()) -> object | None:
        """The saved state with the generators restored, or None when there is no checkpoint. Loaded weights-only
        (the module's `load`, with `run_modules` beside minilib's): a checkpoint naming what no run holds is refused
        before it is unpickled."""
        if not files.present(self.path):
            return None
        try:
            saved = load(self.path, run_modules)  # the module's function, not this method
            random.setstate(saved["rngs"]["python"])
            np.random.set_state(saved["rngs"]["numpy"])
            torch.set_rng_state(saved["rngs"]["torch"])
        except EarlierCheckpoint:
            raise RunRefused(
                f"the checkpoint {self.path} was written by an earlier minilib, in a form that only an unpickler "
                "that could run code reads: delete it to keep the run as it is (its rows stay; a run without its "
                "checkpoint is not extended), or pass --restart to run it again from its start"
            ) from None
        except ForeignCheckpoint as foreign:
            raise RunRefused(
                f"the checkpoint {self.path} names {foreign}, which no run of minilib holds: it is not loaded, "
                "since unpickling it could run code; restore the run's own, or delete it and run again (its rows stay; a run "
                "without its checkpoint is not extended)"
            ) from None
        except Exception as error:  # a damaged file can fail in many ways inside the unpickler
            raise RunRefused(
                f"cannot read the checkpoint {self.path} ({type(error).__name__}); "
                "pass --restart to run the run again from its start"
            ) from None
        return saved["state"]
