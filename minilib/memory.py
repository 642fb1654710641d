"""The C allocator told to keep and reuse the memory PyTorch frees, where it is glibc's (Linux).

As glibc comes, it maps blocks as large as a PPO minibatch of 256 Atari stacks (29 MB in float32) afresh and unmaps
or trims them when they are freed, so each such tensor arrives as fresh pages that the kernel faults in and zeroes,
on every minibatch. `benchmarks/ppo_speed.py` measures what keeping them gives (its "before" runs glibc as it comes).
The price: the process keeps its peak memory until it ends. PyTorch's CPU tuning guide gets the same by preloading
jemalloc or tcmalloc.
"""

from __future__ import annotations

import ctypes
import functools
import sys

# mallopt's parameters (glibc's malloc.h)
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
HEAP_UP_TO = 32 * 2**20  # blocks up to this size from the heap: the largest M_MMAP_THRESHOLD glibc takes on 64-bit Linux
NEVER_TRIM = 2**31 - 1
TOP_PAD = 64 * 2**20  # what the heap grows by when it must grow: fewer, larger steps


@functools.cache
def glibc() -> ctypes.CDLL | None:
    """The process's C library where it is glibc, else None (macOS, Windows, musl)."""
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL(None)  # the C library the process already has loaded
    return libc if hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt") else None


def keep_freed_memory() -> bool:
    """Set glibc's allocator to reuse freed memory: blocks up to 32 MB from the heap, the heap never trimmed. It
    applies to the whole process and every allocation after the call, and changes no number. True where all three
    settings took; False where the C library is not glibc, or glibc refused one (each is tried)."""
    libc = glibc()
    if libc is None:
        return False
    accepted = [
        libc.mallopt(parameter, value)
        for parameter, value in ((M_MMAP_THRESHOLD, HEAP_UP_TO), (M_TRIM_THRESHOLD, NEVER_TRIM), (M_TOP_PAD, TOP_PAD))
    ]
    return all(result == 1 for result in accepted)
