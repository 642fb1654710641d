"""Noisy MNIST (paper section 5.2 A): a one-step environment with a deterministic and a stochastic class.

The agent observes an image of class 0 or 1. A class-0 image moves to another class-0 image (low
stochasticity: the next state is always "a zero"); a class-1 image moves to a random image of classes
2 to 9 (high stochasticity). Train and held-out splits use disjoint images.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from minilib.data import held_out_split, load_mnist

SPLITS = ("train", "held_out")
DETERMINISTIC_CLASS, STOCHASTIC_CLASS = 0, 1
STOCHASTIC_TARGETS = tuple(range(2, 10))


class NoisyMNIST(gym.Env):
    """One step: observe a 0 or a 1, take the only action, observe the next image, episode ends.

    `info["label"]` gives the class of the image observed. The extrinsic reward is always 0.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        split: str = "train",
        held_out_fraction: float = 0.2,
        split_seed: int = 0,
        mnist: tuple[np.ndarray, np.ndarray] | None = None,
        render_mode: str | None = None,
    ):
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}: choose one of {', '.join(SPLITS)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unknown render_mode {render_mode!r}: choose None or 'rgb_array'")
        images, labels = mnist if mnist is not None else load_mnist()
        train, held_out = held_out_split(labels, held_out_fraction, split_seed)
        chosen = train if split == "train" else held_out
        self.split, self.render_mode = split, render_mode
        self.images, self.labels = images[chosen], labels[chosen]
        self.by_class = {c: np.flatnonzero(self.labels == c) for c in range(10)}
        missing = [c for c, idx in self.by_class.items() if len(idx) < 2]
        if missing:
            raise ValueError(f"split {split!r} has fewer than two images of classes {missing}")
        self.stochastic_pool = np.concatenate([self.by_class[c] for c in STOCHASTIC_TARGETS])
        self.observation_space = spaces.Box(0, 255, shape=(28, 28), dtype=np.uint8)
        self.action_space = spaces.Discrete(1)
        self._current: int | None = None
        self._shown = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        start_class = int(self.np_random.integers(2))
        self._current = self._shown = int(self.np_random.choice(self.by_class[start_class]))
        return self.images[self._current].copy(), {"label": start_class}

    def step(self, action):
        if self._current is None:
            raise RuntimeError("NoisyMNIST is a one-step environment: call reset() before every step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self._shown, self._current = self.next_index(self._current), None
        return self.images[self._shown].copy(), 0.0, True, False, {"label": int(self.labels[self._shown])}

    def next_index(self, index: int) -> int:
        """The transition: a 0 goes to a different 0; a 1 goes to any image of classes 2 to 9."""
        if self.labels[index] == DETERMINISTIC_CLASS:
            others = self.by_class[DETERMINISTIC_CLASS]
            choice = int(self.np_random.integers(len(others) - 1))
            position = int(np.searchsorted(others, index))
            return int(others[choice + (choice >= position)])
        if self.labels[index] == STOCHASTIC_CLASS:
            return int(self.np_random.choice(self.stochastic_pool))
        raise ValueError(f"image {index} has label {self.labels[index]}; only classes 0 and 1 are start states")

    def sample_transitions(self, n: int, start_class: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`n` transitions at once, as the agent would see them: `(obs, next_obs, start_labels)`.

        Same dynamics as reset()+step(), drawn from this environment's generator; `start_class` fixes the
        class of every start image (used for evaluation on one class).
        """
        if start_class is None:
            starts = self.np_random.integers(2, size=n)
        elif start_class in (DETERMINISTIC_CLASS, STOCHASTIC_CLASS):
            starts = np.full(n, start_class)
        else:
            raise ValueError(f"start_class must be 0, 1 or None, got {start_class!r}")
        current = np.array([self.np_random.choice(self.by_class[int(c)]) for c in starts])
        following = np.array([self.next_index(int(i)) for i in current])
        return self.images[current], self.images[following], starts.astype(np.int64)

    def render(self):
        """The image last shown to the agent, as RGB."""
        if self.render_mode == "rgb_array":
            return np.repeat(self.images[self._shown][:, :, None], 3, axis=2)
        return None
