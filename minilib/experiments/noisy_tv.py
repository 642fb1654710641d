"""The noisy-TV experiment (paper section 5.2 B): PPO on intrinsic + sparse extrinsic reward in the maze.

For each intrinsic reward, with and without the TV, it logs per PPO update: the success rate of the
episodes that ended, the share of steps spent pressing the remote, the number of maze cells visited so
far, and the PPO history; and it keeps a heat map of where the agent spent its time.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from functools import partial
from typing import ClassVar

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from minilib import ppo, rewards, statistics
from minilib.envs.noisy_tv_maze import REMOTE, NoisyTVMaze
from minilib.envs.vector import make_vector_env
from minilib.experiments import command
from minilib.experiments.finished import Run
from minilib.experiments.runs import PPOExperimentConfig, PPORun, reward_builder
from minilib.normalize import observation_mean_std
from minilib.seeding import seed_everything


class MazeStats(gym.Wrapper):
    """Counts what the metrics need: visits per cell, remote presses, episodes ended and goals reached."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        maze = env.unwrapped
        self.visits = np.zeros(maze.walls.shape, dtype=np.int64)
        self.steps = self.presses = self.presses_in_view = self.episodes = self.successes = 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        row, col = info["cell"]
        self.visits[row, col] += 1
        self.steps += 1
        self.presses += int(action) == REMOTE
        self.presses_in_view += (int(action) == REMOTE) and info["tv_in_view"]
        if terminated or truncated:
            self.episodes += 1
            self.successes += bool(info["reached_goal"])
        return obs, reward, terminated, truncated, info

    def counters(self) -> np.ndarray:
        return np.array([self.steps, self.presses, self.presses_in_view, self.episodes, self.successes])


def make_maze(tv: bool, max_steps: int, n_channels: int | None) -> MazeStats:
    return MazeStats(NoisyTVMaze(tv=tv, max_steps=max_steps, n_channels=n_channels))


@dataclass
class NoisyTVConfig(PPOExperimentConfig):
    """One agent in the maze: which reward, TV or not, seed, and the sizes of the budget."""

    SIZES: ClassVar[dict[str, dict]] = {
        "quick": dict(total_steps=8_192),
        "course": dict(total_steps=65_536),
        "paper": dict(total_steps=2_000_000),
    }

    total_steps: int = 100_000  # agent steps summed over the envs
    feat_dim: int = 64  # width of the fixed random features phi
    forward_hidden: int = 128  # width of each forward model
    forward_blocks: int = 1  # residual blocks of each forward model
    reward_lr: float = 1e-3  # Adam learning rate of the reward module
    budget: str = "course"  # sizes PPO's rollouts and policy (PPOConfig.for_budget)
    tv: bool = True  # False: the same maze with the remote doing nothing
    max_steps: int = 200  # episode cap (truncation)
    n_channels: int | None = None  # images the TV can show (None: all 5,000); fewer means less noise
    ext_coef: float = 1.0  # weight of the sparse +1 at the goal
    int_coef: float = 1.0  # weight of the intrinsic reward

    def ppo_settings(self) -> dict:
        return {"ext_coef": self.ext_coef, "int_coef": self.int_coef}

    @property
    def run_name(self) -> str:
        return f"{self.reward}-{'tv' if self.tv else 'notv'}-seed{self.seed}"

    @classmethod
    def add_flags(cls, parser: argparse.ArgumentParser) -> None:
        super().add_flags(parser)
        parser.add_argument("--tv", action=argparse.BooleanOptionalAction, default=True, help="with the TV (--no-tv: without)")

    @classmethod
    def settings_from_flags(cls, flags: argparse.Namespace) -> dict:
        return {**super().settings_from_flags(flags), "tv": flags.tv}


def probe_transitions(tv: bool = True, n: int = 256, seed: int = 1234, n_channels: int | None = None) -> dict[str, tuple]:
    """Two fixed sets of transitions from a fresh maze, to ask a reward module what it prefers:
    `press` presses the remote with the TV in view; `move` takes a step elsewhere in the maze."""
    maze = NoisyTVMaze(tv=tv, n_channels=n_channels)
    maze.reset(seed=seed)
    rng = np.random.default_rng(seed)
    tv_cells = maze.tv_room_cells()
    other_cells = np.array([c for c in maze.start_cells if not maze.in_tv_room[c[0], c[1]]])
    probes = {}
    for kind, cells, actions in (("press", tv_cells, lambda: REMOTE), ("move", other_cells, lambda: int(rng.integers(4)))):
        obs, act, next_obs = [], [], []
        for _ in range(n):
            obs.append(maze.place(cells[rng.integers(len(cells))], channel=int(rng.integers(len(maze.channels)))))
            act.append(actions())
            next_obs.append(maze.step(act[-1])[0])
        probes[kind] = (np.stack(obs), np.array(act), np.stack(next_obs))
    return probes


