"""PPO on MinAtar driven by intrinsic reward alone: the paper's Atari claims (sections 5.1 and 5.2 C) at laptop scale.

The same agent as `experiments.atari` (intrinsic-only PPO, one value head, the rewards on fixed random
features of the standardised observation, sticky probability 0.25), sized for a 10x10 game: the policy is
MinAtar's own network (one 3x3 conv of 16 channels, then 128 units; Young & Tian 2019) and the forward
models are one residual block of 128 units on 64 random features. The games chosen for the claims,
Breakout, Space Invaders and Freeway, are deterministic given their start (Freeway re-draws its cars'
speeds after each crossing): with sticky 0 the only randomness is the reset, as in the paper's sanity
check; Asterix and Seaquest spawn enemies at random on every step.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Callable, ClassVar

import numpy as np

from minilib import ppo, statistics
from minilib.envs.minatar import GAMES, STICKY_PROBABILITY, make_minatar, minatar_game
from minilib.envs.vector import make_vector_env
from minilib.experiments import command, random_agent
from minilib.experiments.finished import Run, read_runs
from minilib.experiments.runs import GameExplorationConfig, PPORun, reward_builder
from minilib.experiments.store import RESULTS_DIR
from minilib.normalize import REWARD_NORMS
from minilib.seeding import seed_everything

MINATAR_CONV = ((16, 3, 1),)  # MinAtar's network: one 3x3 conv, 16 channels, stride 1
MINATAR_POLICY = dict(conv=MINATAR_CONV, hidden=128)  # and one hidden layer of 128 units (Young & Tian 2019)
CLAIM_GAMES = ("breakout", "space_invaders", "freeway")  # deterministic given their start (module docstring)
REPORTED_SEEDS = (1, 2, 3, 4, 5)  # the grid's seeds; seed 0 only chose the runs' length
COMPARED_REWARDS = ("disagreement", "prediction_error")  # the two rewards the paper's claims compare
GRID_STEPS = 300_000  # the length of every run of the grid (make minatar-results)
SCALE_GAMES = ("space_invaders", "breakout")  # the scale curve's games: their runs taken past the grid's length
SCALE_STEPS = 3_000_000  # the length the scale curve's runs are made to (the Makefile's SCALE_STEPS)
SCALE_RESULTS_DIR = RESULTS_DIR / "scale"  # where they are made, from their start (the Makefile's SCALE_WHERE)
SCALE_WINDOW = 100_000  # agent steps of each window of the scale curve and of the mechanism's ratios (49 updates)
# the differentiable term in PPO (paper section 5.3 A, tested there on Enduro) on two claim games, with sticky actions,
# on fresh seeds of its own, every arm made at one commit (notebook 06)
DIFFERENTIABLE_GAMES, DIFFERENTIABLE_SEEDS = ("breakout", "space_invaders"), (6, 7, 8, 9, 10)
# its weight, tuned after the runs at weight 1 (the surrogate's gradient norm) collapsed the policy: the best of
# DIFFERENTIABLE_WEIGHTS on seed 0 of both games (`best_differentiable_coef`), then reported on seeds 6-10 like weight 1
DIFFERENTIABLE_WEIGHTS, DIFFERENTIABLE_TUNING_SEEDS = (0.01, 0.1, 1.0), (0,)
TUNED_DIFFERENTIABLE_COEF = 0.1  # what best_differentiable_coef chose on the committed tuning runs (notebook 06 prints them)
FINAL_SHARE = 0.2  # a run's final score: the episodes that ended in its last 20% of steps
# notebook 09, why disagreement scores lower where nothing is random: its runs in a folder of their own (the Makefile's
# CAUSES_WHERE), on the scale curve's games, fresh seeds that no earlier run used, tuning seeds apart from them
CAUSES_RESULTS_DIR = RESULTS_DIR / "causes"
CAUSES_SEEDS, CAUSES_TUNING_SEEDS = (21, 22, 23, 24, 25), (11, 12)
CAUSES_WINDOW = 100_000  # the last window of a run's GRID_STEPS is each claim's primary window
FIT_WIDTHS = (32, 128, 512)  # H1's decisive test: the forward models' width, worse and better than the grid's 128
# H2: each reward's own settings, one at a time from the grid's (the first of each), on the tuning seeds
TUNING_GRID = {
    "reward_lr": (1e-3, 3e-4, 3e-3),
    "reward_norm": ("running_std", "rollout_std", "none"),
    "ent_coef": (0.001, 0.003, 0.01),
}
# H2's tuned arms: each reward's choice of `causes.tuned_settings` on the committed tuning runs (notebook 09 prints it,
# and a test fails where this differs from it)
TUNED_SETTINGS = {
    "disagreement": {"reward_lr": 1e-3, "reward_norm": "running_std", "ent_coef": 0.001},
    "prediction_error": {"reward_lr": 1e-3, "reward_norm": "running_std", "ent_coef": 0.001},
}
# the settings a run of notebook 09's tests may change from the budget's (its fit, its ablation and its tuning), each
# with its part of the run's name and whether it is PPO's (the config's `ppo`) or the reward module's
VARIED_SETTINGS = {
    "forward_hidden": ("hidden", False),
    "reward_lr": ("rewardlr", False),
    "ent_coef": ("ent", True),
    "reward_norm": ("norm-", True),
    "scoring_reward": ("scoring-", True),
}


def changed_from_grid(settings: dict[str, object]) -> dict[str, object]:
    """The settings of TUNING_GRID in `settings` whose value is not the grid's own (each setting's first)."""
    return {setting: value for setting, value in settings.items() if value != TUNING_GRID[setting][0]}


def sticky_probability(sticky: bool) -> float:
    """The probability of a sticky action on each agent step that the flag `sticky` means (read at each call, so that
    a notebook may set STICKY_PROBABILITY)."""
    return STICKY_PROBABILITY if sticky else 0.0


@dataclass
class MinAtarConfig(GameExplorationConfig):
    """One exploring agent on one MinAtar game; `for_budget` gives the quick, course and paper sizes: quick and
    course share PPO's course rollouts (16 envs x 128 steps) and MinAtar's policy; paper: the authors' 128 envs."""

    SIZES: ClassVar[dict[str, dict]] = {
        "quick": dict(total_steps=2_048, ppo=dict(MINATAR_POLICY, n_envs=8, n_steps=64)),
        "course": dict(total_steps=500_000, ppo=dict(MINATAR_POLICY, n_envs=16, n_steps=128)),
        "paper": dict(ppo=MINATAR_POLICY),
    }
    GAME_HELP: ClassVar[str] = f"a MinAtar game: {', '.join(GAMES.values())}"
    STICKY_HELP: ClassVar[str] = (
        f"sticky actions: the previous action repeated with probability {STICKY_PROBABILITY} on each agent step "
        "(--no-sticky: the deterministic game)"
    )

    game: str = "breakout"  # one of envs.minatar.GAMES
    feat_dim: int = 64
    forward_hidden: int = 128
    forward_blocks: int = 1
    reward_lr: float = 1e-3
    total_steps: int = 2_000_000

    def __post_init__(self):
        self.game = minatar_game(self.game)
        super().__post_init__()

    @property
    def sticky_probability(self) -> float:
        return sticky_probability(self.sticky)

    def varied(self) -> dict[str, object]:
        """The settings of VARIED_SETTINGS that differ from the budget's, by their part of the run's name."""
        default = type(self).for_budget(self.budget, game=self.game, reward=self.reward)
        found = {}
        for field, (part, in_ppo) in VARIED_SETTINGS.items():
            value, usual = (
                (self.ppo.get(field, getattr(default.ppo_config(), field)), getattr(default.ppo_config(), field))
                if in_ppo
                else (getattr(self, field), getattr(default, field))
            )
            if value != usual:
                found[part] = value
        return found

    @property
    def run_name(self) -> str:
        """The grid's name for the run, with each setting of VARIED_SETTINGS that differs from the budget's before the
        sticky part (breakout-disagreement-hidden512-nosticky-seed21), so that a variant never takes a run's place."""
        name = super().run_name
        parts = "".join(
            f"-{part}{value:g}" if isinstance(value, float) else f"-{part}{value}" for part, value in self.varied().items()
        )
        head, _, tail = name.rpartition("-sticky-" if self.sticky else "-nosticky-")
        return f"{head}{parts}-{'sticky' if self.sticky else 'nosticky'}-{tail}"

    @classmethod
    def add_flags(cls, parser) -> None:
        super().add_flags(parser)
        parser.add_argument(
            "--forward-hidden",
            type=command.at_least(1),
            default=None,
            help="width of each forward model (default: the budget's, 128)",
        )
        parser.add_argument(
            "--reward-lr", type=command.step_size, default=None, help="Adam learning rate of the reward module (default 0.001)"
        )
        parser.add_argument("--ent-coef", type=command.coefficient, default=None, help="PPO's entropy bonus (default 0.001)")
        parser.add_argument(
            "--reward-norm",
            choices=REWARD_NORMS,
            default=None,
            help="how the intrinsic reward is scaled: by the running std of its return (the reference's, default), by "
            "the rollout's std, or not at all",
        )
        parser.add_argument(
            "--scoring-reward",
            choices=ppo.SCORING_REWARDS,
            default=None,
            help="the intrinsic reward on transitions that change the score: as the module gives it (default), or "
            "flattened to the mean of the others' (notebook 09's ablation)",
        )

    @classmethod
    def settings_from_flags(cls, flags) -> dict:
        settings = {
            **super().settings_from_flags(flags),
            **command.given(flags, forward_hidden="forward_hidden", reward_lr="reward_lr"),
        }
        ppo_settings = command.given(flags, ent_coef="ent_coef", reward_norm="reward_norm", scoring_reward="scoring_reward")
        return {**settings, "ppo": ppo_settings} if ppo_settings else settings

    def ppo_settings(self) -> dict:
        return {**super().ppo_settings(), "count_states": True}  # MinAtar's observation is its whole game state


