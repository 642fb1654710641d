"""The C allocator told to keep and reuse the memory PyTorch frees, where it is glibc's (Linux).

A PPO minibatch of 256 Atari stacks is 29 MB in float32. As glibc comes, it serves blocks that large with a
fresh mmap and unmaps them when they are freed (or trims them off the top of its heap), so tensors of that size
arrive as untouched pages the kernel has to fault in and zero: one ALE update at the course sizes faulted in
620,000-720,000 pages (2.5-2.8 GB) in a measured run, against 0-85,000 with freed memory kept. Kept, blocks up
to 32 MB come from the heap and the heap is never trimmed, so freed memory is reused at once. Measured on ALE
Breakout at the course sizes, fp32, each in a process of its own taken in turn: the update 1.19x faster
(benchmarks/ppo_speed.py). Blocks above 32 MB (the reward encoder's chunks of 512 stacks) are still mapped
afresh: glibc takes no larger threshold. The price: the process keeps its peak memory until it ends (about 7%
more at the course sizes). This is what PyTorch's CPU tuning guide gets by preloading jemalloc or tcmalloc, with
nothing to install.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

# mallopt's parameters (glibc's malloc.h)
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
HEAP_UP_TO = 32 * 2**20  # the largest M_MMAP_THRESHOLD glibc accepts on 64-bit Linux
NEVER_TRIM = 2**31 - 1
TOP_PAD = 64 * 2**20  # what the heap grows by when it must grow: fewer, larger steps


def keep_freed_memory() -> bool:
    """Set glibc's allocator to reuse freed memory (the module's docstring says why); it applies to the whole
    process and to every allocation after the call, and changes no number. True where it took effect; False
    where the C library is not glibc (macOS, Windows, musl), which keep their own allocator."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.gnu_get_libc_version.restype = ctypes.c_char_p
        libc.gnu_get_libc_version()
    except (OSError, AttributeError):  # not glibc
        return False
    settings = ((M_MMAP_THRESHOLD, HEAP_UP_TO), (M_TRIM_THRESHOLD, NEVER_TRIM), (M_TOP_PAD, TOP_PAD))
    return all(libc.mallopt(parameter, value) == 1 for parameter, value in settings)
