"""The runs that the command line makes, checkpoints and resumes: one CSV row at a time.

A `ResumableRun` says how many rows it has made and will make, makes the next one, and can be extended;
`PPORun` is one for each PPO update of a named experiment (the trainer, the rows it has logged and the
experiment's own metrics); it pickles whole (trainer, envs, reward module).
"""

from __future__ import annotations

import dataclasses
import time

from minilib.ppo import PPOTrainer


class ResumableRun:
    """What `python -m minilib` needs of a run: `config` (a dataclass whose `LENGTH` field is the run's
    length), `rows`, `rows_total`, `next_row()`, `wall_seconds`, `summary()` and `length()`; `RESUMED` says
    how a run loaded from its checkpoint goes on other than an unbroken run would (None: it goes on alike)."""

    LENGTH: str
    RESUMED: str | None = None  # how a resumed run differs from an unbroken one, if it does (for the manifest)

    @property
    def rows_done(self) -> int:
        return len(self.rows)

    @property
    def done(self) -> bool:
        return self.rows_done >= self.rows_total

    def extend(self, length: int) -> None:
        """Let a finished or interrupted run go on to `length` (of its `LENGTH` field) in all."""
        self.config = dataclasses.replace(self.config, **{self.LENGTH: length})

    def summary(self) -> dict:
        """What the manifest records at the end of the run, beyond its length and time."""
        return {}


class PPORun(ResumableRun):
    """One row per PPO update; subclasses add their metrics to each row by overriding `metrics()`."""

    LENGTH = "total_steps"

    def __init__(self, config, trainer: PPOTrainer):
        self.config, self.trainer = config, trainer
        self.wall_seconds = 0.0

    @property
    def rows(self) -> list[dict]:
        """One row per PPO update, with the experiment's metrics (the trainer's history)."""
        return self.trainer.history

    @property
    def rows_done(self) -> int:
        return self.trainer.updates_done

    @property
    def rows_total(self) -> int:
        return self.trainer.config.n_updates

    def extend(self, total_steps: int) -> None:
        super().extend(total_steps)
        self.trainer.config = dataclasses.replace(self.trainer.config, total_steps=total_steps)

    def length(self) -> dict:
        """How long the run was, for the manifest."""
        return {"steps": self.trainer.steps_done, "updates": self.trainer.updates_done}

    def metrics(self) -> dict:
        """The experiment's own numbers for the update just made."""
        return {}

    def next_row(self) -> dict:
        """One PPO update, logged with the experiment's metrics."""
        start = time.perf_counter()
        row = self.trainer.run_update()
        row.update(self.metrics())
        self.wall_seconds += time.perf_counter() - start
        return row