class MinAtarRun(PPORun):
    """A PPO agent on one MinAtar game; its envs pickle whole, so a resumed run goes on as an unbroken one."""

    def __init__(self, config: MinAtarConfig):
        ppo_config = config.ppo_config()
        envs = make_vector_env(partial(make_minatar, config.game, config.sticky_probability), ppo_config.n_envs)
        obs_shape, n_actions = envs.single_observation_space.shape, envs.single_action_space.n
        super().__init__(config, ppo.PPOTrainer(envs, ppo_config, reward_builder(config, obs_shape, n_actions)))


def random_agent_returns(game: str, sticky: bool = True, n_episodes: int = 64, seed: int = 0) -> np.ndarray:
    """A uniformly random policy's score in `n_episodes` whole episodes: the committed run of `make
    random-agent-results` where there is one and sticky means what it meant there, else played now
    (`random_agent.returns`)."""
    return random_agent.returns("minatar", game, sticky, sticky_probability(sticky), n_episodes, seed)


def window_score(rows: list[dict], start: float, stop: float) -> float:
    """The mean score of the episodes that ended in steps (start, stop] of a run, each update's mean weighted by
    its episodes (Freeway's episodes all end together, every ~20 updates)."""
    steps, episodes, returns = (np.array([r[k] for r in rows], dtype=float) for k in ("steps", "episodes", "extrinsic_return"))
    inside = (steps > start) & (steps <= stop) & (episodes > 0)
    if not inside.any():
        raise ValueError(f"no episode ended in steps ({start:.0f}, {stop:.0f}] of the run's {int(steps[-1])}: run it longer")
    return float((returns[inside] * episodes[inside]).sum() / episodes[inside].sum())


