import subprocess
import sys

import pytest

from minilib.memory import keep_freed_memory

# in a fresh process: a block of a PPO minibatch's size (256 Atari stacks in float32) taken from the C allocator,
# written, freed, four times; the minor page faults of the second to the fourth (pages the kernel had to hand
# over and zero), with the allocator as glibc comes and with freed memory kept
FAULTS_OF_A_FREED_MINIBATCH = """
import ctypes, resource, sys
from minilib.memory import keep_freed_memory
if sys.argv[1] == "kept":
    assert keep_freed_memory()
libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype, libc.malloc.argtypes, libc.free.argtypes = ctypes.c_void_p, [ctypes.c_size_t], [ctypes.c_void_p]
libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
size = 256 * 4 * 84 * 84 * 4
faults = []
for _ in range(4):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    block = libc.malloc(size)
    libc.memset(block, 1, size)
    libc.free(block)
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(sum(faults[1:]))
"""


def faults_after_the_first(allocator: str) -> int:
    run = subprocess.run([sys.executable, "-c", FAULTS_OF_A_FREED_MINIBATCH, allocator], capture_output=True, text=True, check=True)
    return int(run.stdout.split()[-1])


def test_with_freed_memory_kept_a_minibatch_sized_block_is_reused_instead_of_mapped_afresh():
    if not keep_freed_memory():
        pytest.skip("the C library is not glibc: it keeps its own allocator, and there is nothing to set")
    block_pages = 256 * 4 * 84 * 84 * 4 // 4096
    assert faults_after_the_first("as-it-comes") > block_pages / 2  # glibc maps a block this large afresh at least once more
    assert faults_after_the_first("kept") < block_pages / 100  # kept: the same pages, every time
