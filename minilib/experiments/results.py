"""Results of long runs: a CSV of rows, a JSON manifest beside it, and a checkpoint to resume from.

Layout: data/results/<experiment>/<run>.csv and <run>.json; data/checkpoints/<experiment>/<run>.pt.
After every row the checkpoint is replaced atomically; on resume the CSV is cut back to the rows the
checkpoint holds, so an interruption anywhere neither loses nor repeats a row.
"""

from __future__ import annotations

import csv
import json
import os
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


def complete_runs(experiment: str, results_dir: Path | None = None) -> dict[str, tuple[list[dict[str, str]], dict]]:
    """Every finished run of `python -m minilib <experiment>`: run name -> (its CSV rows, its manifest)."""
    runs = {}
    for path in sorted((Path(results_dir or RESULTS_DIR) / experiment).glob("*.csv")):
        manifest = json.loads(path.with_suffix(".json").read_text())
        if manifest.get("status") == "complete":
            with path.open(newline="") as handle:
                runs[path.stem] = (list(csv.DictReader(handle)), manifest)
    return runs


class ResultsFile:
    """One run's CSV, manifest and checkpoint."""

    def __init__(self, experiment: str, run: str, results_dir: Path | None = None, checkpoints_dir: Path | None = None):
        self.csv = (results_dir or RESULTS_DIR) / experiment / f"{run}.csv"
        self.manifest = self.csv.with_suffix(".json")
        self.checkpoint = (checkpoints_dir or CHECKPOINTS_DIR) / experiment / f"{run}.pt"

    def rows(self) -> list[dict[str, str]]:
        if not self.csv.exists():
            return []
        with self.csv.open(newline="") as handle:
            return list(csv.DictReader(handle))

    def keep_rows(self, n: int) -> None:
        """Cut the CSV back to its first `n` rows (those the checkpoint holds)."""
        rows = self.rows()[:n]
        self.csv.parent.mkdir(parents=True, exist_ok=True)
        if not rows:
            self.csv.unlink(missing_ok=True)
            return
        self._write(rows, list(rows[0]))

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

    def _write(self, rows: list[dict], fields: list[str]) -> None:
        temporary = self.csv.with_suffix(".csv.tmp")
        with temporary.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
        temporary.replace(self.csv)

    def save_checkpoint(self, state: object) -> None:
        """Pickle `state` with the Python, NumPy and torch generators, replacing the last checkpoint atomically."""
        self.checkpoint.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.checkpoint.with_suffix(".pt.tmp")
        rngs = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
        torch.save({"state": state, "rngs": rngs}, temporary)
        temporary.replace(self.checkpoint)

    def load_checkpoint(self) -> object | None:
        """The saved state with the generators restored, or None when there is no checkpoint."""
        if not self.checkpoint.exists():
            return None
        saved = torch.load(self.checkpoint, weights_only=False)
        random.setstate(saved["rngs"]["python"])
        np.random.set_state(saved["rngs"]["numpy"])
        torch.set_rng_state(saved["rngs"]["torch"])
        return saved["state"]

    def status(self) -> str | None:
        """The manifest's status ("running" or "complete"), or None before the first write."""
        return json.loads(self.manifest.read_text()).get("status") if self.manifest.exists() else None

    def write_manifest(self, start_row: int | None = None, **fields) -> None:
        """Merge `fields` into the manifest. With `start_row` (a run starting or resuming at that CSV row),
        also record the session: its command and the commit of the code that makes the rows from there on;
        `git_commit` stays the first session's."""
        previous = json.loads(self.manifest.read_text()) if self.manifest.exists() else {}
        manifest = {**previous, **fields, "versions": versions()}
        if start_row is not None:
            session = {"command": " ".join(["python -m minilib", *sys.argv[1:]]), "git_commit": git_commit(), "from_row": start_row}
            manifest["sessions"] = previous.get("sessions", []) + [session]
            manifest.setdefault("git_commit", session["git_commit"])
            manifest["command"] = session["command"]
        self.manifest.parent.mkdir(parents=True, exist_ok=True)
        self.manifest.write_text(json.dumps(manifest, indent=2, default=str) + "\n")