def final_score(rows: list[dict], share: float = FINAL_SHARE) -> float:
    """The mean score of the episodes that ended in the last `share` of a run's steps (`window_score`)."""
    last = float(rows[-1]["steps"])
    return window_score(rows, (1 - share) * last, last)


def cell_scores(
    runs: list[Run], game: str, reward: str, sticky: bool, score: Callable[[list[dict]], float] = final_score
) -> list[float]:
    """`score(rows)` (the final score unless told) of the runs of one cell, in the order of their seeds."""
    cell = [run for run in runs if (run.config.game, run.config.reward, run.config.sticky) == (game, reward, sticky)]
    return [score(run.rows) for run in sorted(cell, key=lambda run: run.config.seed)]


def claims(
    runs: list[Run],
    games: tuple[str, ...] = CLAIM_GAMES,
    score: Callable[[list[dict]], float] = final_score,
    level: float = 0.95,
) -> dict[str, statistics.Interval]:
    """The paper's two Atari claims on each game, as differences of final scores (or of `score(rows)`) over seeds
    (Welch intervals at `level`, `statistics`), from the runs of `results.load_runs("minatar")` (or of "atari"):

    - "sanity": section 5.1, on the deterministic game (sticky off) disagreement scores as high as prediction
      error: D - PE, read against the margin of `sanity_margins` (`claim_verdicts`);
    - "sticky": section 5.2 C, with sticky actions disagreement scores higher than prediction error: D - PE;
    - "sticky hurts PE more": the sticky actions lower prediction error's score more than disagreement's:
      (D - PE with sticky) - (D - PE without).
    Written, with the verdict rule `Interval.above()`, before the grid's runs were made; the sanity claim's margin
    was added after them (`claim_verdicts`).
    """
    found = {}
    for game in games:
        (d_sticky, p_sticky), (d_plain, p_plain) = (
            [cell_scores(runs, game, r, s, score) for r in COMPARED_REWARDS] for s in (True, False)
        )
        found[f"{game} sanity: D - PE, sticky off"] = statistics.difference(d_plain, p_plain, level)
        found[f"{game} sticky: D - PE, sticky on"] = statistics.difference(d_sticky, p_sticky, level)
        found[f"{game} sticky hurts PE more"] = statistics.change_of_difference(d_sticky, p_sticky, d_plain, p_plain, level)
    return found


