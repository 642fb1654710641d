"""Results of long runs: a CSV of rows, a JSON manifest beside it, and a checkpoint to resume from.

Layout: data/results/<experiment>/<budget>/<run>.csv and <run>.json; data/checkpoints/<experiment>/<budget>/
<run>.pt, and <run>.lock while a process runs it. After every row the checkpoint is replaced atomically (a
temporary file per process, then a rename). On resume the CSV's rows must be those the checkpoint holds
(one more is cut: a row written just before a stop), or the run is refused, naming the file and the
mismatch; no row is deleted or overwritten except by an explicit `restart()`.

Checkpoints pickle whole runs (trainer, reward module, envs), so they are loaded with
`torch.load(weights_only=False)`, which can run code: load only checkpoints you made.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import json
import os
import pickle
import platform
import random
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
RESULTS_DIR = ROOT / "data" / "results"
CHECKPOINTS_DIR = ROOT / "data" / "checkpoints"
# classes that moved to another module since a checkpoint may have pickled them: (old module, name) -> new module
MOVED_CLASSES = {("minilib.differentiable", name): "minilib.explorers" for name in (
    "ForwardModel", "ReplayBuffer", "Explorer", "RandomExplorer", "ModelExplorer", "DifferentiableDisagreement", "Reinforce")}


class _CheckpointUnpickler(pickle.Unpickler):
    """The unpickler of checkpoints: finds a moved class where it lives now (`MOVED_CLASSES`)."""

    def find_class(self, module: str, name: str):
        return super().find_class(MOVED_CLASSES.get((module, name), module), name)


class _CheckpointPickle:
    """`pickle` for `torch.load`, with the checkpoints' unpickler."""
    Unpickler, load, __name__ = _CheckpointUnpickler, pickle.load, "pickle"


class RunRefused(Exception):
    """A run that cannot go on as asked; the message says why, names the file and what to do."""


def git_commit() -> str:
    """HEAD's hash, with "-dirty" when minilib/ differs from it (the code that runs is not exactly HEAD's)."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        changed = subprocess.run(["git", "status", "--porcelain", "--", "minilib"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if changed.strip() else "")


def versions() -> dict[str, str]:
    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__, "gymnasium": gymnasium.__version__}


def plain(config) -> dict:
    """A config dataclass as the manifest stores it (tuples as lists), for comparing with a manifest's."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def same_settings(made: dict, config) -> bool:
    """Whether a manifest's config `made` is `config`: a field added to the config since the run was made is
    absent from its manifest, and counts as the same where `config` leaves it at its default (what the run used)."""
    added = [f for f in dataclasses.fields(config) if f.name not in made]
    if any(f.default is dataclasses.MISSING or getattr(config, f.name) != f.default for f in added):
        return False
    now = plain(config)
    return {name: value for name, value in now.items() if name in made} == made


def complete_runs(experiment: str, results_dir: Path | None = None, budget: str = "course") -> dict[str, tuple[list[dict[str, str]], dict]]:
    """Every finished run of `python -m minilib --budget <budget> <experiment>`: run name -> (CSV rows, manifest)."""
    runs = {}
    for path in sorted((Path(results_dir or RESULTS_DIR) / experiment / budget).glob("*.csv")):
        results = ResultsFile(experiment, path.stem, budget, results_dir)
        manifest = results.read_manifest()
        if manifest.get("status") == "complete":
            runs[path.stem] = (results.rows(), manifest)
    return runs


def _format(value) -> str:
    """A value as the CSV holds it."""
    return "" if value is None else str(value)


