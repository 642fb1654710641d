"""Exploring a tabletop by touching objects (paper section 5.3): the differentiable disagreement policy
against REINFORCE on curiosity or disagreement, and random actions.

Every method sees the RGB-D image and picks one of 2 x R x H x W actions (push or grasp, orientation,
pixel) with the same rotated fully convolutional policy; the learning ones predict what each action does
to the image (the outcome: `explorers.image_change`, or with `outcome="random_features"` fixed random CNN
features of camera images that may be noisy, `explorers.RandomFeatureChange`) with forward models that score
every action in one pass. The metric is the paper's: the share of actions that touch an object, which no
method is rewarded for.

The methods: `differentiable`, the paper's eq. 2 with straight-through actions; `differentiable_exact`, the
same objective in exact expectation over every action (this project's addition: the models score every
action, so the expectation needs no sampling); REINFORCE on curiosity (the paper's baseline) or on
disagreement, with a running mean/std baseline, an entropy bonus and tuned policy steps; `reinforce_plain`,
curiosity's REINFORCE as the paper's text describes it (each sample a one-step episode, a running-mean
baseline only, one policy step a round, no entropy bonus); random actions. Every method gets the same
models, model steps and outcome; the policy's steps a round (`POLICY_STEPS`) and, for `reinforce_plain`,
which has none to tune, the learning rate (`LR_POLICY`) were tuned for each alike.
"""

from __future__ import annotations

import argparse
import copy
import os
import time
from dataclasses import dataclass
from functools import partial
from typing import Callable

import gymnasium as gym
import numpy as np
import torch

import minilib.envs  # noqa: F401  (registers the tabletop environments)
from minilib import budget, explorers, statistics
from minilib.ensemble import ForwardEnsemble
from minilib.envs.tabletop import MIN_SIZE
from minilib.envs.vector import make_vector_env
from minilib.experiments import command
from minilib.experiments.finished import Run
from minilib.experiments.runs import ResumableRun
from minilib.nets import ActionMapForwardNet, RotatedFCNPolicy
from minilib.seeding import derived_seeds, seed_everything

TABLES = {"2d": "minilib/Tabletop2D-v0", "3d": "minilib/Tabletop3D-v0"}
METHODS = (
    "differentiable",
    "differentiable_exact",
    "reinforce_curiosity",
    "reinforce_disagreement",
    "reinforce_plain",
    "random",  # random last
)
STEPS_TUNED_METHODS = METHODS[:4]  # the methods whose policy steps a round were tuned over POLICY_STEPS_GRID
OUTCOMES = ("image_change", "random_features")  # what the forward models predict (explorers.image_change, RandomFeatureChange)
TUNING_SEEDS = (0, 1, 2)  # the seeds settings are chosen on
REPORTED_SEEDS = (3, 4, 5, 6, 7)  # the fresh seeds every reported number comes from
POLICY_STEPS_GRID = (1, 4, 16)  # the policy's steps a round that each method was tuned over
# Each method's policy steps a round: the best of POLICY_STEPS_GRID on the tuning seeds of the 2D table, by the
# mean interaction rate over 1,000 samples (`make tabletop-tuning`; `best_policy_steps` reads it off the runs, and
# notebook 04 prints each method's rates). The differentiable policy's gradient needs no new sample; REINFORCE's
# steps after the first reuse the round's samples.
POLICY_STEPS = {
    "differentiable": 16,
    "differentiable_exact": 16,
    "reinforce_curiosity": 4,
    "reinforce_disagreement": 1,
    "reinforce_plain": 1,  # by its definition
    "random": 1,
}
LR_POLICY_DEFAULT = 3e-3  # every policy's Adam learning rate: the better of 1e-3 and 3e-3 on the tuning seeds
LR_POLICY_GRID = (1e-3, 3e-3, 1e-2)  # the learning rates reinforce_plain, with no policy steps to tune, was tuned over
# reinforce_plain's learning rate: the best of LR_POLICY_GRID on the tuning seeds of the 2D table (`make
# tabletop-plain-tuning`, `best_learning_rate`): its advantage is not scaled by the rewards' std, so the size of
# its step follows the rewards' scale, and the one setting it has is tuned as the others' policy steps were (the
# best, 1e-2, is the grid's largest: a larger one might serve it better still, which could only favour REINFORCE)
LR_POLICY = {"reinforce_plain": 1e-2}
ENTROPY_COEF = 0.1  # every learning policy's entropy bonus (in units of its maximum), but reinforce_plain's (0)
FEATURE_DIM = 8  # random features of the "random_features" outcome: as many numbers as image_change's 2 x 4
CAMERA_NOISE = 8.0  # the camera noise of the random-features setup: intensity levels of 255, about 3%
# The setups the methods are compared in, each a departure from the course's (the outcome image_change, a
# noise-free camera, 32 px and 8 orientations: 16,384 actions): what the forward models predict (fixed random
# features of a noisy camera's images, as the paper's robot predicts an image embedding), and a larger action space.
SETUPS = {
    "course": {},
    "random_features": {"outcome": "random_features", "camera_noise": CAMERA_NOISE},
    # 65,536 actions, 4 times the course's: the straight-through policy's cost grows with the actions (its wall
    # times a run: data/README's provenance table), so larger spaces are left to notebook 07's "going further"
    "large_actions": {"size": 64, "rotations": 8},
}
# In each new setup, the methods whose policy steps a round are tuned there over POLICY_STEPS_GRID as POLICY_STEPS
# was (seeds 0-2 of the 2D table, `make tabletop-setups-tuning`), and the steps chosen (`best_policy_steps`
# with the setup; notebook 07 checks them against the runs). In the large action space the straight-through
# policy keeps the course's 16 untuned (its runs there are the course's slowest), so REINFORCE alone is tuned:
# a choice that can only favour REINFORCE.
SETUP_TUNED = {"random_features": ("differentiable", "reinforce_curiosity"), "large_actions": ("reinforce_curiosity",)}
SETUP_POLICY_STEPS = {
    "random_features": {"differentiable": 16, "reinforce_curiosity": 4},
    "large_actions": {"differentiable": 16, "reinforce_curiosity": 4},
}
# the methods compared in each new setup: the paper's straight-through policy and the stronger REINFORCE, and in the
# larger action space the floor (random actions do not see the outcome or the camera)
SETUP_METHODS = {
    "random_features": ("differentiable", "reinforce_curiosity"),
    "large_actions": ("differentiable", "reinforce_curiosity", "random"),
}
# each budget's departures from TabletopConfig's defaults (the paper's sizes)
SIZES = {
    "quick": dict(
        samples=200,
        size=32,
        rotations=4,
        model_width=16,
        batch_size=16,
        model_steps=1,
        policy_batch=4,
        log_every=40,
        evaluate_after=120,
    ),
    "course": dict(samples=1000, size=32, rotations=8, model_width=16, batch_size=16, policy_batch=4, log_every=40),
    "paper": {},
}