SHARE_OF_GAP = 0.2  # "as good as": at most a fifth of what the better reward gains over a random agent


def sanity_margins(
    runs: list[Run], floors: dict[str, float], score: Callable[[list[dict]], float] = final_score
) -> dict[str, float]:
    """The margin of each game's sanity claim ("as good as", sticky off): SHARE_OF_GAP of the gap between the game's
    floor (a random agent's mean score, `floors[game]`) and the better reward's mean score, fixed by this rule before
    the verdicts are read (`statistics.share_of_gap`)."""
    margins = {}
    for game, floor in floors.items():
        means = [np.mean(cell_scores(runs, game, reward, False, score)) for reward in COMPARED_REWARDS]
        margins[game] = statistics.share_of_gap(max(means), floor, SHARE_OF_GAP)
    return margins


def claim_verdicts(found: dict[str, statistics.Interval], margins: dict[str, float]) -> dict[str, str]:
    """The verdict of each claim of `claims`: a sanity claim is non-inferiority against its game's margin
    (`sanity_margins`), every other claim "above 0"."""
    return {
        name: interval.no_worse_than(margins[name.split(" ")[0]]) if " sanity: " in name else interval.above()
        for name, interval in found.items()
    }


def differentiable_claims(
    plain: list[Run], differentiable: list[Run], games: tuple[str, ...]
) -> dict[str, statistics.Interval]:
    """Section 5.3 A's claim, "differentiability helps the agent learn faster", on each game: PPO on disagreement
    with the differentiable term against PPO alone (sticky actions), as Welch 95% intervals over seeds of
    - "learns faster": the difference of the mean score of every episode of a run (the area under its learning
      curve over its length);
    - "final": the difference of the final scores (`final_score`).
    Written, with the verdict rule `Interval.above()`, before the runs were made.
    """
    found = {}
    for game in games:
        for name, share in (("learns faster", 1.0), ("final", FINAL_SHARE)):
            found[f"{game}: PPO + term - PPO, {name}"] = statistics.difference(
                cell_scores(differentiable, game, "disagreement", True, partial(final_score, share=share)),
                cell_scores(plain, game, "disagreement", True, partial(final_score, share=share)),
            )
    return found


def best_differentiable_coef(runs: list[Run], seeds: tuple[int, ...] = DIFFERENTIABLE_TUNING_SEEDS) -> float:
    """Of DIFFERENTIABLE_WEIGHTS, the term's weight whose runs on `seeds` (sticky, both DIFFERENTIABLE_GAMES) have the
    highest whole-run mean score summed over the games, ties to the smaller weight."""
    totals = {}
    for coef in DIFFERENTIABLE_WEIGHTS:
        cells = [(game, seed) for game in DIFFERENTIABLE_GAMES for seed in seeds]
        found = {
            (run.config.game, run.config.seed): run
            for run in runs
            if run.config.differentiable_coef == coef and run.config.reward == "disagreement" and run.config.sticky
        }
        missing = [cell for cell in cells if cell not in found]
        if missing:
            raise ValueError(
                f"no complete run of weight {coef:g} for (game, seed) {missing}: make minatar-differentiable-tuning makes them"
            )
        totals[coef] = sum(final_score(found[cell].rows, share=1.0) for cell in cells) / len(seeds)
    return max(totals, key=lambda coef: (totals[coef], -coef))