class ResultsFile:
    """One run's CSV, manifest, checkpoint and lock."""

    def __init__(self, experiment: str, run: str, budget: str, results_dir: Path | None = None, checkpoints_dir: Path | None = None):
        self.csv = Path(results_dir or RESULTS_DIR) / experiment / budget / f"{run}.csv"
        self.manifest = self.csv.with_suffix(".json")
        self.checkpoint = Path(checkpoints_dir or CHECKPOINTS_DIR) / experiment / budget / f"{run}.pt"
        self.lock_file = self.checkpoint.with_suffix(".lock")

    @contextlib.contextmanager
    def lock(self):
        """Hold the run's exclusive lock while the block runs: a second process on the same run is refused."""
        self.lock_file.parent.mkdir(parents=True, exist_ok=True)
        with self.lock_file.open("w") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RunRefused(f"{self.csv.stem} is being run by another process (it holds {self.lock_file}); "
                                 "wait for it, or stop it and run this command again") from None
            yield

    def header(self) -> list[str]:
        if not self.csv.exists():
            return []
        with self.csv.open(newline="") as handle:
            return next(csv.reader(handle), [])

    def rows(self) -> list[dict[str, str]]:
        """The CSV's rows; a row with more or fewer cells than the header is refused."""
        if not self.csv.exists():
            return []
        with self.csv.open(newline="") as handle:
            rows = list(csv.DictReader(handle, restkey="\0extra", restval="\0missing"))
        for number, row in enumerate(rows, start=1):
            if "\0extra" in row or "\0missing" in row.values():
                raise RunRefused(f"{self.csv}: row {number} does not fit the header (a damaged file); "
                                 "restore it from git or pass --restart to run it again")
        return rows

    def read_manifest(self) -> dict:
        if not self.manifest.exists():
            return {}
        try:
            return json.loads(self.manifest.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise RunRefused(f"{self.manifest} is not valid JSON ({error}); restore it from git or pass --restart") from None

    def status(self) -> str | None:
        """The manifest's status ("running" or "complete"), or None before the first write."""
        return self.read_manifest().get("status")

    def agree_with(self, rows: list[dict]) -> None:
        """Check that the files hold the checkpoint's `rows` (and at most one row more, written just before a
        stop, which is cut); refuse naming the file and the mismatch otherwise."""
        written, manifest = self.rows(), self.read_manifest()
        if rows and written and self.header() != list(rows[0]):
            raise RunRefused(f"{self.csv}: its header {self.header()} is not this run's {list(rows[0])}; "
                             "restore it from git or pass --restart")
        if len(written) < len(rows):
            raise RunRefused(f"{self.csv} has {len(written)} rows but the checkpoint {self.checkpoint} holds {len(rows)}: "
                             "the CSV was cut short; restore it from git or pass --restart")
        if len(written) > len(rows) + 1 or (manifest.get("status") == "complete" and len(written) != len(rows)):
            raise RunRefused(f"{self.csv} has {len(written)} rows, the checkpoint {self.checkpoint} {len(rows)}: "
                             "they are not of one run; pass --restart to run it again")
        for number, (row, expected) in enumerate(zip(written, rows), start=1):
            differing = [name for name, value in expected.items() if row.get(name) != _format(value)]
            if differing:
                raise RunRefused(f"{self.csv}: row {number} differs from the checkpoint's in {', '.join(differing)}; "
                                 "pass --restart to run it again")
        if len(written) > len(rows):
            self._write(written[:len(rows)], self.header())

    def append(self, row: dict) -> None:
        self.csv.parent.mkdir(parents=True, exist_ok=True)
        new = not self.csv.exists()
        with self.csv.open("a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(row))
            if new:
                writer.writeheader()
            writer.writerow(row)
            handle.flush()
            os.fsync(handle.fileno())

    def _temporary(self, path: Path) -> Path:
        return path.with_name(f"{path.name}.{os.getpid()}.tmp")

    def _write(self, rows: list[dict], fields: list[str]) -> None:
        temporary = self._temporary(self.csv)
        with temporary.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
        temporary.replace(self.csv)

    def restart(self) -> None:
        """Delete the run's CSV, manifest and checkpoint: on an explicit --restart, or where no row would be lost
        (a manifest left by a run stopped before its first row)."""
        for path in (self.csv, self.manifest, self.checkpoint):
            path.unlink(missing_ok=True)

    def save_checkpoint(self, state: object) -> None:
        """Pickle `state` with the Python, NumPy and torch generators, replacing the last checkpoint atomically."""
        self.checkpoint.parent.mkdir(parents=True, exist_ok=True)
        temporary = self._temporary(self.checkpoint)
        rngs = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
        torch.save({"state": state, "rngs": rngs}, temporary)
        temporary.replace(self.checkpoint)

    def load_checkpoint(self) -> object | None:
        """The saved state with the generators restored, or None when there is no checkpoint. It unpickles
        (weights_only=False, which can run code): load only checkpoints you made."""
        if not self.checkpoint.exists():
            return None
        try:
            saved = torch.load(self.checkpoint, weights_only=False, pickle_module=_CheckpointPickle)
            random.setstate(saved["rngs"]["python"])
            np.random.set_state(saved["rngs"]["numpy"])
            torch.set_rng_state(saved["rngs"]["torch"])
        except Exception as error:  # a damaged file can fail in many ways inside the unpickler
            raise RunRefused(f"cannot read the checkpoint {self.checkpoint} ({type(error).__name__}); "
                             "pass --restart to run the run again from its start") from None
        return saved["state"]

    def write_manifest(self, start_row: int | None = None, resumed: str | None = None, **fields) -> None:
        """Merge `fields` into the manifest. With `start_row` (a run starting or resuming at that CSV row),
        also record the session: its command, the commit of the code that makes the rows from there on and,
        for a resume, how it differs from an unbroken run (`resumed`); `git_commit` stays the first session's."""
        previous = self.read_manifest()
        manifest = {**previous, **fields, "versions": versions()}
        if start_row is not None:
            session = {"command": " ".join(["python -m minilib", *sys.argv[1:]]), "git_commit": git_commit(), "from_row": start_row}
            if start_row and resumed:
                session["resumed"] = resumed
            manifest["sessions"] = previous.get("sessions", []) + [session]
            manifest.setdefault("git_commit", session["git_commit"])
            manifest["command"] = session["command"]
        self.manifest.parent.mkdir(parents=True, exist_ok=True)
        temporary = self._temporary(self.manifest)
        temporary.write_text(json.dumps(manifest, indent=2, default=str) + "\n")
        temporary.replace(self.manifest)
