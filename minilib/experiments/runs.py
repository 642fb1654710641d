"""The runs that the command line makes, checkpoints and resumes: one CSV row at a time.

A `ResumableRun` says how many rows it has made and will make, makes the next one, and can be extended;
`PPORun` is one for each PPO update of a named experiment (the trainer, the rows it has logged and the
experiment's own metrics); it pickles whole (trainer, envs, reward module).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass, field
from functools import partial
from typing import ClassVar

from tqdm.auto import tqdm

from minilib import budget, differentiable, ppo, rewards
from minilib.experiments import command
from minilib.nets import FORWARD_INITS
from minilib.ppo import EPISODE_END_TARGETS, PPOTrainer


@dataclass
class PPOExperimentConfig:
    """What every PPO experiment of the command line is set by (the noisy-TV maze, ALE Atari, MinAtar): the
    intrinsic reward, on fixed random features of the standardised observation, and PPO's settings of the
    budget. The defaults are the authors' sizes; `SIZES` holds each budget's departures from them.

    A field added here or in a subclass must default to what the committed runs did: their manifests lack
    it, and they stay complete only while it is at its default (`results.same_settings`), or it names in
    `UNRECORDED` what the runs made before it did."""

    SIZES: ClassVar[dict[str, dict]] = {"quick": {}, "course": {}, "paper": {}}
    # a field whose default differs from what the runs made before the field existed did: their value of it
    UNRECORDED: ClassVar[dict] = {"forward_init": "pytorch"}

    reward: str = "disagreement"  # one of rewards.REWARDS
    seed: int = 0
    total_steps: int = 100_000_000  # agent steps summed over the envs; the authors' 1e8
    feat_dim: int = 512  # width of the fixed random features phi (the authors' 512)
    k: int = 5  # ensemble members
    forward_hidden: int = 512  # width of each residual forward model (the authors' 512)
    forward_blocks: int = 4  # residual blocks of each forward model (the authors' 4)
    reward_lr: float = 1e-4  # Adam learning rate of the reward module (the authors', shared with PPO)
    forward_init: str = "glorot"  # the forward models' dense layers: the authors' Glorot-uniform (nets.FORWARD_INITS)
    ppo: dict = field(default_factory=dict)  # further PPOConfig overrides
    budget: str = "paper"  # sizes PPO's rollouts and policy (PPOConfig.for_budget)

    def __post_init__(self):
        if self.reward not in rewards.REWARDS:
            raise ValueError(f"unknown reward {self.reward!r}: choose one of {', '.join(sorted(rewards.REWARDS))}")
        if self.forward_init not in FORWARD_INITS:
            raise ValueError(f"unknown forward-model init {self.forward_init!r}: choose one of {', '.join(FORWARD_INITS)}")
        budget.validate(self.budget)
        self.ppo_config()  # a run shorter than one rollout is an error now, not after the set-up

    @classmethod
    def for_budget(cls, name: str | None = None, **overrides) -> "PPOExperimentConfig":
        """The config of budget `name` (default: the current one): its `SIZES`, then the overrides. Overrides of
        `ppo` are merged into the budget's PPO settings, not put in their place: ppo=dict(bf16=True) keeps the
        budget's policy and rollouts."""
        name = budget.resolve(name)
        sized = cls.SIZES[name]
        ppo_settings = {**sized.get("ppo", {}), **(overrides.get("ppo") or {})}
        return cls(**{**sized, "budget": name, **overrides, "ppo": ppo_settings})

    def ppo_settings(self) -> dict:
        """The PPOConfig fields that this experiment sets itself, beyond the length, seed and `ppo`."""
        return {}

    def ppo_config(self) -> ppo.PPOConfig:
        return ppo.PPOConfig.for_budget(
            self.budget, **{"total_steps": self.total_steps, "seed": self.seed, **self.ppo_settings(), **self.ppo}
        )

    @classmethod
    def add_flags(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--reward", choices=sorted(rewards.REWARDS), required=True)
        parser.add_argument("--seed", type=command.SEED, default=0)
        cls.add_length_flag(parser)

    @classmethod
    def add_length_flag(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--steps", type=command.RUN_LENGTH, default=None, help="agent steps in all (default: the budget's)"
        )

    @classmethod
    def length_from_flags(cls, flags: argparse.Namespace) -> dict:
        return command.given(flags, total_steps="steps")

    @classmethod
    def from_flags(cls, flags: argparse.Namespace, budget_name: str) -> "PPOExperimentConfig":
        return cls.for_budget(budget_name, **cls.settings_from_flags(flags))

    @classmethod
    def settings_from_flags(cls, flags: argparse.Namespace) -> dict:
        return {"reward": flags.reward, "seed": flags.seed, **cls.length_from_flags(flags)}


@dataclass
class GameExplorationConfig(PPOExperimentConfig):
    """What every "explore a game on intrinsic reward alone" experiment (ALE Atari, MinAtar) is set by; the
    game's score is never shown to the agent (ext_coef 0: no extrinsic value head), only logged."""

    GAME_HELP: ClassVar[str] = "the game"
    STICKY_HELP: ClassVar[str] = "sticky actions (--no-sticky: off)"  # each suite says how its sticky actions act

    game: str = ""  # set by each suite
    sticky: bool = True  # sticky actions (probability 0.25); False: the nearly deterministic game
    differentiable_coef: float = 0.0  # > 0: PPO plus the differentiable disagreement term (paper section 5.3 A)
    episode_end_target: str = "final"  # what the forward models predict where an episode ends (ppo.EPISODE_END_TARGETS)

    def __post_init__(self):
        if self.differentiable_coef and not differentiable.allows_term(rewards.REWARDS[self.reward]):
            raise ValueError(
                f"differentiable_coef needs a reward differentiable in the action alone "
                f"({', '.join(differentiable.TERM_REWARDS)}), got {self.reward!r}"
            )
        super().__post_init__()

    def ppo_settings(self) -> dict:
        return {"differentiable_coef": self.differentiable_coef, "episode_end_target": self.episode_end_target}

    @property
    def run_name(self) -> str:
        """The run's file name: game, reward, the differentiable term's weight where it is on, the episode-end target
        where it is the reset observation, sticky, seed."""
        differentiable_part = f"-differentiable{self.differentiable_coef:g}" if self.differentiable_coef else ""
        target_part = "-resettarget" if self.episode_end_target == "reset" else ""
        sticky_part = "sticky" if self.sticky else "nosticky"
        return f"{self.game.lower()}-{self.reward}{differentiable_part}{target_part}-{sticky_part}-seed{self.seed}"

    @classmethod
    def add_flags(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--game", required=True, help=cls.GAME_HELP)
        super().add_flags(parser)
        parser.add_argument(
            "--sticky",
            action=argparse.BooleanOptionalAction,
            default=True,
            help=cls.STICKY_HELP,
        )
        parser.add_argument(
            "--differentiable-coef",
            type=command.coefficient,
            default=0.0,
            help="weight of the differentiable disagreement term added to PPO's loss (at 1 its gradient on "
            "the policy has the surrogate's norm; default 0: PPO alone)",
        )
        parser.add_argument(
            "--episode-end-target",
            choices=EPISODE_END_TARGETS,
            default="final",
            help="what the forward models predict at an episode's last step: its final observation (default) or, "
            "as the authors' auto-reset does, the next episode's first",
        )

    @classmethod
    def settings_from_flags(cls, flags: argparse.Namespace) -> dict:
        return {
            **super().settings_from_flags(flags),
            "game": flags.game,
            "sticky": flags.sticky,
            "differentiable_coef": flags.differentiable_coef,
            "episode_end_target": flags.episode_end_target,
        }


def reward_builder(config, obs_shape: tuple[int, ...], n_actions: int):
    """The intrinsic reward of a PPO experiment's `config`, on fixed random features of the standardised
    observation: a function of the observation statistics, which PPOTrainer measures first."""
    return partial(
        rewards.make_on_random_features,
        config.reward,
        obs_shape,
        n_actions,
        feat_dim=config.feat_dim,
        k=config.k,
        hidden=config.forward_hidden,
        n_blocks=config.forward_blocks,
        lr=config.reward_lr,
        init=config.forward_init,
    )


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

    def arithmetic(self) -> dict:
        """How the run computes where a setting changes the rounding but not the method (a layout, a precision), for
        each session of the manifest: nothing where no such setting applies."""
        return {}

    def postfix(self, row: dict) -> dict:
        """What the progress bar shows of the row just made."""
        return {}

    def train(self, progress: bool = True, desc: str = "run") -> list[dict]:
        """Make the rest of the rows, in the notebook: the rows the command line writes, under a progress bar."""
        with tqdm(total=self.rows_total, initial=self.rows_done, desc=desc, unit="row", disable=not progress) as bar:
            while not self.done:
                bar.set_postfix(self.postfix(self.next_row()))
                bar.update(1)
        return self.rows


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

    def arithmetic(self) -> dict:
        """The policy CNN's layout and the networks' precision: the defaults that pay on the CPU at hand
        (`benchmarks/cleanrl_side_by_side.py`, `benchmarks/ppo_speed.py`), the same numbers either way up to rounding."""
        return {"channels_last": self.trainer.config.channels_last, "bf16": self.trainer.config.bf16}

    def metrics(self) -> dict:
        """The experiment's own numbers for the update just made."""
        return {}

    def postfix(self, row: dict) -> dict:
        return {"steps": row["steps"], "sps": int(row["steps_per_second"])}

    def next_row(self) -> dict:
        """One PPO update, logged with the experiment's metrics."""
        start = time.perf_counter()
        row = self.trainer.run_update()
        row.update(self.metrics())
        self.wall_seconds += time.perf_counter() - start
        return row