def windows(runs: list[Run], width: int = SCALE_WINDOW) -> list[tuple[int, int]]:
    """The consecutive windows (start, stop] of `width` steps that every run of `runs` has reached."""
    shortest = min(int(run.rows[-1]["steps"]) for run in runs)
    return [(stop - width, stop) for stop in range(width, shortest + 1, width)]


def claims_by_window(
    runs: list[Run], games: tuple[str, ...] = SCALE_GAMES, width: int = SCALE_WINDOW, band: bool = False
) -> dict[tuple[int, int], dict[str, statistics.Interval]]:
    """The scale curve: `claims` on the scores of the episodes that ended in each window (start, stop] of `width`
    steps, for every window all the runs of the two rewards on `games` reached (runs the claims do not read, of other
    rewards or games, do not shorten it): each claim's verdict at each budget. Written before the scale curve's runs
    were made. A claim's verdict is its last window's (the primary window); with `band`, every window's interval is
    at `statistics.simultaneous_level` over the windows, so that all of them hold at once, and a verdict read
    anywhere along the curve is one that chance alone gives in at most 5% of experiments."""
    compared = [run for run in runs if run.config.reward in COMPARED_REWARDS and run.config.game in games]
    spans = windows(compared, width)
    level = statistics.simultaneous_level(len(spans)) if band else 0.95
    return {
        (start, stop): claims(compared, games, partial(window_score, start=start, stop=stop), level) for start, stop in spans
    }


def letters_in_time(
    by_window: dict[tuple[int, int], dict[str, statistics.Interval]], against: Callable[[str], float] = lambda name: 0.0
) -> dict[str, str]:
    """Each claim's verdict at each window of `claims_by_window` or `mechanism_claims`, one letter a window
    (statistics.VERDICT_LETTERS), its interval read against `against(name)` (0 for a difference, 1 for a ratio)."""
    first = next(iter(by_window))
    return {
        name: "".join(statistics.VERDICT_LETTERS[by_window[w][name].above(against(name))] for w in by_window)
        for name in by_window[first]
    }


def marked_reward_ratio(rows: list[dict], start: float, stop: float, kind: str = "sticky") -> float:
    """The mean raw intrinsic reward of the transitions of `kind` ("sticky": those whose action sticky actions
    replaced; "scoring": those whose game score changed, `ppo.rewards_on_marked_transitions`) over that of the
    others, in steps (start, stop] (each row's two means weighted by its transitions of each kind)."""
    inside = [r for r in rows if start < r["steps"] <= stop]
    if not inside:
        raise ValueError(f"no row in steps ({start:.0f}, {stop:.0f}]")
    if f"{kind}_share" not in inside[0]:
        raise ValueError(f"the rows do not log the reward on {kind} transitions: runs made before it was logged")
    share = np.array([r[f"{kind}_share"] for r in inside], dtype=float)
    if share.sum() == 0:
        raise ValueError(f"no transition was {kind} in steps ({start:.0f}, {stop:.0f}]")
    on, off = (np.array([r[f"intrinsic_reward_{part}{kind}"] for r in inside], dtype=float) for part in ("", "not_"))
    # a row with no transition of one kind has NaN for its mean, and weight 0 on that side
    return float(
        ((np.nan_to_num(on) * share).sum() / share.sum()) / ((np.nan_to_num(off) * (1 - share)).sum() / (1 - share).sum())
    )


sticky_reward_ratio = partial(marked_reward_ratio, kind="sticky")  # section 3's mechanism (notebook 08)
scoring_reward_ratio = partial(marked_reward_ratio, kind="scoring")  # the scoring events' pull (notebook 09's H1)


