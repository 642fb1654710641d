"""Writes a benchmark's results, with the machine, the commit and the command, to benchmarks/results/<script>.json.

Each run overwrites only its own script's file: a re-measurement, whose history git keeps.
"""

import json
import os
import platform
import shlex
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import torch

BENCHMARKS = Path(__file__).resolve().parents[1]
REPO = BENCHMARKS.parent
RESULTS = BENCHMARKS / "results"
SPEED_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")  # the CPU flags that the speeds depend on
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")  # shown in the command when set


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()


def git_commit() -> str:
    """HEAD's commit, with "-dirty" when minilib/ or benchmarks/ (its results aside) differ from it; "unknown" without git."""
    try:
        commit = _git("rev-parse", "HEAD")
        changed = _git("status", "--porcelain", "--", "minilib", "benchmarks", ":(exclude)benchmarks/results")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if changed else "")


def machine() -> dict:
    """The CPU model, its cores and speed-relevant flags, torch's version and threads, the Python version."""
    model, flags = platform.processor(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
    except OSError:
        pass
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "cpu_flags": [flag for flag in SPEED_FLAGS if flag in flags],
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "python": platform.python_version(),
    }


def command() -> str:
    """The command that ran this process, as typed (interpreter and arguments), after the thread variables set."""
    variables = [f"{name}={shlex.quote(os.environ[name])}" for name in THREAD_VARIABLES if name in os.environ]
    return " ".join(variables + [shlex.join(sys.orig_argv)])


def write_results(script: str, results: dict, settings: dict) -> Path:
    """Writes `results` (the script's medians and ratios) and `settings` of the benchmark `script` (its __file__),
    with the date, commit, machine and command, to benchmarks/results/<script's name>.json; returns that path."""
    name = Path(script).stem
    record = {
        "script": f"benchmarks/{name}.py",
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "commit": git_commit(),
        "command": command(),
        "machine": machine(),
        "settings": settings,
        "results": results,
    }
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(record, indent=2, default=lambda value: value.item()) + "\n")  # .item(): numpy's numbers
    print(f"results written to {path.relative_to(REPO)}")
    return path
