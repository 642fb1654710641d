"""A run's manifest: the JSON beside its rows that says how they were made.

It records the run's settings (`config`), its seed, its status ("running", then "complete" with the rows it ended
with and their checksum), the versions of the libraries, and one session for each start or resume: its command, the
commit of the code that made the rows from there on, the torch threads, how torch's OpenMP threads wait, and the
arithmetic (the CPU's vector capability, the layout and precision). A manifest is replaced whole on every write; one
that is not a JSON object of that shape is refused in one line naming it.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import torch

import minilib
from minilib.experiments import files
from minilib.experiments.files import RunRefused

ROOT = Path(__file__).resolve().parents[2]

_JSON_KINDS = {dict: "an object", list: "an array", str: "a string", bool: "true or false", type(None): "null"}


def git_commit() -> str:
    """HEAD's hash, with "-dirty" when minilib/ differs from it (the code that runs is not exactly HEAD's)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "status", "--porcelain", "--", "minilib"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if changed.strip() else "")


def versions() -> dict[str, str]:
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
    }


class ManifestFile:
    """The manifest of one run, at `path`."""

    def __init__(self, path: Path):
        self.path = path

    def read(self) -> dict:
        """The manifest: a JSON object whose `config` (where present) is an object and `sessions` a list."""
        if not files.present(self.path):
            return {}
        with files.reading(self.path):
            text = self.path.read_text()
        try:
            manifest = json.loads(text)
        except json.JSONDecodeError as error:
            raise RunRefused(f"{self.path} is not valid JSON ({error}); restore it from git or pass --restart") from None
        except RecursionError:  # valid JSON, nested deeper than the parser's recursion goes: no manifest written here
            raise RunRefused(
                f"{self.path} is nested too deeply to be read (RecursionError); restore it from git or pass --restart"
            ) from None
        expected = {"the manifest": (manifest, dict)}
        if isinstance(manifest, dict):
            expected |= {
                f'its "{name}"': (manifest[name], kind)
                for name, kind in (("config", dict), ("sessions", list))
                if name in manifest
            }
        for what, (value, kind) in expected.items():
            if not isinstance(value, kind):
                raise RunRefused(
                    f"{self.path}: {what} is {_JSON_KINDS.get(type(value), 'a number')} where {_JSON_KINDS[kind]} "
                    "belongs; restore it from git or pass --restart"
                )
        return manifest

    def status(self) -> str | None:
        """The run's status ("running" or "complete"), or None before the first write."""
        return self.read().get("status")

    def write(
        self, start_row: int | None = None, resumed: str | None = None, arithmetic: dict | None = None, **fields
    ) -> None:
        """Merge `fields` into the manifest. With `start_row` (a run starting or resuming at that CSV row),
        also record the session: its command, the commit of the code that makes the rows from there on, the CPU's
        vector capability and the run's `arithmetic` (its layout and precision) and, for a resume, how it differs
        from an unbroken run (`resumed`); `git_commit` stays the first session's."""
        previous = self.read()
        manifest = {**previous, **fields, "versions": versions()}
        if start_row is not None:
            session = {
                "command": " ".join(["python -m minilib", *sys.argv[1:]]),
                "git_commit": git_commit(),
                "from_row": start_row,
                # a run resumed under another thread count goes on with other rounding: not bit for bit
                "torch_threads": torch.get_num_threads(),
                "openmp_waiting": minilib.OPENMP_WAITING,  # how torch's waiting threads wait (minilib's docstring)
                "arithmetic": {"cpu_capability": torch.backends.cpu.get_cpu_capability(), **(arithmetic or {})},
            }
            if start_row and resumed:
                session["resumed"] = resumed
            manifest["sessions"] = previous.get("sessions", []) + [session]
            manifest.setdefault("git_commit", session["git_commit"])
            manifest["command"] = session["command"]
        files.replace_whole(self.path, (json.dumps(manifest, indent=2, default=str) + "\n").encode())
