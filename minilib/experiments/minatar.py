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

from dataclasses import dataclass
from functools import partial

import numpy as np

from minilib import budget, ppo, statistics
from minilib.envs.atari import STICKY_PROBABILITY
from minilib.envs.minatar import GAMES, make_minatar, minatar_game
from minilib.experiments.runs import GameExplorationConfig, PPORun, check_ppo_experiment, load_game_runs, random_agent_scores, reward_builder

MINATAR_CONV = ((16, 3, 1),)  # MinAtar's network: one 3x3 conv, 16 channels, stride 1
CLAIM_GAMES = ("breakout", "space_invaders", "freeway")  # deterministic given their start (module docstring)
REPORTED_SEEDS = (1, 2, 3, 4, 5)  # the grid's seeds; seed 0 only chose the runs' length
# the differentiable term in PPO (paper section 5.3 A, tested there on Enduro) on two claim games, with sticky actions,
# on fresh seeds of its own, every arm made at one commit (notebook 05)
DIFFERENTIABLE_GAMES, DIFFERENTIABLE_SEEDS = ("breakout", "space_invaders"), (6, 7, 8, 9, 10)
# its weight, tuned after the runs at weight 1 (the surrogate's gradient norm) collapsed the policy: the best of
# DIFFERENTIABLE_WEIGHTS on seed 0 of both games (`best_differentiable_coef`), then reported on seeds 6-10 like weight 1
DIFFERENTIABLE_WEIGHTS, DIFFERENTIABLE_TUNING_SEEDS = (0.01, 0.1, 1.0), (0,)
TUNED_DIFFERENTIABLE_COEF = 0.1  # what best_differentiable_coef chose (whole-run means summed: 0.01 8.31, 0.1 8.61, 1 2.30)
FINAL_SHARE = 0.2  # a run's final score: the episodes that ended in its last 20% of steps


@dataclass
class MinAtarConfig(GameExplorationConfig):
    """One exploring agent on one MinAtar game; `for_budget` gives the quick, course and paper sizes."""

    game: str = "breakout"  # one of envs.minatar.GAMES
    feat_dim: int = 64
    forward_hidden: int = 128
    forward_blocks: int = 1
    reward_lr: float = 1e-3
    total_steps: int = 2_000_000

    def __post_init__(self):
        self.game = minatar_game(self.game)
        check_ppo_experiment(self)

    @property
    def sticky_probability(self) -> float:
        return STICKY_PROBABILITY if self.sticky else 0.0

    @classmethod
    def for_budget(cls, name: str | None = None, **overrides) -> "MinAtarConfig":
        """quick and course share PPO's course rollouts (16 envs x 128 steps) and MinAtar's policy; paper: the
        reference's 128 envs."""
        name = budget.validate(name) if name else budget.current()
        minatar_policy = dict(conv=MINATAR_CONV, hidden=128)
        sized = budget.pick(
            quick=dict(total_steps=2_048, ppo=dict(minatar_policy, n_envs=8, n_steps=64)),
            course=dict(total_steps=500_000, ppo=dict(minatar_policy, n_envs=16, n_steps=128)),
            paper=dict(ppo=minatar_policy),
            budget=name,
        )
        return cls.from_sizes(name, sized, overrides)

    def ppo_config(self) -> ppo.PPOConfig:
        return ppo.PPOConfig.for_budget(self.budget, total_steps=self.total_steps, seed=self.seed,
                                        differentiable_coef=self.differentiable_coef, **self.ppo)


class MinAtarRun(PPORun):
    """A PPO agent on one MinAtar game; its envs pickle whole, so a resumed run goes on as an unbroken one."""

    def __init__(self, config: MinAtarConfig):
        ppo_config = config.ppo_config()
        envs = ppo.make_vector_env(partial(make_minatar, config.game, config.sticky_probability), ppo_config.n_envs)
        obs_shape, n_actions = envs.single_observation_space.shape, envs.single_action_space.n
        super().__init__(config, ppo.PPOTrainer(envs, ppo_config, reward_builder(config, obs_shape, n_actions)))


def random_agent_returns(game: str, sticky: bool = True, n_episodes: int = 64, seed: int = 0) -> np.ndarray:
    """A uniformly random policy's score in `n_episodes` whole episodes (`runs.random_agent_scores`)."""
    probability = STICKY_PROBABILITY if sticky else 0.0
    return random_agent_scores(ppo.make_vector_env(partial(make_minatar, game, probability), n_episodes), seed)


def load_cli_results(results_dir=None, budget: str = "course", differentiable_coef: float = 0.0,
                     seeds: tuple[int, ...] | None = None) -> dict[tuple[str, str, bool, int], tuple[list[dict], dict]]:
    """The complete runs of `python -m minilib --budget <budget> minatar` (`runs.load_game_runs`)."""
    return load_game_runs("minatar", results_dir, budget, differentiable_coef, seeds=seeds)