@dataclass
class TabletopConfig:
    """One exploring agent on a table; `for_budget` gives the quick, course and paper sizes."""

    table: str = "2d"  # "2d" (pymunk) or "3d" (MuJoCo)
    method: str = "differentiable"  # one of METHODS
    outcome: str = "image_change"  # what the forward models predict, one of OUTCOMES
    camera_noise: float = 0.0  # std of the camera's pixel noise, intensity levels of 255 (TabletopEnv)
    camera_shift: int = 0  # the most pixels the camera's image moves each way at random (TabletopEnv)
    samples: int = 10_000  # actions taken on the table in all (the x axis of the paper's figure)
    seed: int = 0
    size: int = 224  # pixels a side of the image and of the action grid (the paper's 224)
    rotations: int = 16  # orientations of each primitive (the paper's 16 push + 16 grasp)
    n_objects: int = 1  # objects on the table (the MuJoCo figure's 1; the held-out test's 3)
    object_set: str = "train"  # "train" (20 shapes) or "held_out" (10)
    episode_steps: int = 10  # actions before the table is reset
    n_envs: int = 4  # tables acted on at once, one policy call for all; each learning step sees their transitions
    k: int = 5  # ensemble members (disagreement)
    model_width: int = 32  # channels of each forward model
    policy_width: int = 16  # channels of the policy's FCN
    lr_policy: float | None = None  # the policy's Adam learning rate; None: the method's own (LR_POLICY)
    lr_model: float = 1e-3
    batch_size: int = 32  # minibatch of the models' steps, drawn from the replay buffer
    model_steps: int = 4  # the models' minibatch steps after each round of n_envs samples, for every method
    policy_steps: int | None = None  # the policy's steps after each round; None: the method's own (`POLICY_STEPS`)
    policy_batch: int = 8  # states of the differentiable policy's steps, drawn from the replay buffer
    policy_samples: int = 16  # straight-through samples per state of "differentiable" (eq. 2's estimate, averaged)
    entropy_coef: float | None = None  # weight of the policy's entropy bonus; None: ENTROPY_COEF, 0 for reinforce_plain
    log_every: int = 100  # samples per logged row
    evaluate_after: int = 700  # samples after which the policy is kept for the held-out test (the paper's 700)
    # the budget whose sizes the run was given (its name says where they differ); default course, as the committed
    # runs, made before the field, were
    budget: str = "course"

    def __post_init__(self):
        budget.validate(self.budget)
        if self.table not in TABLES:
            raise ValueError(f"unknown table {self.table!r}: choose one of {', '.join(TABLES)}")
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}: choose one of {', '.join(METHODS)}")
        if self.outcome not in OUTCOMES:
            raise ValueError(f"unknown outcome {self.outcome!r}: choose one of {', '.join(OUTCOMES)}")
        if self.policy_steps is None:
            self.policy_steps = POLICY_STEPS[self.method]
        if self.lr_policy is None:
            self.lr_policy = LR_POLICY.get(self.method, LR_POLICY_DEFAULT)
        if self.entropy_coef is None:
            self.entropy_coef = 0.0 if self.method == "reinforce_plain" else ENTROPY_COEF
        if self.method == "reinforce_plain" and (self.policy_steps, self.entropy_coef) != (1, 0.0):
            raise ValueError(
                f"reinforce_plain takes one policy step a round and no entropy bonus by its definition, "
                f"got policy_steps {self.policy_steps} and entropy_coef {self.entropy_coef}: use reinforce_curiosity for those"
            )
        if self.size < MIN_SIZE:
            raise ValueError(f"size must be at least {MIN_SIZE} pixels, got {self.size}")
        if not 0 <= self.camera_shift < self.size // 4:
            raise ValueError(
                f"camera_shift must lie in [0, {self.size // 4 - 1}] pixels at size {self.size}, got {self.camera_shift}"
            )
        if not self.lr_policy > 0:
            raise ValueError(f"lr_policy must be above 0, got {self.lr_policy}")
        if self.policy_steps < 1 or self.model_steps < 1:
            raise ValueError(
                f"policy_steps and model_steps must be at least 1, got {self.policy_steps} and {self.model_steps}"
            )
        if self.log_every % self.n_envs or self.samples % self.log_every:
            raise ValueError(
                f"samples ({self.samples}) must be a multiple of log_every ({self.log_every}), "
                f"and log_every of n_envs ({self.n_envs})"
            )

    @classmethod
    def for_budget(cls, name: str | None = None, **overrides) -> "TabletopConfig":
        name = budget.resolve(name)
        return cls(**{**SIZES[name], "budget": name, **overrides})

    @property
    def run_name(self) -> str:
        """Table, method, then where they are not the defaults the image's size and orientations, the outcome,
        the camera's noise and shift and the learning rate; policy steps, seed."""
        sized = SIZES[self.budget]
        departures = [
            f"{self.size}px-r{self.rotations}"
            if (self.size, self.rotations) != (sized.get("size", 224), sized.get("rotations", 16))
            else "",
            "features" if self.outcome == "random_features" else "",
            f"noise{self.camera_noise:g}" if self.camera_noise else "",
            f"shift{self.camera_shift}" if self.camera_shift else "",
            f"lr{self.lr_policy:g}" if self.lr_policy != LR_POLICY_DEFAULT else "",
        ]
        return "-".join([self.table, self.method, *filter(None, departures), f"{self.policy_steps}steps", f"seed{self.seed}"])

    @classmethod
    def add_flags(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--table", choices=sorted(TABLES), required=True, help="2d (pymunk) or 3d (MuJoCo)")
        parser.add_argument("--method", choices=METHODS, required=True)
        parser.add_argument("--seed", type=command.SEED, default=0)
        parser.add_argument(
            "--outcome", choices=OUTCOMES, default=None, help="what the forward models predict (default: image_change)"
        )
        for field, kind, help_text in cls._optional_flags():
            parser.add_argument(f"--{field.replace('_', '-')}", type=kind, default=None, help=help_text)

    @staticmethod
    def _optional_flags() -> tuple[tuple[str, Callable, str], ...]:
        """(field, argparse type, help) of each flag that, left out, keeps the budget's (or the method's) value."""
        steps = ", ".join(f"{m} {n}" for m, n in POLICY_STEPS.items() if m != "random")
        return (
            ("samples", command.RUN_LENGTH, "actions on the table in all (default: the budget's)"),
            ("size", command.COUNT, "pixels a side of the image and the action grid (default: the budget's)"),
            ("rotations", command.COUNT, "orientations of each primitive (default: the budget's)"),
            ("camera_noise", command.coefficient, "std of the camera's pixel noise, intensity levels of 255 (default: 0)"),
            ("camera_shift", command.at_least(0), "the most pixels the camera's image moves each way at random (default: 0)"),
            (
                "lr_policy",
                command.step_size,
                f"the policy's Adam learning rate (default: {LR_POLICY_DEFAULT:g}; "
                f"reinforce_plain's tuned {LR_POLICY['reinforce_plain']:g})",
            ),
            (
                "policy_steps",
                command.COUNT,
                f"the policy's steps after each round of samples (default: the method's tuned ones, {steps})",
            ),
        )

    @classmethod
    def from_flags(cls, flags: argparse.Namespace, budget_name: str) -> "TabletopConfig":
        optional = ["outcome", *(field for field, _, _ in cls._optional_flags())]
        config = cls.for_budget(
            budget_name,
            table=flags.table,
            method=flags.method,
            seed=flags.seed,
            **command.given(flags, **{field: field for field in optional}),
        )
        refuse_beyond_memory(config)  # before the run's files are made or anything is built
        return config

    def env_kwargs(self, **overrides) -> dict:
        return {
            "size": self.size,
            "rotations": self.rotations,
            "n_objects": self.n_objects,
            "object_set": self.object_set,
            "max_steps": self.episode_steps,
            "camera_noise": self.camera_noise,
            "camera_shift": self.camera_shift,
            **overrides,
        }


def make_outcome(config: TabletopConfig, first_images: np.ndarray) -> tuple[Callable, int]:
    """What the forward models predict, and its size: `explorers.image_change`, or the change of fixed random
    features (`explorers.RandomFeatureChange`, standardised by the run's first images, weights from its seed)."""
    if config.outcome == "image_change":
        return explorers.image_change, 2 * first_images.shape[1]
    (seed,) = derived_seeds(config.seed, 1, "outcome features")
    return explorers.RandomFeatureChange(first_images, FEATURE_DIM, seed), FEATURE_DIM


def make_explorer(config: TabletopConfig, first_images: np.ndarray, n_actions: int) -> explorers.Explorer:
    """The method's explorer: its policy and forward models at the config's sizes, predicting `make_outcome`'s
    outcome; `first_images` uint8 [N, C, H, W], the run's first observations."""
    if config.method == "random":
        return explorers.RandomExplorer(n_actions, config.seed)
    obs_shape = tuple(first_images.shape[1:])
    outcome, outcome_dim = make_outcome(config, first_images)
    member = lambda: ActionMapForwardNet(obs_shape, config.rotations, config.model_width, outputs=outcome_dim)
    if config.method in ("reinforce_curiosity", "reinforce_plain"):
        models = explorers.ForwardModel(member())
    else:
        models = ForwardEnsemble(config.k, outcome_dim, n_actions, member=member)
    policy = RotatedFCNPolicy(obs_shape, config.rotations, config.policy_width)
    common = dict(
        lr_policy=config.lr_policy,
        lr_model=config.lr_model,
        batch_size=config.batch_size,
        model_steps=config.model_steps,
        policy_steps=config.policy_steps,
        entropy_coef=config.entropy_coef,
        capacity=max(config.samples, config.batch_size),
        seed=config.seed,
    )
    if config.method.startswith("differentiable"):
        samples = None if config.method == "differentiable_exact" else config.policy_samples
        return explorers.DifferentiableDisagreement(
            policy, models, outcome, policy_batch=config.policy_batch, policy_samples=samples, **common
        )
    reward = "disagreement" if config.method == "reinforce_disagreement" else "prediction_error"
    baseline = "mean" if config.method == "reinforce_plain" else "mean_std"
    return explorers.Reinforce(policy, models, outcome, reward=reward, baseline=baseline, **common)


def make_tables(config: TabletopConfig, **env_overrides) -> gym.vector.SyncVectorEnv:
    """`n_envs` tables, each reset in the same step when its episode ends."""
    return make_vector_env(partial(gym.make, TABLES[config.table], **config.env_kwargs(**env_overrides)), config.n_envs)


def _step(tables: gym.vector.SyncVectorEnv, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Act on every table: (the next observations the explorer learns from, the observations to act on next,
    which actions touched an object)."""
    obs, _, terminated, truncated, info = tables.step(actions)
    next_obs, touched, ended = obs.copy(), np.asarray(info["interaction"], dtype=bool), terminated | truncated
    if ended.any():  # those tables were reset in this step: their transition ends in the final observation
        next_obs[ended] = np.stack(info["final_obs"][ended])
        touched[ended] = np.asarray(info["final_info"]["interaction"], dtype=bool)[ended]
    return next_obs, obs, touched


def least_memory(config: TabletopConfig) -> int:
    """Bytes a run cannot do without, whatever else it allocates: its replay buffer's images (RGB-D, a byte a channel,
    an image and its next for every sample) and one policy step's outcome maps (float32, every member's prediction of
    every action's outcome for each of its states), both growing with the square of the size."""
    image = 4 * config.size**2
    actions = 2 * config.rotations * config.size**2
    maps = 4 * config.k * config.policy_batch * actions * FEATURE_DIM  # FEATURE_DIM: either outcome's numbers
    return 2 * image * max(config.samples, config.batch_size) + maps


def refuse_beyond_memory(config: TabletopConfig) -> None:
    """Refuse a run that this machine's memory cannot hold, before it is built (rather than fail in the building)."""
    needed, physical = least_memory(config), os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if needed > physical:
        raise ValueError(
            f"size {config.size} needs at least {needed / 2**30:,.1f} GiB (the replay buffer's images and one policy "
            f"step's outcome maps), more than this machine's {physical / 2**30:.1f} GiB: give a smaller --size "
            f"(the paper's is 224)"
        )


class TabletopRun(ResumableRun):
    """One method on one table: `train()` takes `config.samples` actions, logging a row every `log_every`.

    The policy is kept as it was after `config.evaluate_after` samples, for `evaluate` (the paper keeps its
    robot's checkpoint "after 700 robot interactions with the environment": actions, which every method
    spends alike). A run pickles without its tables (MuJoCo's renderer does not pickle): loaded from a
    checkpoint it sets new tables.
    """

    LENGTH = "samples"
    RESUMED = "new tables, set from the run's seed and its row count: the rows from here differ from an unbroken run's"

    def __init__(self, config: TabletopConfig):
        seed_everything(config.seed)
        self.config = config
        self.samples_done, self.interactions, self.rows = 0, 0, []
        self.wall_seconds, self.kept_policy, self.kept_at = 0.0, None, None
        self._set_tables()
        self.explorer = make_explorer(config, self.obs, int(self.tables.single_action_space.n))

    def _set_tables(self) -> None:
        self.tables = make_tables(self.config)
        # a new stream of table layouts on every (re)start: from the run's seed and the rows made before it
        self.obs, _ = self.tables.reset(seed=derived_seeds(self.config.seed, self.config.n_envs, "tables", len(self.rows)))

    def __getstate__(self) -> dict:
        return {name: value for name, value in self.__dict__.items() if name not in ("tables", "obs")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._set_tables()

    @property
    def rows_total(self) -> int:
        return self.config.samples // self.config.log_every

    def next_row(self) -> dict:
        """`log_every` more actions, learning after each round of `n_envs`; returns the logged row."""
        start, touched_in_block, logged = time.perf_counter(), 0, {}
        for _ in range(self.config.log_every // self.config.n_envs):
            actions = self.explorer.act(self.obs)
            next_obs, following, touched = _step(self.tables, actions)
            logged = self.explorer.learn(self.obs, actions, next_obs)
            self.obs = following
            touched_in_block += int(touched.sum())
            self.interactions += int(touched.sum())
            self.samples_done += self.config.n_envs
            if self.kept_at is None and self.samples_done >= self.config.evaluate_after:
                self.kept_policy, self.kept_at = copy.deepcopy(getattr(self.explorer, "policy", None)), self.samples_done
        seconds = time.perf_counter() - start
        self.wall_seconds += seconds
        row = {
            "samples": self.samples_done,
            "interaction_rate": touched_in_block / self.config.log_every,
            "interactions": self.interactions,
            **logged,
            "samples_per_second": self.config.log_every / seconds,
        }
        self.rows.append(row)
        return row

    def postfix(self, row: dict) -> dict:
        return {"rate": f"{row['interaction_rate']:.2f}"}

    def length(self) -> dict:
        return {"samples": self.samples_done, "interactions": self.interactions}

    def summary(self) -> dict:
        """The held-out test of the kept policy (or of the last, if the run never reached `evaluate_after`)."""
        return {
            "held_out_rate": evaluate(self),
            "evaluated_after_samples": self.kept_at or self.samples_done,
            "reached_evaluate_after": self.kept_at is not None,
        }


def evaluate(
    run: TabletopRun, object_set: str = "held_out", n_objects: int = 3, steps: int = 80, reset_every: int = 10
) -> float:
    """The held-out test of section 5.3: the share of `steps` actions of the run's kept policy (sampled, no
    learning; the last policy if none was kept) that touch one of `n_objects` objects of `object_set`, the
    table reset every `reset_every`. Random actions for the random method.

    The tables and the action draws come from the run's seed: every method of one seed meets the same
    tables, and each seed other ones."""
    config = run.config
    env = gym.make(
        TABLES[config.table], **config.env_kwargs(n_objects=n_objects, object_set=object_set, max_steps=reset_every)
    )
    policy = run.kept_policy or getattr(run.explorer, "policy", None)
    episodes = steps // reset_every
    *table_seeds, action_seed = derived_seeds(config.seed, episodes + 1, "held_out")
    generator, rng = torch.Generator().manual_seed(action_seed), np.random.default_rng(action_seed)
    touched = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=table_seeds[episode])
        for _ in range(reset_every):
            action = (
                explorers.sample_actions(policy, obs[None], generator)[0]
                if policy is not None
                else rng.integers(env.action_space.n)
            )
            obs, _, _, _, info = env.step(int(action))
            touched += info["interaction"]
    env.close()
    return touched / (episodes * reset_every)


def samples_to_reach(rows: list[dict], rate: float) -> float:
    """The number of samples after which a run's logged interaction rate first reaches `rate` (inf if never)."""
    for row in rows:
        if row["interaction_rate"] >= rate:
            return float(row["samples"])
    return float("inf")


def mean_interaction_rate(rows: list[dict]) -> float:
    """The share of all a run's actions that touched an object: how fast it came to touch, and whether it kept on."""
    return rows[-1]["interactions"] / rows[-1]["samples"]


RATE = 0.5  # the interaction rate whose first crossing the comparisons count samples to
SENSITIVITY_RATES = (0.3, 0.4, 0.5, 0.6, 0.7)  # the goals at which a samples-to-RATE verdict is read again
REPORTED_SAMPLES = 1000  # the length of every run of the sweeps
NEVER = REPORTED_SAMPLES + SIZES["course"]["log_every"]  # where a run that never reached RATE is counted (a restricted mean)


def setup_settings(setup: str) -> dict:
    """The config fields that make a setup of SETUPS, all of them (the course's values where it keeps them)."""
    if setup not in SETUPS:
        raise ValueError(f"unknown setup {setup!r}: choose one of {', '.join(SETUPS)}")
    course = SIZES["course"]
    return {
        "outcome": "image_change",
        "camera_noise": 0.0,
        "camera_shift": 0,
        "size": course["size"],
        "rotations": course["rotations"],
        **SETUPS[setup],
    }


def setup_flags(setup: str) -> list[str]:
    """The command-line flags that make a run of the setup (`python -m minilib tabletop ...`)."""
    setup_settings(setup)  # an unknown setup is refused there
    text = lambda value: f"{value:g}" if isinstance(value, float) else str(value)  # noqa: E731
    return [part for field, value in SETUPS[setup].items() for part in (f"--{field.replace('_', '-')}", text(value))]


def setup_policy_steps(setup: str, method: str) -> int:
    """A method's policy steps a round in a setup: tuned there (SETUP_POLICY_STEPS), else the course's."""
    return SETUP_POLICY_STEPS.get(setup, {}).get(method, POLICY_STEPS[method])


def in_setup(runs: list[Run], setup: str = "course", **where) -> list[Run]:
    """The runs made in a setup of SETUPS (and matching `where`, `Run.matches`)."""
    settings = {**setup_settings(setup), **where}
    return [run for run in runs if run.matches(**settings)]


def _best(runs: list[Run], field: str, grid: tuple, methods: tuple[str, ...], seeds: tuple[int, ...], **where) -> dict:
    """For each method, the value of `field` of `grid` with the highest mean interaction rate over `seeds`, of
    the runs that match `where` (ties to the earlier value of the grid); a method that lacks a run is left out."""
    best = {}
    for method in methods:
        scores = {}
        for value in grid:
            found = [run.rows for run in runs if run.matches(method=method, seed=seeds, **{field: value}, **where)]
            if len(found) == len(seeds):
                scores[value] = np.mean([mean_interaction_rate(rows) for rows in found])
        if len(scores) == len(grid):
            best[method] = max(grid, key=lambda value: (scores[value], -grid.index(value)))
    return best


def best_policy_steps(
    runs: list[Run], table: str = "2d", seeds: tuple[int, ...] = TUNING_SEEDS, setup: str = "course"
) -> dict[str, int]:
    """Each steps-tuned method's policy steps a round, of POLICY_STEPS_GRID, with the highest mean interaction rate
    over `seeds` on `table` in `setup` (ties to the fewer steps), from `results.load_runs("tabletop")`; how
    POLICY_STEPS was chosen."""
    return _best(in_setup(runs, setup), "policy_steps", POLICY_STEPS_GRID, STEPS_TUNED_METHODS, seeds, table=table)


def best_learning_rate(runs: list[Run], table: str = "2d", seeds: tuple[int, ...] = TUNING_SEEDS) -> dict[str, float]:
    """reinforce_plain's learning rate, of LR_POLICY_GRID, with the highest mean interaction rate over `seeds` on
    `table` (ties to the smaller rate): how LR_POLICY was chosen."""
    return _best(in_setup(runs), "lr_policy", LR_POLICY_GRID, ("reinforce_plain",), seeds, table=table)


def course_runs(runs: list[Run]) -> list[Run]:
    """The runs of the course's setup, each method at its own learning rate (LR_POLICY): the plain REINFORCE's
    runs at the other rates of its tuning left out."""
    return [run for run in in_setup(runs) if run.config.lr_policy == LR_POLICY.get(run.config.method, LR_POLICY_DEFAULT)]


def fresh_runs(
    runs: list[Run], table: str, method: str, setup: str = "course", seeds: tuple[int, ...] = REPORTED_SEEDS
) -> list[Run]:
    """Each seed's run of a method in a setup, at its tuned steps and learning rate, in the order of `seeds`; a missing
    or short run is refused, naming the sweep that makes it."""
    tuned = dict(policy_steps=setup_policy_steps(setup, method), lr_policy=LR_POLICY.get(method, LR_POLICY_DEFAULT))
    found = {run.config.seed: run for run in in_setup(runs, setup, table=table, method=method, seed=seeds, **tuned)}
    missing = [seed for seed in seeds if seed not in found]
    if missing:
        grid = "tabletop-results" if setup == "course" else "tabletop-setups"
        raise ValueError(f"no {setup} run of {method} on the {table} table for seeds {missing}: make {grid} first")
    short = [seed for seed in seeds if found[seed].rows[-1]["samples"] != REPORTED_SAMPLES]
    if short:
        raise ValueError(
            f"the {setup} runs of {method} on the {table} table for seeds {short} are not {REPORTED_SAMPLES:,} samples long"
        )
    return [found[seed] for seed in seeds]


def samples_to_rate(
    runs: list[Run],
    table: str,
    method: str,
    setup: str = "course",
    seeds: tuple[int, ...] = REPORTED_SEEDS,
    rate: float = RATE,
) -> np.ndarray:
    """Samples to `rate` of each seed's run of a method in a setup (`fresh_runs`), inf for a run that never got there."""
    return np.array([samples_to_reach(run.rows, rate) for run in fresh_runs(runs, table, method, setup, seeds)])


def _censored_ratio(a: np.ndarray, b: np.ndarray) -> statistics.Interval:
    """`statistics.ratio` of samples to RATE, a run that never got there counted one logged block past the end (a
    ratio of restricted means, not a bound)."""
    return statistics.ratio(a, b, censored_at=NEVER)


def threshold_sensitivity(
    runs: list[Run], table: str, slower: str, faster: str, setup: str = "course", rates: tuple[float, ...] = SENSITIVITY_RATES
) -> dict[float, statistics.Interval]:
    """The ratio of `slower`'s samples to a rate over `faster`'s (as in `claims`) at each of `rates`: a samples-to-goal
    ratio counts the first logged block whose noisy rate crosses the goal, so its verdict is read beside how it
    moves with the goal."""
    return {
        rate: statistics.ratio(
            *(samples_to_rate(runs, table, method, setup, rate=rate) for method in (slower, faster)), censored_at=NEVER
        )
        for rate in rates
    }


def gap_change_sensitivity(
    runs: list[Run],
    setup: str,
    slower: str = "reinforce_curiosity",
    faster: str = "differentiable",
    rates: tuple[float, ...] = SENSITIVITY_RATES,
) -> dict[float, statistics.Interval]:
    """`setup_claims`' "the setup widens the gap" (the ratio in `setup` over the course setup's, 2D table) at each of
    `rates`, as `threshold_sensitivity` reads a ratio."""
    groups = [(method, chosen) for chosen in (setup, "course") for method in (slower, faster)]
    return {
        rate: statistics.change_of_ratio(
            *(samples_to_rate(runs, "2d", method, chosen, rate=rate) for method, chosen in groups), censored_at=NEVER
        )
        for rate in rates
    }


def sensitivity_summary(by_rate: dict[float, statistics.Interval], null: float = 1.0) -> str:
    """One line for `threshold_sensitivity`: the range of the ratio and of its interval's low end over the rates, and
    the verdict against `null` at each rate, one letter a rate (statistics.VERDICT_LETTERS)."""
    estimates, lows = [i.estimate for i in by_rate.values()], [i.low for i in by_rate.values()]
    letters = "".join(statistics.VERDICT_LETTERS[i.above(null)] for i in by_rate.values())
    rates = list(by_rate)
    return (
        f"at goals {rates[0]:.1f}-{rates[-1]:.1f}: ratio {min(estimates):.2f}-{max(estimates):.2f}, "
        f"low end {min(lows):.2f}-{max(lows):.2f}, verdicts {letters}"
    )


def claims(runs: list[Run]) -> dict[tuple[str, str], tuple[statistics.Interval, str]]:
    """The paper's tabletop claims (its MuJoCo figure and held-out test, sections 4 and 5.3) and this project's on the
    fresh seeds of both tables of the course's setup: samples to RATE as ratios of geometric means (`_censored_ratio`),
    mean and held-out interaction rates as differences of means, each with a Welch 95% interval over seeds. Keys
    (table, claim); values (interval, verdict)."""
    samples = lambda table, method: samples_to_rate(runs, table, method)  # noqa: E731
    rates = lambda table, method: [mean_interaction_rate(run.rows) for run in fresh_runs(runs, table, method)]  # noqa: E731
    held = lambda table, method: [run.manifest["held_out_rate"] for run in fresh_runs(runs, table, method)]  # noqa: E731
    found = {}
    for table in ("3d", "2d"):
        faster = _censored_ratio(samples(table, "reinforce_curiosity"), samples(table, "differentiable"))
        found[table, f"the differentiable policy reaches {RATE:.0%} in fewer samples than REINFORCE curiosity (x, vs 1)"] = (
            faster,
            faster.above(1),
        )
        found[table, "... an order of magnitude fewer (the same ratio, vs 10)"] = (faster, faster.above(10))
        more = statistics.difference(rates(table, "differentiable"), rates(table, "reinforce_curiosity"))
        found[table, "the differentiable policy touches more often over the run than REINFORCE curiosity"] = (
            more,
            more.above(),
        )
        for baseline in ("random", "reinforce_curiosity"):
            above = statistics.difference(held(table, "differentiable"), held(table, baseline))
            found[table, f"held out, the differentiable policy touches more often than {baseline}"] = (above, above.above())
        collapse = statistics.difference(held(table, "random"), held(table, "reinforce_curiosity"))
        found[table, "held out, REINFORCE curiosity touches less often than random (the paper's collapse)"] = (
            collapse,
            collapse.above(),
        )
        exact = _censored_ratio(samples(table, "differentiable"), samples(table, "differentiable_exact"))
        found[
            table, f"the exact expectation reaches {RATE:.0%} in fewer samples than the straight-through estimate (x, vs 1)"
        ] = (exact, exact.above(1))
    return found


def setup_claims(
    runs: list[Run], setups: tuple[str, ...] = ("random_features", "large_actions")
) -> dict[tuple[str, str], tuple[statistics.Interval, str]]:
    """Whether a setup that may favour REINFORCE made the tabletop's verdict: in each new setup of the 2D table
    (of `setups`), the ratio of the samples REINFORCE curiosity needs to RATE over those the straight-through policy
    needs, a ratio of geometric means over the fresh seeds (a run that never got there counted at NEVER), and whether the
    setup widens the gap (`statistics.change_of_ratio` over the course setup's). Keys (setup, claim); values
    (interval, verdict)."""
    unknown = [setup for setup in setups if setup not in SETUPS or setup == "course"]
    if unknown:
        raise ValueError(f"unknown new setup {unknown[0]!r}: choose from {', '.join(s for s in SETUPS if s != 'course')}")
    pair = ("reinforce_curiosity", "differentiable")
    course = [samples_to_rate(runs, "2d", m) for m in pair]
    claims = {}
    for setup in setups:
        against = [samples_to_rate(runs, "2d", m, setup) for m in pair]
        faster = _censored_ratio(*against)
        claims[
            setup, f"the straight-through policy reaches {RATE:.0%} in fewer samples than REINFORCE curiosity (x, vs 1)"
        ] = (
            faster,
            faster.above(1),
        )
        claims[setup, "... an order of magnitude fewer (the same ratio, vs 10)"] = (faster, faster.above(10))
        wider = statistics.change_of_ratio(*against, *course, censored_at=NEVER)
        claims[setup, "the setup widens the gap: the ratio over the course setup's (x, vs 1)"] = (wider, wider.above(1))
    return claims


def plain_claims(runs: list[Run]) -> dict[tuple[str, str], tuple[statistics.Interval, str]]:
    """The plain REINFORCE of the paper's text against the straight-through policy and against the tuned REINFORCE
    curiosity, on the fresh seeds of both tables: ratios of samples to RATE as in `setup_claims`. Keys (table,
    claim); values (interval, verdict)."""
    claims = {}
    for table in ("3d", "2d"):
        plain = samples_to_rate(runs, table, "reinforce_plain")
        faster = _censored_ratio(plain, samples_to_rate(runs, table, "differentiable"))
        claims[table, f"the straight-through policy reaches {RATE:.0%} in fewer samples than plain REINFORCE (x, vs 1)"] = (
            faster,
            faster.above(1),
        )
        claims[table, "... an order of magnitude fewer (the same ratio, vs 10)"] = (faster, faster.above(10))
        stronger = _censored_ratio(plain, samples_to_rate(runs, table, "reinforce_curiosity"))
        claims[table, "the tuned REINFORCE curiosity is the stronger baseline: fewer samples than the plain one (x, vs 1)"] = (
            stronger,
            stronger.above(1),
        )
    return claims


def _tabletop(table: str, method: str, seed: int, *flags: str) -> list[str]:
    """One tabletop run of the sweeps: 1,000 samples, as every committed tabletop run."""
    return ["tabletop", "--table", table, "--method", method, "--seed", str(seed), "--samples", "1000", *flags]


# the grids of runs that `python -m minilib sweep <grid>` makes (the Makefile's targets)
GRIDS: dict[str, list[list[str]]] = {
    # notebook 04: the tuning of the policy steps a round on seeds 0-2 of the 2D table, the longest runs first
    "tabletop-tuning": [
        _tabletop("2d", m, s, "--policy-steps", str(n))
        for n in sorted(POLICY_STEPS_GRID, reverse=True)
        for m in STEPS_TUNED_METHODS
        for s in TUNING_SEEDS
    ]
    + [_tabletop("2d", "random", s, "--policy-steps", "1") for s in TUNING_SEEDS],
    # notebook 04: every method at its tuned steps on the fresh seeds 3-7 of both tables
    "tabletop-results": [_tabletop(t, m, s) for t in ("3d", "2d") for m in METHODS for s in REPORTED_SEEDS],
    # notebook 07, is the verdict the method or the setup: the plain REINFORCE's learning rate (LR_POLICY) on
    # seeds 0-2 of the 2D table; its fresh seeds, a method of the course's setup, are tabletop-results' on both tables
    "tabletop-plain-tuning": [
        _tabletop("2d", "reinforce_plain", s, "--lr-policy", f"{lr:g}") for lr in LR_POLICY_GRID for s in TUNING_SEEDS
    ],
    # ... each new setup's policy steps (SETUP_POLICY_STEPS) on seeds 0-2 of the 2D table, the costliest first
    "tabletop-setups-tuning": [
        _tabletop("2d", m, s, *setup_flags(setup), "--policy-steps", str(n))
        for setup in ("large_actions", "random_features")
        for m in SETUP_TUNED[setup]
        for n in sorted(POLICY_STEPS_GRID, reverse=True)
        for s in TUNING_SEEDS
    ],
    # ... and on the fresh seeds 3-7 each new setup's methods at their tuned steps
    "tabletop-setups": [
        _tabletop("2d", m, s, *setup_flags(setup), "--policy-steps", str(setup_policy_steps(setup, m)))
        for setup in ("large_actions", "random_features")
        for m in SETUP_METHODS[setup]
        for s in REPORTED_SEEDS
    ],
}

EXPERIMENT = command.Experiment(
    "tabletop",
    TabletopConfig,
    TabletopRun,
    help="One exploring method on a tabletop; one CSV row per logged block of samples, the held-out test at the end",
    grids=GRIDS,
)
