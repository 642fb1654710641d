"""MinAtar (Young & Tian 2019): five Atari games on a 10x10 grid, one binary channel per kind of object.

The same games' dynamics in miniature (Breakout's paddle, ball and bricks; Space Invaders' cannon, aliens and
shots; ...), stepped in pure Python at a few hundred thousand steps a second: the laptop-sized stand-in for
ALE on which the paper's two Atari claims (section 5.1: disagreement explores as well as prediction error on
the deterministic games; section 5.2 C: with sticky actions prediction error is drawn to the randomness and
disagreement is not) can be put to a test with enough seeds.

Departures from the ALE pipeline (`minilib.envs.atari`), named where they matter:
- the observation is the game's own state, uint8 [channels, 10, 10] (0 or 1), not 4 stacked grey frames:
  MinAtar's objects carry their motion in "trail" channels, so one observation shows where things move;
- sticky actions repeat the previous action with probability `sticky` on every agent step (MinAtar has no
  frame skip; ALE's 0.25 acts on each of 4 raw frames, so an ALE agent step keeps some of its own action
  more often than a MinAtar step does): the same default 0.25, a stronger randomness per step;
- MinAtar's difficulty ramping is on (its default), and episodes are capped at 4,500 agent steps, as ALE's.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

STICKY_PROBABILITY = 0.25  # the default of MinAtar and of ALE (Machado et al. 2018), here once per agent step
EPISODE_CAP = 4500  # agent steps, as ALE's
GAMES = {
    "breakout": "Breakout",
    "asterix": "Asterix",
    "freeway": "Freeway",
    "seaquest": "Seaquest",
    "space_invaders": "SpaceInvaders",
}


def minatar_game(game: str) -> str:
    """MinAtar's module name of a game given as `Breakout`, `breakout`, `SpaceInvaders` or `space_invaders`."""
    by_any_name = {**{key: key for key in GAMES}, **{title.lower(): key for key, title in GAMES.items()}}
    name = game.lower().replace("-", "_")
    if name not in by_any_name:
        raise ValueError(f"unknown MinAtar game {game!r}: choose one of {', '.join(GAMES.values())}")
    return by_any_name[name]


class MinAtar(gym.Env):
    """One MinAtar game as a gymnasium env: observations uint8 [C, 10, 10], the game's minimal action set.

    `reset(seed=s)` seeds the game's randomness and the sticky actions (one generator, MinAtar's own). Each step's
    info says whether sticky actions replaced the agent's action by a different one (`info["sticky_replaced"]`):
    the sticky draw is made here, as MinAtar's `Environment.act` makes it (the same draw of the same generator, so
    the same games), where it can be seen.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        game: str = "breakout",
        sticky: float = STICKY_PROBABILITY,
        episode_cap: int = EPISODE_CAP,
        render_mode: str | None = None,
    ):
        if not 0 <= sticky <= 1:
            raise ValueError(f"sticky is a probability, between 0 and 1, got {sticky}")
        from minatar import Environment  # here, where a game is made: the package imports seaborn and pyplot for its GUI

        self.game_name = minatar_game(game)
        self.game = Environment(self.game_name, sticky_action_prob=sticky)  # its act() is written out in step()
        self.sticky, self.episode_cap, self.render_mode = sticky, episode_cap, render_mode
        self.actions = self.game.minimal_action_set()
        rows, cols, channels = self.game.state_shape()
        self.observation_space = spaces.Box(0, 1, shape=(channels, rows, cols), dtype=np.uint8)
        self.action_space = spaces.Discrete(len(self.actions))
        self.steps = 0

    def _observation(self) -> np.ndarray:
        return np.ascontiguousarray(self.game.state().transpose(2, 0, 1), dtype=np.uint8)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.game.seed(int(seed))
        self.game.reset()
        self.game.last_action = 0
        self.steps = 0
        return self._observation(), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(
                f"action {action!r} is not one of the {self.action_space.n} actions of MinAtar {GAMES[self.game_name]}"
            )
        chosen = self.actions[int(action)]
        repeated = self.game.random.rand() < self.sticky  # MinAtar's Environment.act, written out
        played = self.game.last_action if repeated else chosen
        self.game.last_action = played
        reward, terminated = self.game.env.act(played)
        self.steps += 1
        info = {"sticky_replaced": bool(played != chosen)}
        return self._observation(), float(reward), bool(terminated), self.steps >= self.episode_cap, info

    def render(self) -> np.ndarray:
        """An RGB image [10, 10, 3]: each channel's objects in a colour of its own on black."""
        import matplotlib  # here, not where every process that steps a game would import it

        state = self.game.state()
        palette = matplotlib.colormaps["tab10"](np.arange(state.shape[-1]) % 10)[:, :3]
        colours = np.concatenate([[[0, 0, 0]], 255 * palette]).astype(np.uint8)
        return colours[np.max(state * np.arange(1, state.shape[-1] + 1), axis=-1)]


def make_minatar(game: str, sticky: float = STICKY_PROBABILITY, episode_cap: int = EPISODE_CAP) -> MinAtar:
    """One MinAtar game; `sticky=0` gives the deterministic game of the paper's sanity check."""
    return MinAtar(game, sticky=sticky, episode_cap=episode_cap)