def final_score(rows: list[dict], share: float = FINAL_SHARE) -> float:
    """The mean score of the episodes that ended in the last `share` of a run's steps (each update's mean
    weighted by its episodes: Freeway's episodes all end together, every ~20 updates). Rows as logged or as
    the CSV holds them (strings)."""
    steps, episodes, returns = (np.array([float(r[k]) for r in rows]) for k in ("steps", "episodes", "extrinsic_return"))
    last = (steps > (1 - share) * steps[-1]) & (episodes > 0)
    if not last.any():
        raise ValueError(f"no episode ended in the last {share:.0%} of the run's {int(steps[-1])} steps: run it longer")
    return float((returns[last] * episodes[last]).sum() / episodes[last].sum())


def _change_of_difference(d_sticky, p_sticky, d_plain, p_plain) -> float:
    return statistics.difference_of_means(d_sticky, p_sticky) - statistics.difference_of_means(d_plain, p_plain)


def claims(runs: dict, games: tuple[str, ...] = CLAIM_GAMES) -> dict[str, statistics.Interval]:
    """The paper's two Atari claims on each game, as differences of final scores over seeds (bootstrap 95%):

    - "sanity": section 5.1, on the deterministic game (sticky off) disagreement scores as high as prediction
      error: D - PE (above 0: disagreement higher; an interval across 0 is what "comparable" looks like);
    - "sticky": section 5.2 C, with sticky actions disagreement scores higher than prediction error: D - PE;
    - "sticky hurts PE more": the sticky actions lower prediction error's score more than disagreement's:
      (D - PE with sticky) - (D - PE without).
    Written, with the verdict rule `Interval.above()`, before the grid's runs were made.
    """
    def scores(game, reward, sticky):
        return [final_score(rows) for (g, r, s, _), (rows, _) in sorted(runs.items()) if (g, r, s) == (game, reward, sticky)]

    found = {}
    for game in games:
        (d_sticky, p_sticky), (d_plain, p_plain) = ([scores(game, r, s) for r in ("disagreement", "prediction_error")] for s in (True, False))
        found[f"{game} sanity: D - PE, sticky off"] = statistics.bootstrap(statistics.difference_of_means, d_plain, p_plain)
        found[f"{game} sticky: D - PE, sticky on"] = statistics.bootstrap(statistics.difference_of_means, d_sticky, p_sticky)
        found[f"{game} sticky hurts PE more"] = statistics.bootstrap(_change_of_difference, d_sticky, p_sticky, d_plain, p_plain)
    return found


def differentiable_claims(plain: dict, differentiable: dict, games: tuple[str, ...]) -> dict[str, statistics.Interval]:
    """Section 5.3 A's claim, "differentiability helps the agent learn faster", on each game: PPO on disagreement
    with the differentiable term against PPO alone (sticky actions, runs keyed as `load_cli_results` gives them),
    as bootstrap 95% intervals over seeds of
    - "learns faster": the difference of the mean score of every episode of a run (the area under its learning
      curve over its length);
    - "final": the difference of the final scores (`final_score`).
    Written, with the verdict rule `Interval.above()`, before the runs were made.
    """
    def scores(runs, game, share):
        return [final_score(rows, share) for (g, r, s, _), (rows, _) in sorted(runs.items()) if (g, r, s) == (game, "disagreement", True)]

    found = {}
    for game in games:
        for name, share in (("learns faster", 1.0), ("final", FINAL_SHARE)):
            found[f"{game}: PPO + term - PPO, {name}"] = statistics.bootstrap(
                statistics.difference_of_means, scores(differentiable, game, share), scores(plain, game, share))
    return found


def best_differentiable_coef(runs_by_coef: dict[float, dict], seeds: tuple[int, ...] = DIFFERENTIABLE_TUNING_SEEDS) -> float:
    """Of DIFFERENTIABLE_WEIGHTS, the term's weight whose runs on `seeds` (sticky, both DIFFERENTIABLE_GAMES) have the
    highest whole-run mean score summed over the games, ties to the smaller weight; runs keyed as `load_cli_results`
    gives them, by weight."""
    totals = {}
    for coef in DIFFERENTIABLE_WEIGHTS:
        keys = [(game, "disagreement", True, seed) for game in DIFFERENTIABLE_GAMES for seed in seeds]
        missing = [key for key in keys if key not in runs_by_coef.get(coef, {})]
        if missing:
            raise ValueError(f"no complete run of weight {coef:g} for {missing}: make minatar-differentiable-tuning makes them")
        totals[coef] = sum(final_score(runs_by_coef[coef][key][0], share=1.0) for key in keys) / len(seeds)
    return max(totals, key=lambda coef: (totals[coef], -coef))


__all__ = ["CLAIM_GAMES", "GAMES", "MinAtarConfig", "MinAtarRun", "random_agent_returns", "load_cli_results", "final_score", "claims", "REPORTED_SEEDS",
           "DIFFERENTIABLE_GAMES", "DIFFERENTIABLE_SEEDS", "DIFFERENTIABLE_WEIGHTS", "DIFFERENTIABLE_TUNING_SEEDS", "TUNED_DIFFERENTIABLE_COEF",
           "differentiable_claims", "best_differentiable_coef"]