def press_over_move(reward: rewards.IntrinsicReward, probes: dict[str, tuple]) -> float:
    """How many times more intrinsic reward the module gives for pressing the remote than for moving."""
    press, move = (float(reward.reward(*probes[kind]).mean()) for kind in ("press", "move"))
    return press / max(move, 1e-12)


class NoisyTVRun(PPORun):
    """A PPO agent in the maze, logged with the maze metrics; pickles whole, for checkpoints."""

    def __init__(self, config: NoisyTVConfig):
        ppo_config = config.ppo_config()
        envs = make_vector_env(partial(make_maze, config.tv, config.max_steps, config.n_channels), ppo_config.n_envs)
        space = envs.single_observation_space
        super().__init__(
            config, ppo.PPOTrainer(envs, ppo_config, reward_builder(config, space.shape, envs.single_action_space.n))
        )
        self.wrappers: list[MazeStats] = list(envs.envs)
        self.last_counters, self.last_visits = self._counters(), self.visits()
        self.probes = probe_transitions(config.tv, n_channels=config.n_channels)

    def _counters(self) -> np.ndarray:
        return sum(w.counters() for w in self.wrappers)

    def visits(self) -> np.ndarray:
        """Steps spent in each cell, summed over envs, since the start of training: [16, 16]."""
        return sum(w.visits for w in self.wrappers)

    def metrics(self) -> dict:
        """Success, remote presses and cells visited over the steps of the update just made."""
        counters, visits = self._counters(), self.visits()
        steps, presses, presses_in_view, episodes, successes = counters - self.last_counters
        metrics = dict(
            success_rate=successes / episodes if episodes else float("nan"),
            remote_share=presses / steps,
            remote_in_view_share=presses_in_view / steps,
            cells_visited=int((visits > 0).sum()),
            cells_visited_in_update=int((visits > self.last_visits).sum()),
            press_over_move=press_over_move(self.trainer.reward, self.probes),
        )
        self.last_counters, self.last_visits = counters, visits
        return metrics

    def summary(self) -> dict:
        return {"visits": self.visits().tolist()}


def random_agent_probe(
    config: NoisyTVConfig, n_updates: int = 150, batch_size: int = 256, every: int = 5
) -> tuple[np.ndarray, np.ndarray]:
    """Train `config.reward` on a random agent's stream in the maze (no policy learning); every `every`
    updates measure its press-over-move ratio, what the reward would pull a policy towards.

    Returns (transitions seen, ratios)."""
    seed_everything(config.seed)
    maze = make_maze(config.tv, config.max_steps, config.n_channels)
    rng = np.random.default_rng(config.seed)
    obs, _ = maze.reset(seed=config.seed)

    def stream(n):
        nonlocal obs
        batch = []
        for _ in range(n):
            action = int(rng.integers(maze.action_space.n))
            next_obs, _, terminated, truncated, _ = maze.step(action)
            batch.append((obs, action, next_obs))
            obs = maze.reset()[0] if terminated or truncated else next_obs
        return tuple(np.stack(part) for part in zip(*batch))

    obs_mean, obs_std = observation_mean_std(stream(2048)[0])
    module = reward_builder(config, maze.observation_space.shape, maze.action_space.n)(obs_mean, obs_std)
    probes = probe_transitions(config.tv, n_channels=config.n_channels)
    seen, ratios = [], []
    for update in range(1, n_updates + 1):
        module.update(*stream(batch_size))
        if update % every == 0:
            seen.append(update * batch_size)
            ratios.append(press_over_move(module, probes))
    return np.array(seen), np.array(ratios)


FINAL_UPDATES = 4  # the "end of training" of a run: its last 4 PPO updates


def run_grid(
    reward_names: tuple[str, ...],
    tvs: tuple[bool, ...],
    seeds: tuple[int, ...],
    budget_name: str | None = None,
    total_steps: int | None = None,
) -> dict[tuple[str, bool, int], NoisyTVRun]:
    """Train one agent per (reward, tv, seed), in that order, under one progress bar over all PPO updates; each for
    `total_steps` agent steps (None: the budget's)."""
    steps = {} if total_steps is None else {"total_steps": total_steps}
    configs = [
        NoisyTVConfig.for_budget(budget_name, reward=r, tv=tv, seed=s, **steps)
        for r in reward_names
        for tv in tvs
        for s in seeds
    ]
    total = sum(c.ppo_config().n_updates for c in configs)
    runs = {}
    with tqdm(total=total, desc="noisy-TV agents", unit="update") as bar:
        for config in configs:
            agent = NoisyTVRun(config)
            bar.set_postfix_str(f"{config.reward}, {'TV' if config.tv else 'no TV'}, seed {config.seed}")
            while not agent.done:
                agent.next_row()
                bar.update(1)
            runs[(config.reward, config.tv, config.seed)] = agent
    return runs


