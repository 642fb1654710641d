"""Which distinct states a run has visited: a stable 64-bit digest of each observation's bytes, kept in a set.

MinAtar's observation is the whole game state (a boolean grid), so its distinct observations are its distinct
states; on ALE a frame stack is nearly always new, and the count says little. The digest is blake2b, not Python's
`hash`, which is salted per process: a run resumed in a new process must count the states it saw before.
"""

from __future__ import annotations

import hashlib

import numpy as np


def state_digests(observations: np.ndarray) -> np.ndarray:
    """One 64-bit digest per observation of a batch [B, ...]: equal observations give equal digests."""
    flat = np.ascontiguousarray(observations).reshape(len(observations), -1)
    return np.array(
        [int.from_bytes(hashlib.blake2b(row.tobytes(), digest_size=8).digest(), "little") for row in flat], dtype=np.uint64
    )


class StateVisits:
    """The distinct states of every batch it is shown, in all: `add(observations)` returns how many of the batch's
    distinct states are new."""

    def __init__(self):
        self.seen: set[int] = set()

    def add(self, observations: np.ndarray) -> dict[str, int]:
        """Count the batch [B, ...]: its distinct states, those never seen before it, and all seen so far."""
        batch = set(state_digests(observations).tolist())
        new = batch - self.seen
        self.seen |= new
        return {"distinct_states": len(batch), "new_states": len(new), "states_seen": len(self.seen)}
