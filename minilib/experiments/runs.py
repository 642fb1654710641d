"""The runs that the command line makes, checkpoints and resumes: one CSV row at a time.

A `ResumableRun` says how many rows it has made and will make, makes the next one, and can be extended;
`PPORun` is one for each PPO update of a named experiment (the trainer, the rows it has logged and the
experiment's own metrics); it pickles whole (trainer, envs, reward module).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from functools import partial

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from minilib import budget, rewards
from minilib.experiments.results import complete_runs
from minilib.ppo import PPOTrainer
from minilib.seeding import derived_seeds


@dataclass
class GameExplorationConfig:
    """What every "explore a game on intrinsic reward alone" experiment (ALE Atari, MinAtar) is set by; the
    game's score is never shown to the agent (ext_coef 0: no extrinsic value head), only logged."""

    reward: str = "disagreement"  # one of rewards.REWARDS
    sticky: bool = True  # sticky actions (probability 0.25); False: the nearly deterministic game
    seed: int = 0
    total_steps: int = 100_000_000  # agent steps summed over the envs; the reference's 1e8
    feat_dim: int = 512  # width of the fixed random features phi (the reference's 512)
    k: int = 5  # ensemble members
    forward_hidden: int = 512  # width of each residual forward model (the reference's 512)
    forward_blocks: int = 4  # residual blocks of each forward model (the reference's 4)
    reward_lr: float = 1e-4  # Adam learning rate of the reward module (the reference's, shared with PPO)
    ppo: dict = field(default_factory=dict)  # further PPOConfig overrides
    budget: str = "paper"  # sizes PPO's rollouts and policy (PPOConfig.for_budget)
    differentiable_coef: float = 0.0  # > 0: PPO plus the differentiable disagreement term (paper section 5.3 A)

    @classmethod
    def from_sizes(cls, name: str, sized: dict, overrides: dict) -> "GameExplorationConfig":
        """The config of budget `name`: its sizes, then the overrides. Overrides of `ppo` are merged into the
        budget's PPO settings, not put in their place: ppo=dict(bf16=True) keeps the budget's policy and rollouts."""
        ppo_settings = {**sized.get("ppo", {}), **(overrides.get("ppo") or {})}
        return cls(**{**sized, "budget": name, **overrides, "ppo": ppo_settings})

    @property
    def run_name(self) -> str:
        """The run's file name: game, reward, the differentiable term's weight where it is on, sticky, seed."""
        differentiable = f"-differentiable{self.differentiable_coef:g}" if self.differentiable_coef else ""
        return f"{self.game.lower()}-{self.reward}{differentiable}-{'sticky' if self.sticky else 'nosticky'}-seed{self.seed}"


def check_ppo_experiment(config) -> None:
    """What every PPO experiment's config must hold: a known reward and budget, and at least one rollout; on a
    game, the differentiable term only beside the disagreement reward (the one that does not need the next state)."""
    if config.reward not in rewards.REWARDS:
        raise ValueError(f"unknown reward {config.reward!r}: choose one of {', '.join(sorted(rewards.REWARDS))}")
    if getattr(config, "differentiable_coef", 0.0) and config.reward != "disagreement":
        raise ValueError(f"differentiable_coef needs reward 'disagreement' (it does not depend on the next state), got {config.reward!r}")
    budget.validate(config.budget)
    config.ppo_config()  # a run shorter than one rollout is an error now, not after the set-up


def load_game_runs(experiment: str, results_dir=None, budget: str = "course", differentiable_coef: float = 0.0,
                   games: tuple[str, ...] | None = None, seeds: tuple[int, ...] | None = None) -> dict[tuple[str, str, bool, int], tuple[list[dict], dict]]:
    """The complete runs of `python -m minilib --budget <budget> <experiment>` (atari or minatar) made with this
    weight of the differentiable term (0: PPO alone), of `games` and `seeds` (all by default):
    (game, reward, sticky, seed) -> (CSV rows, manifest)."""
    runs = {}
    for rows, manifest in complete_runs(experiment, results_dir, budget).values():
        config = manifest["config"]
        if (config.get("differentiable_coef", 0.0) != differentiable_coef or (games and config["game"] not in games)
                or (seeds and config["seed"] not in seeds)):
            continue
        runs[(config["game"], config["reward"], config["sticky"], config["seed"])] = (rows, manifest)
    return runs


def reward_builder(config, obs_shape: tuple[int, ...], n_actions: int):
    """The intrinsic reward of a PPO experiment's `config`, on fixed random features of the standardised
    observation: a function of the observation statistics, which PPOTrainer measures first."""
    return partial(rewards.make_on_random_features, config.reward, obs_shape, n_actions, feat_dim=config.feat_dim,
                   k=config.k, hidden=config.forward_hidden, n_blocks=config.forward_blocks, lr=config.reward_lr)


def random_agent_scores(envs: gym.vector.VectorEnv, seed: int) -> np.ndarray:
    """The score of the first whole episode of a uniformly random policy in each env of `envs`: the floor that an
    exploring agent should rise above (one episode each, so that short ones are not overcounted)."""
    n = envs.num_envs
    envs.reset(seed=derived_seeds(seed, n, "random_agent"))
    rng = np.random.default_rng(seed)
    running, scores = np.zeros(n), np.full(n, np.nan)
    while np.isnan(scores).any():
        _, reward, terminated, truncated, _ = envs.step(rng.integers(envs.single_action_space.n, size=n))
        running += reward
        first_end = (terminated | truncated) & np.isnan(scores)
        scores[first_end] = running[first_end]
    return scores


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