def mechanism_claims(
    runs: list[Run], games: tuple[str, ...] = SCALE_GAMES, width: int = SCALE_WINDOW, band: bool = False
) -> dict[tuple[int, int], dict[str, statistics.Interval]]:
    """Where the paper's argument lives (section 3), on the sticky runs, at each window of `width` steps: the
    ratio `sticky_reward_ratio` of each reward over seeds (Welch 95%; above 1: the reward pays more for a
    transition whose outcome a sticky action made random), and the claim "prediction error pays more for the
    sticky transitions than disagreement does": PE's ratio - D's ratio, above 0. Written before the grid's runs
    that log the ratio were made. The primary window and `band` as in `claims_by_window`."""
    sticky = [run for run in runs if run.config.sticky and run.config.reward in COMPARED_REWARDS and run.config.game in games]
    spans = windows(sticky, width)
    level = statistics.simultaneous_level(len(spans)) if band else 0.95
    found = {}
    for start, stop in spans:
        found[start, stop] = {}
        for game in games:
            ratios = {
                reward: cell_scores(sticky, game, reward, True, partial(sticky_reward_ratio, start=start, stop=stop))
                for reward in COMPARED_REWARDS
            }
            for reward, values in ratios.items():
                found[start, stop][f"{game} {reward}: sticky / other reward"] = statistics.mean(values, level)
            found[start, stop][f"{game}: PE ratio - D ratio"] = statistics.difference(
                ratios["prediction_error"], ratios["disagreement"], level
            )
    return found


def untrained_policy_rows(game: str, reward: str, steps: int, seed: int = 0, budget: str = "course") -> list[dict]:
    """The rows of PPO on sticky `game` whose policy never learns (learning rate 0: its first, near-uniform policy
    throughout) while the reward module learns as in the grid's runs: a random agent's stream of transitions, on
    which each row's `intrinsic_reward_sticky` and `intrinsic_reward_not_sticky` show, in minutes, which
    transitions a reward keeps paying for."""
    config = MinAtarConfig.for_budget(
        budget, game=game, reward=reward, sticky=True, seed=seed, total_steps=steps, ppo=dict(lr=0.0)
    )
    return MinAtarRun(config).train(desc=f"{reward}, untrained policy")


def action_effect_on_features(game: str, n_states: int = 300, seed: int = 0, budget: str = "course") -> dict[str, float]:
    """How much the action moves the random features phi of the grid's runs, against how much one step moves them,
    on `n_states` states of a random agent's game (sticky off): for each state, the largest mean squared difference
    of phi between the outcomes of two actions, and the mean squared change of phi over the step taken. A sticky
    action that replaces the agent's changes the outcome by at most the first: what prediction error could be paid
    for it once its model has learnt everything else."""
    rng = seed_everything(seed)  # the features' random network among what `seed` fixes, as in a run
    config = MinAtarConfig.for_budget(budget, game=game, reward="prediction_error", sticky=False, seed=seed)
    envs = make_vector_env(partial(make_minatar, game, 0.0), config.ppo_config().n_envs)
    obs_mean, obs_std = ppo.observation_stats(envs, config.ppo_config().obs_norm_steps, seed)
    module = reward_builder(config, envs.single_observation_space.shape, envs.single_action_space.n)(obs_mean, obs_std)
    env = make_minatar(game, sticky=0.0)
    obs, _ = env.reset(seed=seed)
    between_actions, over_a_step = [], []
    for _ in range(n_states):
        outcomes = np.stack([copy.deepcopy(env).step(a)[0] for a in range(env.action_space.n)])
        phi = module.features(outcomes).numpy()
        between_actions.append(((phi[:, None] - phi[None]) ** 2).mean(-1).max())
        before = module.features(obs[None]).numpy()
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        over_a_step.append(((module.features(obs[None]).numpy() - before) ** 2).mean())
        if terminated or truncated:
            obs, _ = env.reset()
    return {"between_actions": float(np.mean(between_actions)), "over_a_step": float(np.mean(over_a_step))}


def first_steps(runs: list[Run], steps: int) -> list[Run]:
    """The runs cut after their first row that reaches `steps` agent steps, so that a run made past a length is read
    at that length (the grid's Space Invaders and Breakout runs go on to 2,000,896 steps)."""
    cut = []
    for run in runs:
        reached = next((i for i, row in enumerate(run.rows) if row["steps"] >= steps), None)
        if reached is None:
            raise ValueError(f"{run.name} ends at {run.rows[-1]['steps']} steps, before {steps}")
        cut.append(dataclasses.replace(run, rows=run.rows[: reached + 1]))
    return cut


