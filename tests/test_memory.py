import subprocess
import sys

import pytest

from minilib.memory import glibc

# in a fresh process: three blocks of a PPO minibatch's size (256 Atari stacks in float32) taken from the C
# allocator, written and freed together, four rounds; prints the minor page faults (pages the kernel had to hand
# over and zero) of rounds 3 and 4, once the heap has grown to hold them
FAULTS_OF_FREED_MINIBATCHES = """
import ctypes, resource, sys
from minilib.memory import glibc, keep_freed_memory
if sys.argv[1] == "kept":
    assert keep_freed_memory()
libc = glibc()
libc.malloc.restype, libc.malloc.argtypes, libc.free.argtypes = ctypes.c_void_p, [ctypes.c_size_t], [ctypes.c_void_p]
libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
size = 256 * 4 * 84 * 84 * 4
faults = []
for _ in range(4):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    blocks = [libc.malloc(size) for _ in range(3)]
    for block in blocks:
        libc.memset(block, 1, size)
    for block in blocks:
        libc.free(block)
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(sum(faults[2:]))
"""


def faults_of_rounds_3_and_4(allocator: str) -> int:
    run = subprocess.run(
        [sys.executable, "-c", FAULTS_OF_FREED_MINIBATCHES, allocator], capture_output=True, text=True, check=True
    )
    return int(run.stdout.split()[-1])


@pytest.mark.skipif(
    glibc() is None, reason="the C library is not glibc: it keeps its own allocator, and there is nothing to set"
)
def test_with_freed_memory_kept_freed_minibatches_are_reused_instead_of_trimmed_and_faulted_in_again():
    block_pages = 256 * 4 * 84 * 84 * 4 // 4096
    # as glibc comes, the freed heap top (3 blocks) is above its trim threshold (twice the largest freed block):
    # it goes back to the kernel every round and is faulted in again
    assert faults_of_rounds_3_and_4("as-it-comes") > 2 * block_pages
    assert faults_of_rounds_3_and_4("kept") < block_pages / 100  # kept: the same pages, every round
