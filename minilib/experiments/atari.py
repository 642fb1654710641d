"""PPO on Atari driven by intrinsic reward alone (paper sections 5.1 and 5.2 C).

The game's score is never shown to the agent (ext_coef 0, so the agent has no extrinsic value head either):
it is logged only, to measure exploration.
Every reward works on fixed random features of the reference CNN at every budget; the forward models are
the reference's residual nets at the paper budget and narrower below it, and below the paper budget the
policy's CNN is Mnih et al. 2013's smaller one (a third of the reference's multiply-adds: PPO's update over
the policy is the largest cost of a CPU run).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from minilib import ppo
from minilib.envs.atari import FRAME_SKIP, NOOP_MAX, STICKY_PROBABILITY, AtariVector, atari_id
from minilib.experiments import command, random_agent
from minilib.experiments.runs import GameExplorationConfig, PPORun, reward_builder
from minilib.nets import DQN_2013_CONV
from minilib.seeding import derived_seeds


@dataclass
class AtariConfig(GameExplorationConfig):
    """One exploring agent on one game (sticky: 0.25 per raw frame; an agent step is 4 frames);
    `for_budget` gives the quick, course and paper sizes."""

    SIZES: ClassVar[dict[str, dict]] = {
        "quick": dict(
            total_steps=1_024, feat_dim=128, forward_hidden=64, forward_blocks=1, reward_lr=5e-4, ppo=dict(conv=DQN_2013_CONV)
        ),
        "course": dict(total_steps=65_536, forward_hidden=256, forward_blocks=2, reward_lr=3e-4, ppo=dict(conv=DQN_2013_CONV)),
        "paper": {},
    }
    GAME_HELP: ClassVar[str] = "an Atari game that ships with ale-py, e.g. Breakout, Pong"
    STICKY_HELP: ClassVar[str] = (
        f"sticky actions: the previous action repeated with probability {STICKY_PROBABILITY} on each raw frame, "
        f"{FRAME_SKIP} to an agent step (--no-sticky: none, and up to {NOOP_MAX} no-ops start each episode)"
    )
    UNRECORDED: ClassVar[dict] = {**GameExplorationConfig.UNRECORDED, "noop_starts": False}

    game: str = "Breakout"  # any game that ships with ale-py
    noop_starts: bool = True  # up to 30 random no-ops start each episode where sticky actions are off (the authors')

    def __post_init__(self):
        self.game = atari_id(self.game).removeprefix("ALE/").removesuffix("-v5")  # Breakout, breakout, ALE/Breakout-v5
        super().__post_init__()

    @property
    def frames(self) -> int:
        return self.total_steps * FRAME_SKIP

    @classmethod
    def add_length_flag(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--frames",
            type=command.RUN_LENGTH,
            default=None,
            help="raw frames in all, 4 per agent step (default: the budget's)",
        )

    @classmethod
    def length_from_flags(cls, flags: argparse.Namespace) -> dict:
        return {"total_steps": flags.frames // FRAME_SKIP} if flags.frames is not None else {}


class AtariRun(PPORun):
    """A PPO agent on one game, its envs ale-py's threaded vector env; rows also count raw frames.

    Loaded from a checkpoint, the emulators are new (they do not pickle), so every env starts a new
    episode; the score of the episodes under way at the checkpoint is not logged.
    """

    RESUMED = "new emulators, reset from the run's seed and its update count: the rows from here differ from an unbroken run's"

    def __init__(self, config: AtariConfig):
        ppo_config = config.ppo_config()
        envs = AtariVector(config.game, ppo_config.n_envs, config.sticky, noop_starts=config.noop_starts)
        obs_shape, n_actions = envs.single_observation_space.shape, envs.single_action_space.n
        super().__init__(config, ppo.PPOTrainer(envs, ppo_config, reward_builder(config, obs_shape, n_actions)))

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.trainer.obs, _ = self.trainer.envs.reset(
            seed=derived_seeds(self.config.seed, self.trainer.config.n_envs, "resume", self.trainer.updates_done)
        )
        self.trainer.running_return[:] = 0.0

    def metrics(self) -> dict:
        return {"frames": self.trainer.steps_done * FRAME_SKIP}


def random_agent_returns(game: str, sticky: bool = True, n_episodes: int = 32, seed: int = 0) -> np.ndarray:
    """A uniformly random policy's score in `n_episodes` whole episodes: the committed run of `make
    random-agent-results` where there is one, else played now (`random_agent.returns`)."""
    return random_agent.returns("atari", game, sticky, STICKY_PROBABILITY, n_episodes, seed)


# seeds 2-4: the runs of seeds 0 and 1 in data/results/atari/ were made before the fidelity fixes, and are kept
ATARI_SEEDS, ENDURO_SEEDS = (2, 3, 4), (1, 2)
ATARI_RUNS = [
    (g, r, sticky, s)
    for g in ("Breakout", "Pong")
    for sticky in ("--sticky", "--no-sticky")
    for r in ("disagreement", "prediction_error")
    for s in ATARI_SEEDS
] + [("Breakout", r, "--sticky", s) for r in ("icm", "dropout_disagreement") for s in ATARI_SEEDS]

# the grids of runs that `python -m minilib sweep <grid>` makes (the Makefile's targets)
GRIDS: dict[str, list[list[str]]] = {
    # notebook 03: the ALE runs, Breakout and Pong x sticky on/off x both rewards, and ICM and dropout disagreement on
    # sticky Breakout, seeds 2-4 (the Makefile adds --frames)
    "atari": [["atari", "--game", g, "--reward", r, sticky, "--seed", str(s)] for g, r, sticky, s in ATARI_RUNS],
    # notebook 06: the paper's Enduro experiment, PPO on disagreement alone and with the differentiable term
    "enduro": [
        ["atari", "--game", "Enduro", "--reward", "disagreement", "--sticky", "--seed", str(s), "--differentiable-coef", c]
        for c in ("0", "1")
        for s in ENDURO_SEEDS
    ],
}

EXPERIMENT = command.Experiment(
    "atari",
    AtariConfig,
    AtariRun,
    help="PPO with one intrinsic reward alone on an Atari game; the score is logged, never rewarded",
    grids=GRIDS,
)