def course_runs(results_dir: Path | None = None, **where) -> list[Run]:
    """The complete MinAtar runs of the course budget in `results_dir` (default data/results/) whose config matches
    `where` (`Run.matches`), as `results.load_runs("minatar", ...)` reads them."""
    return read_runs(EXPERIMENT.name, MinAtarConfig, "course", results_dir, **where)


def grid_runs() -> list[Run]:
    """Notebook 03's grid (REPORTED_SEEDS, PPO alone, asked for an episode's final observation) from
    data/results/minatar/, each run cut at the grid's length (`first_steps`): its Space Invaders and Breakout runs go
    on to 2,000,896 steps, and the grid's verdicts stay the ones made at GRID_STEPS."""
    runs = course_runs(seed=REPORTED_SEEDS, differentiable_coef=0.0, episode_end_target="final")
    return first_steps([run for run in runs if not run.config.varied()], GRID_STEPS)


def scale_runs(results_dir: Path | None = None) -> list[Run]:
    """The scale curve's 40 runs (`make minatar-scale-results`): SCALE_GAMES x COMPARED_REWARDS x sticky on and off x
    REPORTED_SEEDS, PPO alone, made from their start to SCALE_STEPS into SCALE_RESULTS_DIR, each cut at SCALE_STEPS.
    Unless each of the 40 is there once and complete at that length it raises, naming the first missing or doubled
    run, so that a curve is never read off part of the seeds."""
    folder = Path(results_dir or SCALE_RESULTS_DIR)
    runs = course_runs(
        folder,
        game=SCALE_GAMES,
        reward=COMPARED_REWARDS,
        seed=REPORTED_SEEDS,
        differentiable_coef=0.0,
        episode_end_target="final",
    )
    runs = [run for run in runs if run.rows[-1]["steps"] >= SCALE_STEPS and not run.config.varied()]
    made = [(run.config.game, run.config.reward, run.config.sticky, run.config.seed) for run in runs]
    cells = [(g, r, s, seed) for g in SCALE_GAMES for r in COMPARED_REWARDS for s in (True, False) for seed in REPORTED_SEEDS]
    missing, doubled = [cell for cell in cells if cell not in made], [cell for cell in cells if made.count(cell) > 1]
    for problem, found in (("missing", missing), ("made twice", doubled)):
        if found:
            game, reward, sticky, seed = found[0]
            raise ValueError(
                f"{len(set(made))} of the scale curve's {len(cells)} runs reach {SCALE_STEPS:,} steps in {folder}, and "
                f"{len(found)} {'is' if len(found) == 1 else 'are'} {problem}, the first {game} {reward} "
                f"{'sticky' if sticky else 'no sticky'} seed {seed}: make minatar-scale-results makes the missing ones"
            )
    return first_steps(runs, SCALE_STEPS)


def _flag(setting: str, value) -> list[str]:
    return [f"--{setting.replace('_', '-')}", f"{value:g}" if isinstance(value, float) else str(value)]


def _causes(sticky: str, seeds, *flags: str, rewards=COMPARED_REWARDS) -> list[list[str]]:
    """Notebook 09's runs of one setting: the scale curve's games x `rewards` (both unless told) x `seeds`."""
    return [
        ["minatar", "--game", g, "--reward", r, sticky, "--seed", str(s), *flags]
        for g in SCALE_GAMES
        for r in rewards
        for s in seeds
    ]


