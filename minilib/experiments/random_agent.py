"""A uniformly random policy's score on a game: the floor that an exploring agent should rise above.

Notebooks 03, 06, 09 and 10 and the synthesis read a game's floor from a random agent's whole episodes, dozens of
them on ALE and MinAtar, which take a minute of emulation a process: `python -m minilib random_agent` makes them
once, with its command, seed, commit and versions beside the scores (`make random-agent-results`), and
`returns` reads them back. Settings that no committed run has (a sticky probability a notebook changed, another
number of episodes) are played on the spot, with the same numbers a run of them would give.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass
from functools import partial

import gymnasium as gym
import numpy as np

from minilib.envs import atari, minatar
from minilib.envs.atari import AtariVector, atari_id
from minilib.envs.minatar import make_minatar, minatar_game
from minilib.envs.vector import make_vector_env
from minilib.experiments import command
from minilib.experiments.finished import read_runs
from minilib.experiments.runs import ResumableRun
from minilib.seeding import derived_seeds

SUITES = ("atari", "minatar")
EPISODES = {"atari": 32, "minatar": 64}  # each suite's default: as many as notebook 03 plays at the course budget
# where sticky, each suite's probability of a sticky action: ALE's on each raw frame, MinAtar's on each agent step
STICKY_PROBABILITIES = {"atari": atari.STICKY_PROBABILITY, "minatar": minatar.STICKY_PROBABILITY}


@dataclass
class RandomAgentConfig:
    """A uniformly random policy's first whole episode in each of `episodes` envs of one game (`random_agent_scores`)."""

    suite: str = "minatar"  # one of SUITES
    game: str = "breakout"
    sticky: bool = True
    sticky_probability: float = 0.25  # what `sticky` meant when the run was made (each suite's, where sticky)
    episodes: int = 64
    seed: int = 0

    def __post_init__(self):
        if self.suite not in SUITES:
            raise ValueError(f"unknown suite {self.suite!r}: choose one of {', '.join(SUITES)}")
        self.game = (
            atari_id(self.game).removeprefix("ALE/").removesuffix("-v5") if self.suite == "atari" else minatar_game(self.game)
        )

    @property
    def run_name(self) -> str:
        sticky_part = "sticky" if self.sticky else "nosticky"
        return f"{self.suite}-{self.game.lower()}-{sticky_part}-{self.episodes}episodes-seed{self.seed}"

    @classmethod
    def add_flags(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--suite", choices=SUITES, required=True)
        parser.add_argument("--game", required=True, help="a game of the suite, e.g. Breakout (ALE) or breakout (MinAtar)")
        parser.add_argument(
            "--sticky",
            action=argparse.BooleanOptionalAction,
            default=True,
            help="each suite's sticky actions, as its PPO runs have them (--no-sticky: none)",
        )
        parser.add_argument(
            "--episodes",
            type=command.COUNT,
            default=None,
            help=f"whole episodes, one an env (default: {', '.join(f'{n} on {s}' for s, n in EPISODES.items())})",
        )
        parser.add_argument("--seed", type=command.SEED, default=0)

    @classmethod
    def from_flags(cls, flags: argparse.Namespace, budget_name: str) -> "RandomAgentConfig":
        """The same run at every budget: a random agent has no sizes to choose."""
        probability = STICKY_PROBABILITIES[flags.suite] if flags.sticky else 0.0
        return cls(flags.suite, flags.game, flags.sticky, probability, flags.episodes or EPISODES[flags.suite], flags.seed)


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


def play(config: RandomAgentConfig) -> np.ndarray:
    """The scores of `config`'s episodes, played now."""
    if config.suite == "atari":
        envs = AtariVector(config.game, config.episodes, config.sticky)
    else:
        envs = make_vector_env(partial(make_minatar, config.game, config.sticky_probability), config.episodes)
    return random_agent_scores(envs, config.seed)


class RandomAgentRun(ResumableRun):
    """One row per episode; every episode is played at the first row (they run side by side, one an env)."""

    LENGTH = "episodes"

    def __init__(self, config: RandomAgentConfig):
        self.config, self.rows, self.wall_seconds = config, [], 0.0
        self.scores: list[float] | None = None

    @property
    def rows_total(self) -> int:
        return self.config.episodes

    def length(self) -> dict:
        return {"episodes": len(self.rows)}

    def next_row(self) -> dict:
        start = time.perf_counter()
        if self.scores is None:
            self.scores = play(self.config).tolist()
        self.rows.append({"episode": len(self.rows) + 1, "score": self.scores[len(self.rows)]})
        self.wall_seconds += time.perf_counter() - start
        return self.rows[-1]


def returns(
    suite: str, game: str, sticky: bool, sticky_probability: float, episodes: int | None = None, seed: int = 0
) -> np.ndarray:
    """A random policy's score in each of `episodes` whole episodes (default: the suite's `EPISODES`), `sticky` meaning
    `sticky_probability`: the committed run of these settings where there is one (data/results/random_agent/course/),
    else played now."""
    config = RandomAgentConfig(suite, game, sticky, sticky_probability if sticky else 0.0, episodes or EPISODES[suite], seed)
    made = read_runs("random_agent", RandomAgentConfig, "course", **dataclasses.asdict(config))
    return np.array([row["score"] for row in made[0].rows], dtype=float) if made else play(config)


# `make random-agent-results`: the floor of each game that notebooks 03, 06, 09 and 10 and the synthesis read
GRIDS: dict[str, list[list[str]]] = {
    "random-agent": [
        ["random_agent", "--suite", suite, "--game", game, sticky]
        for suite, games in (("atari", ("Breakout", "Pong", "Enduro")), ("minatar", ("breakout", "space_invaders", "freeway")))
        for game in games
        for sticky in ("--sticky", "--no-sticky")
    ]
    + [["random_agent", "--suite", "atari", "--game", "Enduro", "--sticky", "--episodes", "8"]],  # notebook 06's
}

EXPERIMENT = command.Experiment(
    "random_agent",
    RandomAgentConfig,
    RandomAgentRun,
    help="a uniformly random policy's whole episodes on one game: the floor of its score",
    grids=GRIDS,
)
