"""Atari with the authors' pipeline (their wrappers of openai/large-scale-curiosity): sticky actions, skip 4 with
a max-pool, 84x84 grey, 4 frames.

Sticky actions (Machado et al. 2018) repeat the previous action with probability 0.25 on every raw
emulator frame; with them there are no no-op resets, and without them each episode starts with a random number
of no-ops, up to 30 (`noop_max`; the authors' `NoopResetEnv(noop_max=30)`), drawn from the env's seed. Episodes
are capped at 4,500 agent steps.

`make_atari` builds one env from gymnasium's wrappers; `AtariVector` is ale-py's threaded vector env with
the same settings, which PPO uses because its threads step the emulators in parallel. The two give
the same pixels except the first three steps of an episode: gymnasium fills the first stack with the
reset frame (as the reference's FrameStack does), ale-py with black frames.
"""

from __future__ import annotations

import ale_py
import gymnasium as gym
import numpy as np
from ale_py.vector_env import AtariVectorEnv
from gymnasium.wrappers import AtariPreprocessing, FrameStackObservation, TimeLimit

gym.register_envs(ale_py)

STICKY_PROBABILITY = 0.25
FRAME_SKIP = 4
SCREEN_SIZE = 84
FRAME_STACK = 4
EPISODE_CAP = 4500  # agent steps
NOOP_MAX = 30  # the most no-ops that start an episode where sticky actions are off (the authors' NoopResetEnv)


def noop_max_for(sticky: bool, noop_starts: bool = True) -> int:
    """The authors' rule: random no-op starts only where sticky actions are off (`noop_starts=False`: none)."""
    return NOOP_MAX if noop_starts and not sticky else 0


def atari_id(game: str) -> str:
    """The gymnasium id of a game given as `Breakout`, `breakout` or `ALE/Breakout-v5`."""
    name = game.removeprefix("ALE/").removesuffix("-v5")
    known = {
        spec_id.removeprefix("ALE/").removesuffix("-v5").lower(): spec_id
        for spec_id in gym.registry
        if spec_id.startswith("ALE/") and spec_id.endswith("-v5")
    }
    if name.lower() not in known:
        close = sorted(g for g in known if g[:3] == name.lower()[:3]) or sorted(known)[:10]
        raise ValueError(
            f"unknown Atari game {game!r}; {len(known)} games ship with ale-py, e.g. "
            f"{', '.join(known[g].removeprefix('ALE/').removesuffix('-v5') for g in close)}"
        )
    return known[name.lower()]


def make_atari(
    game: str,
    sticky: bool = True,
    episode_cap: int = EPISODE_CAP,
    frame_stack: int = FRAME_STACK,
    render_mode: str | None = None,
    noop_starts: bool = True,
) -> gym.Env:
    """One Atari env with the authors' pipeline (the module's docstring); observations uint8 [frame_stack, 84, 84].

    `sticky=False` gives the nearly deterministic game of the paper's sanity check, whose only randomness is
    then the number of no-ops that start each episode (`noop_max_for`).
    """
    env = gym.make(
        atari_id(game),
        frameskip=1,
        repeat_action_probability=STICKY_PROBABILITY if sticky else 0.0,
        full_action_space=False,
        render_mode=render_mode,
    )
    env = AtariPreprocessing(
        env,
        noop_max=noop_max_for(sticky, noop_starts),
        frame_skip=FRAME_SKIP,
        screen_size=SCREEN_SIZE,
        terminal_on_life_loss=False,
        grayscale_obs=True,
        scale_obs=False,
    )
    env = TimeLimit(env, max_episode_steps=episode_cap)
    return FrameStackObservation(env, frame_stack)


class AtariVector(AtariVectorEnv):
    """`n_envs` copies of `make_atari(game, sticky, episode_cap, noop_starts=...)` stepped by ale-py's threads,
    resetting a finished episode in the same step (its last observation in info["final_obs"]). `threads` is how
    many threads step them (0: ale-py's choice, one per core).

    The emulators cannot be pickled: a pickled AtariVector keeps its settings and, when loaded, starts new
    episodes (the caller resets it).
    """

    def __init__(
        self,
        game: str,
        n_envs: int,
        sticky: bool = True,
        episode_cap: int = EPISODE_CAP,
        noop_starts: bool = True,
        threads: int = 0,
    ):
        self.settings = (game, n_envs, sticky, episode_cap, noop_starts, threads)
        super().__init__(
            gym.registry[atari_id(game)].kwargs["game"],
            n_envs,
            num_threads=threads,
            repeat_action_probability=STICKY_PROBABILITY if sticky else 0.0,
            noop_max=noop_max_for(sticky, noop_starts),
            use_fire_reset=False,
            reward_clipping=False,
            episodic_life=False,
            frameskip=FRAME_SKIP,
            maxpool=True,
            grayscale=True,
            img_height=SCREEN_SIZE,
            img_width=SCREEN_SIZE,
            stack_num=FRAME_STACK,
            max_num_frames_per_episode=episode_cap * FRAME_SKIP,
            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
        )

    def reset(self, *, seed: int | list[int] | np.ndarray | None = None, options: dict | None = None):
        """As ale-py's, also taking one seed per env as a list (`seeding.derived_seeds`); an int seeds the
        emulators with seed, seed + 1, ... as ale-py does."""
        return super().reset(seed=np.asarray(seed, dtype=np.int64) if isinstance(seed, list) else seed, options=options)

    def __reduce__(self):
        return AtariVector, self.settings
