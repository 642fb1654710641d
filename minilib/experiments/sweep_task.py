"""A sweep's task: one `python -m minilib <experiment> ...` run as its own process with one torch thread.

A module of its own that imports no experiment (nor torch): a Ray worker imports the module of the function it is sent
before it runs it, and the run's process imports the experiments itself, so the worker need not import them first."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _die_with_the_task() -> None:
    """In the run's process, before it starts: be killed when the Ray worker that started it dies (Linux), so
    that a killed sweep leaves no run going on alone (a killed run loses no row: see store.py)."""
    if sys.platform == "linux":
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def run_in_its_own_process(argv: list[str]) -> tuple[int, str]:
    """One run as its own process with one torch thread: (its exit status, its last line of its own)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "minilib", *argv],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_die_with_the_task,
    )
    said = [line for line in done.stderr.splitlines() if line.startswith("python -m minilib") or "Error" in line]
    return done.returncode, said[-1] if said else ""
