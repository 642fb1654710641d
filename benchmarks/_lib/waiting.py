"""How torch's OpenMP threads wait in a benchmark's process: libgomp reads OMP_WAIT_POLICY and GOMP_SPINCOUNT once,
when torch loads it, so each waiting is measured in a process started with it (minilib.OPENMP_WAITING names them)."""

import os

import minilib

SHORT_SPIN = {"GOMP_SPINCOUNT": "1000"}  # a spin across the gaps between parallel regions; {}: libgomp's own


def environment(waiting: dict[str, str]) -> dict[str, str]:
    """This process's environment with `waiting` in place of whatever OpenMP waiting it holds."""
    return {key: value for key, value in os.environ.items() if key not in minilib.OPENMP_WAITING} | waiting
