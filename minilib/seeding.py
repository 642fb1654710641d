"""Seeds and devices: one call makes a run repeatable; one call picks where tensors live."""

from __future__ import annotations

import random

import numpy as np
import torch

DEVICES = ("auto", "cpu", "cuda")
SEED_BOUND = 2**31  # environment seeds below this: ALE takes a signed 32-bit seed


MAX_SEED = 2**64 - 1  # the largest seed torch.manual_seed takes


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, NumPy and torch; return a NumPy generator seeded the same way."""
    if not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"seed must be a whole number from 0 to {MAX_SEED}, got {seed!r}")
    random.seed(int(seed))
    np.random.seed(int(seed) % 2**32)
    torch.manual_seed(int(seed))
    return np.random.default_rng(int(seed))


def derived_seeds(seed: int, n: int, *stream: int | str) -> list[int]:
    """`n` environment seeds for one stream of a run (e.g. `"training"`, or `"tables", 3` on the third resume),
    hashed from (seed, *stream) by NumPy's SeedSequence.

    Consecutive seeds s, ..., s + n - 1 (what a vector env does with `reset(seed=s)`) would let runs with seeds
    0 and 1 share n - 1 of their environments' streams; hashed ones share none, across runs or streams.
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    words = [int.from_bytes(part.encode(), "little") if isinstance(part, str) else int(part) for part in stream]
    state = np.random.SeedSequence([int(seed), *words]).generate_state(n, dtype=np.uint64)
    return [int(s % SEED_BOUND) for s in state]


def device(name: str = "auto") -> torch.device:
    """`auto` picks CUDA where present, else the CPU; `cpu` and `cuda` ask for one."""
    if name not in DEVICES:
        raise ValueError(f"unknown device {name!r}: choose one of {', '.join(DEVICES)}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was asked for but torch sees no CUDA device; use 'auto' or 'cpu'")
    return torch.device(name)


def has_fast_bf16() -> bool:
    """Whether this CPU computes bfloat16 in hardware (AVX512-BF16 or AMX), where `PPOConfig.bf16` can pay on the
    CPU (a statement about the CPU only; on CUDA bf16 is fast from the Ampere GPUs on)."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            flags = cpuinfo.read()
    except OSError:
        return False
    return torch.backends.cpu.get_cpu_capability() == "AVX512" and ("avx512_bf16" in flags or "amx_bf16" in flags)
