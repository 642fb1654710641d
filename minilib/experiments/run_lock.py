"""A run's lock: one process at a time makes a run's rows.

Two lock files, one beside the results and one beside the checkpoint, so that two processes on one run are refused
whichever of the two folders they share (with other --checkpoints-dir a second process would append the same rows
again); one lock file where both folders are one. A lock is a file that anyone can delete: before each row the holder
checks that the files it locked are still those at their names (`refuse_unless_still_held`), since a second process
would otherwise take a new lock and run the same run beside it.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from minilib.experiments import files
from minilib.experiments.files import RunRefused


class RunLock:
    """The exclusive lock of the run whose CSV is `csv` and whose checkpoint is `checkpoint`."""

    def __init__(self, csv: Path, checkpoint: Path):
        self.csv, self.run = csv, csv.stem
        beside_results, beside_checkpoint = csv.with_suffix(".lock"), checkpoint.with_suffix(".lock")
        # one lock where both are in one folder, however it is spelled (a second flock of the same file, through
        # another descriptor, would refuse this very process)
        one_folder = beside_results.resolve() == beside_checkpoint.resolve()
        self.lock_files = (beside_results,) if one_folder else (beside_results, beside_checkpoint)
        self._held: dict[Path, tuple[int, int]] = {}  # each lock file this process holds: the file it locked

    @contextlib.contextmanager
    def hold(self):
        """Hold every lock file while the block runs; a second process is refused in one line naming the file."""
        for path in self.lock_files:  # before any is opened
            files.present(path)
        with contextlib.ExitStack() as held:
            for lock_file in self.lock_files:
                with files.writing(lock_file):
                    handle = held.enter_context(lock_file.open("w"))
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise RunRefused(
                        f"{self.run} is being run by another process (it holds {lock_file}); "
                        "wait for it, or stop it and run this command again"
                    ) from None
                held.callback(self._held.pop, lock_file)
                self._held[lock_file] = files.identity(os.fstat(handle.fileno()))
            yield

    def refuse_unless_still_held(self) -> None:
        """Stop before a write if a lock file this process holds was deleted or replaced since it was taken."""
        for lock_file, identity in self._held.items():
            try:
                now = files.identity(lock_file.stat())
            except FileNotFoundError:
                now = None
            if now != identity:
                raise RunRefused(
                    f"{lock_file} was {'deleted' if now is None else 'replaced'} while {self.run} ran, so another "
                    f"process may be running it: this one stops before its next row (rows so far kept in {self.csv}); "
                    "run the same command again once no other process runs it"
                )