# the grids of runs that `python -m minilib sweep <grid>` makes (the Makefile's targets)
GRIDS: dict[str, list[list[str]]] = {
    # notebook 03: MinAtar, the sanity check and the sticky test on three games (seeds 1-5), then ICM and dropout
    # disagreement on sticky Breakout; the longest (Freeway's) first
    "minatar": [
        ["minatar", "--game", g, "--reward", r, sticky, "--seed", str(s)]
        for g in reversed(CLAIM_GAMES)
        for sticky in ("--sticky", "--no-sticky")
        for r in ("disagreement", "prediction_error")
        for s in REPORTED_SEEDS
    ]
    + [
        ["minatar", "--game", "breakout", "--reward", r, "--sticky", "--seed", str(s)]
        for r in ("icm", "dropout_disagreement")
        for s in REPORTED_SEEDS
    ]
    # prediction error asked to predict the reset observation at an episode's end, as the authors' code does
    + [
        [
            "minatar",
            "--game",
            "breakout",
            "--reward",
            "prediction_error",
            sticky,
            "--seed",
            str(s),
            "--episode-end-target",
            "reset",
        ]
        for sticky in ("--sticky", "--no-sticky")
        for s in REPORTED_SEEDS
    ],
    # notebook 08's scale curve: the grid's Space Invaders and Breakout runs of both rewards, made again from their start
    # to --steps into a results folder of their own (the Makefile's minatar-scale-results), so the grid keeps its runs
    "minatar-scale": [
        ["minatar", "--game", g, "--reward", r, sticky, "--seed", str(s)]
        for g in SCALE_GAMES
        for s in REPORTED_SEEDS
        for sticky in ("--sticky", "--no-sticky")
        for r in ("disagreement", "prediction_error")
    ],
    # notebook 09, why disagreement scores lower where nothing is random (the Makefile's minatar-causes-results, into
    # data/results/causes/): the grid's settings on fresh seeds, sticky off first ...
    "minatar-causes": _causes("--no-sticky", CAUSES_SEEDS) + _causes("--sticky", CAUSES_SEEDS),
    # ... H1's decisive test, the forward models narrower and wider on the same seeds, sticky off ...
    "minatar-causes-fit": [
        argv
        for width in FIT_WIDTHS
        if width != MinAtarConfig.for_budget("course").forward_hidden
        for argv in _causes("--no-sticky", CAUSES_SEEDS, "--forward-hidden", str(width))
    ],
    # ... and H2's tuning: each reward's settings one at a time on the tuning seeds, sticky off
    "minatar-causes-tuning": _causes("--no-sticky", CAUSES_TUNING_SEEDS)
    + [
        argv
        for setting, values in TUNING_GRID.items()
        for value in values[1:]
        for argv in _causes("--no-sticky", CAUSES_TUNING_SEEDS, *_flag(setting, value))
    ],
    # ... the ablation of the pull: prediction error flattened on the scoring transitions, the same seeds, sticky off ...
    "minatar-causes-ablation": _causes(
        "--no-sticky", CAUSES_SEEDS, "--scoring-reward", "flattened", rewards=("prediction_error",)
    ),
    # ... then each reward's tuned arm on the fresh seeds, sticky off, with the flags of the values that differ from the
    # grid's (an arm whose choice is the grid's is the grid's runs, already made)
    "minatar-causes-tuned": [
        argv
        for reward, settings in TUNED_SETTINGS.items()
        for argv in _causes(
            "--no-sticky",
            CAUSES_SEEDS,
            *(flag for setting, value in changed_from_grid(settings).items() for flag in _flag(setting, value)),
            rewards=(reward,),
        )
    ],
    # notebook 06: the same comparison on MinAtar, where 300,000 steps leave the random agent's score: two claim games,
    # sticky, fresh seeds 6-10, the term at weight 1 and at the tuned weight, and PPO alone (all at one commit; the
    # Makefile adds --steps)
    "minatar-differentiable": [
        ["minatar", "--game", g, "--reward", "disagreement", "--sticky", "--seed", str(s), "--differentiable-coef", f"{c:g}"]
        for g in DIFFERENTIABLE_GAMES
        for c in (1.0, TUNED_DIFFERENTIABLE_COEF, 0.0)
        for s in DIFFERENTIABLE_SEEDS
    ],
    # notebook 06: the term's weight, tuned on seed 0 of both games (best_differentiable_coef)
    "minatar-differentiable-tuning": [
        ["minatar", "--game", g, "--reward", "disagreement", "--sticky", "--seed", str(s), "--differentiable-coef", f"{c:g}"]
        for g in DIFFERENTIABLE_GAMES
        for c in DIFFERENTIABLE_WEIGHTS
        for s in DIFFERENTIABLE_TUNING_SEEDS
    ],
}

EXPERIMENT = command.Experiment(
    "minatar",
    MinAtarConfig,
    MinAtarRun,
    help="PPO with one intrinsic reward alone on a MinAtar game; the score is logged, never rewarded",
    grids=GRIDS,
)
