"""A maze of four rooms with a noisy TV and a remote (the test of paper section 5.2 B, built anew).

The paper's Unity maze cannot be installed here; this grid maze poses the same test. The agent starts
anywhere at random; a fixed goal cell gives +1 and ends the episode. On a wall of the top-left room hangs
a TV that the agent sees only from inside that room; one action is the remote, which puts a random MNIST
image on the TV. The observation is a top-down image of the maze beside what the agent sees of the TV.
With `tv=False` the remote does nothing and the screen stays dark: the same maze without the TV.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from minilib.data import load_mnist

LAYOUT = (
    "################",
    "#......#.......#",
    "#......#.......#",
    "#..............#",
    "#......#.......#",
    "#......#.......#",
    "#......#.......#",
    "###.#######.####",
    "#......#.......#",
    "#......#.......#",
    "#......#.......#",
    "#..............#",
    "#......#.......#",
    "#......#.......#",
    "#.............G#",
    "################",
)
TV_ROOM = (slice(1, 7), slice(1, 7))  # rows and columns of the room from which the TV is seen
ACTIONS = ("up", "down", "left", "right", "remote")
MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)])
REMOTE = ACTIONS.index("remote")
WALL, FLOOR, GOAL, AGENT = 255, 0, 160, 96  # grey levels of the top-down view


@lru_cache(maxsize=1)
def tv_images(size: int) -> np.ndarray:
    """Every bundled MNIST image, shrunk to the TV screen: uint8 [N, size, size]."""
    images, _ = load_mnist()
    return np.stack([cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA) for image in images])


class NoisyTVMaze(gym.Env):
    """Four rooms, a goal (+1, ends the episode), a TV seen from the top-left room and a remote.

    Observation uint8 [1, 16, 32]: the maze from above (walls, goal, agent) | the TV screen as the agent
    sees it (dark outside the TV room). Actions: up, down, left, right, remote. `info` reports the cell,
    whether the TV is in view, whether the remote was pressed and whether the goal was reached.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, tv: bool = True, max_steps: int = 200, n_channels: int | None = None, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unknown render_mode {render_mode!r}: choose None or 'rgb_array'")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        self.tv, self.max_steps, self.render_mode = tv, max_steps, render_mode
        self.walls = np.array([[c == "#" for c in row] for row in LAYOUT])
        self.goal = tuple(int(v) for v in np.argwhere(np.array([list(r) for r in LAYOUT]) == "G")[0])
        self.size = len(LAYOUT)
        self.free_cells = np.argwhere(~self.walls)
        self.start_cells = np.array([c for c in self.free_cells if tuple(c) != self.goal])
        self.in_tv_room = np.zeros_like(self.walls)
        self.in_tv_room[TV_ROOM] = True
        self.background = np.where(self.walls, WALL, FLOOR).astype(np.uint8)
        self.background[self.goal] = GOAL
        self.channels = tv_images(self.size) if tv else np.zeros((1, self.size, self.size), np.uint8)
        if n_channels is not None:
            if not 1 <= n_channels <= len(self.channels):
                raise ValueError(f"n_channels must lie in [1, {len(self.channels)}], got {n_channels}")
            self.channels = self.channels[:n_channels]
        self.observation_space = spaces.Box(0, 255, shape=(1, self.size, 2 * self.size), dtype=np.uint8)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self.position = np.array(self.start_cells[0])
        self.channel, self.steps = 0, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.position = self.start_cells[self.np_random.integers(len(self.start_cells))].copy()
        self.channel, self.steps = int(self.np_random.integers(len(self.channels))), 0
        return self._observation(), self._info(pressed=False, reached=False)

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not one of {len(ACTIONS)} actions {ACTIONS}")
        action = int(action)
        pressed = action == REMOTE
        if pressed and self.tv:
            self.channel = int(self.np_random.integers(len(self.channels)))
        target = self.position + MOVES[action]
        if not self.walls[target[0], target[1]]:
            self.position = target
        self.steps += 1
        reached = tuple(self.position) == self.goal
        truncated = self.steps >= self.max_steps and not reached
        return self._observation(), float(reached), reached, truncated, self._info(pressed, reached)

    def place(self, cell: tuple[int, int], channel: int | None = None) -> np.ndarray:
        """Put the agent on a free cell (and the TV on a channel); return the observation. For probes and tests."""
        if self.walls[cell[0], cell[1]]:
            raise ValueError(f"cell {tuple(cell)} is a wall; choose one of the {len(self.free_cells)} free cells")
        self.position = np.array(cell)
        if channel is not None:
            self.channel = int(channel) % len(self.channels)
        return self._observation()

    def tv_room_cells(self) -> np.ndarray:
        """The free cells from which the TV is seen: [n, 2]."""
        return np.array([c for c in self.free_cells if self.in_tv_room[c[0], c[1]]])

    def tv_in_view(self) -> bool:
        return bool(self.in_tv_room[self.position[0], self.position[1]])

    def _observation(self) -> np.ndarray:
        view = self.background.copy()
        view[self.position[0], self.position[1]] = AGENT
        screen = self.channels[self.channel] if self.tv_in_view() else np.zeros((self.size, self.size), np.uint8)
        return np.concatenate([view, screen], axis=1)[None]

    def _info(self, pressed: bool, reached: bool) -> dict:
        return {
            "cell": self.position.copy(),
            "tv_in_view": self.tv_in_view(),
            "pressed_remote": pressed,
            "reached_goal": reached,
        }

    def render(self):
        """The observation, enlarged 8x, as RGB."""
        if self.render_mode != "rgb_array":
            return None
        image = np.repeat(np.repeat(self._observation()[0], 8, axis=0), 8, axis=1)
        return np.repeat(image[:, :, None], 3, axis=2)
