"""A PPO run of a named experiment: the trainer, the rows it has logged and the experiment's own metrics.

It pickles whole (trainer, envs, reward module), which is what the command line checkpoints.
"""

from __future__ import annotations

import dataclasses
import time

from minilib.ppo import PPOTrainer


class PPORun:
    """Subclasses add their metrics to each row by overriding `metrics()`."""

    def __init__(self, config, trainer: PPOTrainer):
        self.config, self.trainer = config, trainer
        self.wall_seconds = 0.0

    @property
    def rows(self) -> list[dict]:
        """One row per PPO update, with the experiment's metrics (the trainer's history)."""
        return self.trainer.history

    @property
    def done(self) -> bool:
        return self.trainer.updates_done >= self.trainer.config.n_updates

    def extend(self, total_steps: int) -> None:
        """Let a finished or interrupted run go on to `total_steps` agent steps in all."""
        self.config = dataclasses.replace(self.config, total_steps=total_steps)
        self.trainer.config = dataclasses.replace(self.trainer.config, total_steps=total_steps)

    def metrics(self) -> dict:
        """The experiment's own numbers for the update just made."""
        return {}

    def summary(self) -> dict:
        """What the manifest records at the end of the run, beyond its length and time."""
        return {}

    def run_update(self) -> dict:
        """One PPO update, logged with the experiment's metrics."""
        start = time.perf_counter()
        row = self.trainer.run_update()
        row.update(self.metrics())
        self.wall_seconds += time.perf_counter() - start
        return row