def final(rows: list[dict], metric: str) -> float:
    """A metric at the end of a run: its mean over the last FINAL_UPDATES updates (NaN-free ones)."""
    values = np.array([r[metric] for r in rows[-FINAL_UPDATES:]], dtype=float)
    return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")


REPORTED_SEEDS = (0, 1, 2, 3, 4)  # the seeds of every reward's runs with and without the TV (make noisy-tv-results)
ABOUT_AS_WELL = 0.1  # "about as well": a difference of end-of-training means within +-0.1


def ends(runs: list[Run], reward: str, tv: bool, metric: str, seeds: tuple[int, ...] = REPORTED_SEEDS) -> np.ndarray:
    """Each seed's `metric` at the end of its run (`final`), of one reward with or without the TV; a missing run
    is refused, naming the sweep that makes it."""
    found = {run.config.seed: run for run in runs if run.matches(reward=reward, tv=tv, seed=seeds)}
    missing = [seed for seed in seeds if seed not in found]
    if missing:
        raise ValueError(
            f"no noisy_tv run of {reward} {'with' if tv else 'without'} the TV for seeds {missing}: "
            "make noisy-tv-results first"
        )
    return np.array([final(found[seed].rows, metric) for seed in seeds])


def claims(runs: list[Run]) -> dict[str, tuple[statistics.Interval, str]]:
    """The paper's noisy-TV claims (section 5.2 B) and this project's on the five seeds of each reward with and
    without the TV: differences of end-of-training means with a Welch 95% interval over seeds, "above 0" or, for
    "about as well", within ABOUT_AS_WELL. Values (interval, verdict)."""
    P, D, DROPOUT = "prediction_error", "disagreement", "dropout_disagreement"
    remote = lambda reward, tv: ends(runs, reward, tv, "remote_share")  # noqa: E731
    success = lambda reward, tv: ends(runs, reward, tv, "success_rate")  # noqa: E731
    above = {
        "with the TV, prediction error presses the remote more than disagreement": statistics.difference(
            remote(P, True), remote(D, True)
        ),
        "the TV raises prediction error's remote share more than disagreement's": statistics.change_of_difference(
            remote(P, True), remote(P, False), remote(D, True), remote(D, False)
        ),
        "with the TV, disagreement reaches the goal more often than prediction error": statistics.difference(
            success(D, True), success(P, True)
        ),
    }
    within = {
        f"without the TV, the two reach the goal about as often (within {ABOUT_AS_WELL:g})": statistics.difference(
            success(D, False), success(P, False)
        ),
        f"without the TV, the two press the (dead) remote about as often (within {ABOUT_AS_WELL:g})": statistics.difference(
            remote(D, False), remote(P, False)
        ),
    }
    above |= {
        "with the TV, ICM presses the remote more than disagreement": statistics.difference(
            remote("icm", True), remote(D, True)
        ),
        "with the TV, dropout disagreement presses the remote more than the ensemble": statistics.difference(
            remote(DROPOUT, True), remote(D, True)
        ),
        "with the TV, the ensemble reaches the goal more often than dropout disagreement": statistics.difference(
            success(D, True), success(DROPOUT, True)
        ),
    }
    found = {name: (interval, interval.above()) for name, interval in above.items()}
    found |= {name: (interval, interval.within(ABOUT_AS_WELL)) for name, interval in within.items()}
    return found


# the grids of runs that `python -m minilib sweep <grid>` makes (the Makefile's targets)
GRIDS: dict[str, list[list[str]]] = {
    # notebook 02: the five rewards, with and without the TV, seeds 0-4
    "noisy-tv": [
        ["noisy_tv", "--reward", r, tv, "--seed", str(s)]
        for r in rewards.REWARDS
        for tv in ("--tv", "--no-tv")
        for s in range(5)
    ],
}

EXPERIMENT = command.Experiment(
    "noisy_tv",
    NoisyTVConfig,
    NoisyTVRun,
    help="PPO with one intrinsic reward in the noisy-TV maze; one CSV row per PPO update",
    grids=GRIDS,
)
