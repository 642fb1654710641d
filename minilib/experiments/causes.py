"""Why disagreement scores lower than prediction error where nothing is random (notebook 09): three hypotheses, each
a measurement and a verdict rule written before the runs that test it (`make minatar-causes-results`).

The sanity check of section 5.1 says that on a deterministic game disagreement explores as well as prediction error;
on MinAtar Space Invaders and Breakout (sticky off) it scores lower (notebooks 03 and 08). Each hypothesis is read at
the primary window, the last CAUSES_WINDOW steps of runs of GRID_STEPS, as Welch 95% intervals over the fresh seeds
CAUSES_SEEDS (`statistics`):

- H1, prediction error is paid for what the forward model cannot fit: the scoring events (r_ext != 0) are the hardest
  transitions to predict, and prediction error keeps paying for its model's residual error on them, where members
  fitted to the same data agree. Measured by each reward's raw reward on scoring transitions over its reward on the
  others (`minatar.scoring_reward_ratio`); decided by the forward models made narrower and wider in both arms.
- H2, the shared settings favour one reward: each reward's own settings tuned alike on the tuning seeds.
- H3, disagreement's signal fades into noise: the spread of the reward across a rollout's transitions against how
  far one update moves it, the policy's entropy, and the distinct game states of a rollout.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm.auto import tqdm

from minilib import statistics
from minilib.experiments.atari import AtariConfig, AtariRun
from minilib.experiments.finished import Run
from minilib.experiments.minatar import (
    CAUSES_RESULTS_DIR,
    CAUSES_SEEDS,
    CAUSES_TUNING_SEEDS,
    CAUSES_WINDOW,
    COMPARED_REWARDS,
    FIT_WIDTHS,
    GRID_STEPS,
    SCALE_GAMES,
    TUNING_GRID,
    VARIED_SETTINGS,
    MinAtarConfig,
    MinAtarRun,
    changed_from_grid,
    course_runs,
    final_score,
    first_steps,
    scoring_reward_ratio,
    window_score,
)

PRIMARY_WINDOW = (GRID_STEPS - CAUSES_WINDOW, GRID_STEPS)  # each claim's one primary test: the runs' last window
MARGIN_SHARE = 0.1  # H2's "as good as": within this share of the gap between a random agent and the better arm


def causes_runs(results_dir: Path | None = None, seeds: tuple[int, ...] = CAUSES_SEEDS) -> list[Run]:
    """Notebook 09's complete runs on `seeds` from data/results/causes/ (every setting), each cut at GRID_STEPS."""
    runs = course_runs(
        Path(results_dir or CAUSES_RESULTS_DIR),
        game=SCALE_GAMES,
        reward=COMPARED_REWARDS,
        seed=seeds,
        differentiable_coef=0.0,
        episode_end_target="final",
    )
    return first_steps(runs, GRID_STEPS)


def cell(runs: list[Run], game: str, reward: str, sticky: bool, value: Callable[[list[dict]], float], **varied) -> list[float]:
    """`value(rows)` of the runs of one cell, in the order of their seeds: the runs whose settings differ from the
    budget's in `varied` alone (its keys the parts of `MinAtarConfig.varied`, e.g. hidden=512; none: the grid's)."""
    found = sorted(
        (r for r in runs if (r.config.game, r.config.reward, r.config.sticky) == (game, reward, sticky)),
        key=lambda r: r.config.seed,
    )
    return [value(r.rows) for r in found if r.config.varied() == varied]


def window_mean(rows: list[dict], column: str, start: float = PRIMARY_WINDOW[0], stop: float = PRIMARY_WINDOW[1]) -> float:
    """The mean of `column` over the rows of steps (start, stop]."""
    values = [float(r[column]) for r in rows if start < r["steps"] <= stop]
    if not values:
        raise ValueError(f"no row in steps ({start:.0f}, {stop:.0f}]")
    return float(np.mean(values))


def signal_to_noise(rows: list[dict], start: float = PRIMARY_WINDOW[0], stop: float = PRIMARY_WINDOW[1]) -> float:
    """H3's quantity: the mean over the rows of (start, stop] of the reward's spread across a rollout's transitions
    over the spread of its change in the update that followed (`ppo.reward_signal_and_noise`)."""
    inside = [r for r in rows if start < r["steps"] <= stop]
    if not inside:
        raise ValueError(f"no row in steps ({start:.0f}, {stop:.0f}]")
    return float(np.mean([r["reward_spread"] / r["reward_update_change"] for r in inside]))


STREAM_SUITES = {"minatar": (MinAtarConfig, MinAtarRun), "atari": (AtariConfig, AtariRun)}


def untrained_stream_ratios(
    game: str,
    reward: str,
    steps: int,
    ratio: Callable[[np.ndarray, np.ndarray], float],
    suite: str = "minatar",
    seed: int = 0,
    budget: str = "course",
) -> list[float]:
    """`ratio(r_int, r_ext)` of each rollout ([T, N] arrays) of a random agent's stream of `game` of `suite` (one of
    STREAM_SUITES), sticky off: PPO whose policy never learns (learning rate 0) while the reward module learns as in
    the suite's runs, so that what a reward pays for the scoring transitions shows in minutes."""
    if suite not in STREAM_SUITES:
        raise ValueError(f"unknown suite {suite!r}: choose one of {', '.join(STREAM_SUITES)}")
    config_class, run_class = STREAM_SUITES[suite]
    config = config_class.for_budget(
        budget, game=game, reward=reward, sticky=False, seed=seed, total_steps=steps, ppo=dict(lr=0.0)
    )
    trainer, found = run_class(config).trainer, []
    for _ in tqdm(range(trainer.config.n_updates), desc=f"{game}, {reward}", unit="update"):
        trainer.run_update(observe=lambda rollout, r_int: found.append(float(ratio(r_int, rollout.reward_ext))))
    return found


def scoring_claims(runs: list[Run], sticky: bool = False, window: tuple[float, float] = PRIMARY_WINDOW) -> dict:
    """H1's measurement at `window`: each reward's scoring ratio against 1, and "prediction error pays more for the
    scoring transitions than disagreement does", PE's ratio - D's, against 0 (H1: above)."""
    ratio = partial(scoring_reward_ratio, start=window[0], stop=window[1])
    found = {}
    for game in SCALE_GAMES:
        ratios = {reward: cell(runs, game, reward, sticky, ratio) for reward in COMPARED_REWARDS}
        for reward, values in ratios.items():
            found[f"{game} {reward}: scoring / other reward"] = statistics.mean(values)
        found[f"{game}: PE ratio - D ratio"] = statistics.difference(ratios["prediction_error"], ratios["disagreement"])
    return found


def fit_claims(runs: list[Run], narrow: int = FIT_WIDTHS[0], wide: int = FIT_WIDTHS[-1]) -> dict:
    """H1's decisive test, sticky off, the forward models `wide` against `narrow` at the primary window:
    - "forward loss, wide - narrow" of each reward: below 0 where the wider models fit better (the test's premise);
    - "PE scoring ratio, wide - narrow": H1 predicts below 0;
    - "D - PE score, wide - narrow": H1 predicts above 0 (prediction error's lead falls as its model fits better)."""
    loss = partial(window_mean, column="forward_loss")
    ratio = partial(scoring_reward_ratio, start=PRIMARY_WINDOW[0], stop=PRIMARY_WINDOW[1])
    score = partial(window_score, start=PRIMARY_WINDOW[0], stop=PRIMARY_WINDOW[1])
    found = {}
    for game in SCALE_GAMES:
        at = {
            (reward, width): {
                name: cell(
                    runs, game, reward, False, value, **({} if width == MinAtarConfig.forward_hidden else {"hidden": width})
                )
                for name, value in (("loss", loss), ("ratio", ratio), ("score", score))
            }
            for reward in COMPARED_REWARDS
            for width in (narrow, wide)
        }
        for reward in COMPARED_REWARDS:
            found[f"{game} {reward}: forward loss, wide - narrow"] = statistics.difference(
                at[reward, wide]["loss"], at[reward, narrow]["loss"]
            )
        found[f"{game}: PE scoring ratio, wide - narrow"] = statistics.difference(
            at["prediction_error", wide]["ratio"], at["prediction_error", narrow]["ratio"]
        )
        found[f"{game}: D - PE score, wide - narrow"] = statistics.change_of_difference(
            at["disagreement", wide]["score"],
            at["prediction_error", wide]["score"],
            at["disagreement", narrow]["score"],
            at["prediction_error", narrow]["score"],
        )
    return found


def h1_verdict(measured: dict, fit: dict, game: str) -> str:
    """H1 on `game`, by the rule written before its runs: "open" unless the wider models fit better in both arms;
    "refuted" where prediction error's scoring ratio rises with the fit, or disagreement's score falls behind
    further; "supported" where PE pays more for scoring transitions than D, and with the better fit PE's ratio
    falls and D's score gains on PE's; "open" otherwise."""
    if any(fit[f"{game} {reward}: forward loss, wide - narrow"].above(0) != "reversed" for reward in COMPARED_REWARDS):
        return "open"
    ratio_change = fit[f"{game}: PE scoring ratio, wide - narrow"].above(0)
    lead_change = fit[f"{game}: D - PE score, wide - narrow"].above(0)
    if ratio_change == "supported" or lead_change == "reversed":
        return "refuted"
    if measured[f"{game}: PE ratio - D ratio"].above(0) == "supported" and (ratio_change, lead_change) == (
        "reversed",
        "supported",
    ):
        return "supported"
    return "open"


def ablation_claims(runs: list[Run]) -> dict:
    """The ablation of the pull (sticky off, the grid's settings, the primary window): prediction error paid, on
    every transition that changes the score, its mean reward on the others (`ppo.flattened_on`), against:
    - "PE flattened - PE score": where the pull makes prediction error's score, below 0;
    - "D - PE flattened score": where the pull is prediction error's whole lead, not below 0;
    - "PE flattened: scoring / other reward": the ablation's premise, 1 (no pull left)."""
    score = partial(window_score, start=PRIMARY_WINDOW[0], stop=PRIMARY_WINDOW[1])
    ratio = partial(scoring_reward_ratio, start=PRIMARY_WINDOW[0], stop=PRIMARY_WINDOW[1])
    flattened = {"scoring-": "flattened"}
    found = {}
    for game in SCALE_GAMES:
        pe, ablated, d = (
            cell(runs, game, reward, False, score, **varied)
            for reward, varied in (("prediction_error", {}), ("prediction_error", flattened), ("disagreement", {}))
        )
        found[f"{game}: PE flattened - PE score"] = statistics.difference(ablated, pe)
        found[f"{game}: D - PE flattened score"] = statistics.difference(d, ablated)
        found[f"{game}: PE flattened: scoring / other reward"] = statistics.mean(
            cell(runs, game, "prediction_error", False, ratio, **flattened)
        )
    return found


def ablation_verdict(found: dict, game: str) -> str:
    """The ablation's claim on `game`, "the pull toward the score is prediction error's lead", by the rule written
    before its runs:
    "refuted" where disagreement still scores lower than the flattened prediction error (the interval below 0);
    "supported" where flattening costs prediction error score (below 0) and disagreement no longer scores lower;
    "open" otherwise."""
    lead_left = found[f"{game}: D - PE flattened score"].above(0)
    if lead_left == "reversed":
        return "refuted"
    return "supported" if found[f"{game}: PE flattened - PE score"].above(0) == "reversed" else "open"


def tuned_settings(runs: list[Run], reward: str, seeds: tuple[int, ...] = CAUSES_TUNING_SEEDS) -> dict[str, object]:
    """H2's choice for `reward`, made on the tuning runs (sticky off, `seeds`): for each setting of TUNING_GRID, one at
    a time from the grid's, the value whose runs have the highest final score summed over the games and averaged
    over the seeds, ties to the grid's value (the first)."""
    runs, chosen = [run for run in runs if run.config.seed in seeds], {}
    for setting, values in TUNING_GRID.items():
        totals = []
        for value in values:
            per_game = [cell(runs, game, reward, False, final_score, **tuned_parts({setting: value})) for game in SCALE_GAMES]
            if any(len(scores) != len(seeds) for scores in per_game):
                raise ValueError(
                    f"H2's tuning of {reward} lacks runs of {setting}={value} on seeds {seeds}: "
                    "make minatar-causes-results makes them"
                )
            totals.append(sum(np.mean(scores) for scores in per_game))
        chosen[setting] = values[int(np.argmax(totals))]  # argmax takes the first of equal totals
    return chosen


def h2_margin(random_score: float, tuned_scores: dict[str, list[float]]) -> float:
    """H2's equivalence margin on one game: MARGIN_SHARE of the gap between a random agent's mean score and the mean
    score of the better tuned arm (`tuned_scores`: each reward's scores over the fresh seeds)."""
    return MARGIN_SHARE * (max(np.mean(scores) for scores in tuned_scores.values()) - random_score)


def h2_verdict(tuned_gap: statistics.Interval, margin: float) -> str:
    """H2 on one game from D - PE of the tuned arms (sticky off, fresh seeds), by the rule written before its runs:
    "refuted" where the tuned disagreement still scores lower (the interval below 0); "supported" where it scores
    as well (the interval above -margin, `MARGIN_SHARE` of the gap between a random agent and the better arm);
    "open" otherwise."""
    if tuned_gap.high < 0:
        return "refuted"
    return "supported" if tuned_gap.low > -margin else "open"


def tuned_parts(settings: dict[str, object]) -> dict[str, object]:
    """A choice of `tuned_settings` (by TUNING_GRID's names) as `cell`'s `varied`: the values that differ from the
    grid's (`changed_from_grid`), by their part of the run's name."""
    return {VARIED_SETTINGS[setting][0]: value for setting, value in changed_from_grid(settings).items()}


def tuned_claims(
    runs: list[Run], tuned: dict[str, dict], random_scores: dict[str, float], seeds: tuple[int, ...] = CAUSES_SEEDS
) -> dict:
    """H2's measurement on `seeds` (sticky off), each reward's arm run with its own choice `tuned[reward]`:
    - "<game>: tuned D - PE score": the scores' difference at the primary window (`h2_verdict` reads it);
    - "<game>: margin": `h2_margin` from a random agent's mean score `random_scores[game]`."""
    runs = [run for run in runs if run.config.seed in seeds]
    score = partial(window_score, start=PRIMARY_WINDOW[0], stop=PRIMARY_WINDOW[1])
    found = {}
    for game in SCALE_GAMES:
        scores = {r: cell(runs, game, r, False, score, **tuned_parts(tuned[r])) for r in COMPARED_REWARDS}
        if any(len(found_scores) != len(seeds) for found_scores in scores.values()):
            raise ValueError(f"H2's tuned arms on {game} lack runs on seeds {seeds}: make minatar-causes-results makes them")
        found[f"{game}: tuned D - PE score"] = statistics.difference(scores["disagreement"], scores["prediction_error"])
        found[f"{game}: margin"] = h2_margin(random_scores[game], scores)
    return found


def signal_claims(runs: list[Run], sticky: bool = False, first: tuple[float, float] = (0, CAUSES_WINDOW)) -> dict:
    """H3's measurements at the primary window (sticky off unless told), D against PE:
    - "D SNR - PE SNR" (`signal_to_noise`): H3 predicts below 0;
    - "D SNR, last - first window" (each seed's change, paired): H3 predicts below 0;
    - "D - PE distinct states a rollout": H3 predicts below 0;
    - "D - PE entropy": the policy's entropy, shown beside them."""
    found = {}
    last = PRIMARY_WINDOW
    for game in SCALE_GAMES:
        snr = {reward: cell(runs, game, reward, sticky, signal_to_noise) for reward in COMPARED_REWARDS}
        early = cell(runs, game, "disagreement", sticky, partial(signal_to_noise, start=first[0], stop=first[1]))
        found[f"{game}: D SNR - PE SNR"] = statistics.difference(snr["disagreement"], snr["prediction_error"])
        found[f"{game}: D SNR, last - first window"] = statistics.mean(np.subtract(snr["disagreement"], early))
        for name, column in (("distinct states a rollout", "distinct_states"), ("entropy", "entropy")):
            value = partial(window_mean, column=column, start=last[0], stop=last[1])
            found[f"{game}: D - PE {name}"] = statistics.difference(
                *(cell(runs, game, reward, sticky, value) for reward in COMPARED_REWARDS)
            )
    return found


def h3_verdict(found: dict, game: str) -> str:
    """H3 on `game`, by the rule written before its runs: "refuted" where disagreement's SNR is above prediction
    error's, or rises over training; "supported" where its SNR is below PE's, falls over training, and its rollouts
    hold fewer distinct states; "open" otherwise."""
    lower, falls, fewer = (
        found[f"{game}: {name}"].above(0)
        for name in ("D SNR - PE SNR", "D SNR, last - first window", "D - PE distinct states a rollout")
    )
    if "supported" in (lower, falls):
        return "refuted"
    return "supported" if (lower, falls, fewer) == ("reversed",) * 3 else "open"


def window_curve(
    runs: list[Run],
    game: str,
    reward: str,
    sticky: bool,
    value: Callable[..., float],
    width: int = CAUSES_WINDOW // 4,
    **varied,
) -> tuple[list[int], list[statistics.Interval]]:
    """`value(rows, start=, stop=)` of one cell's runs at each window of `width` steps to GRID_STEPS, as the mean over
    seeds and its Student t 95% interval: a curve over training with its band (the claims read the last window)."""
    stops = list(range(width, GRID_STEPS + 1, width))
    found = [
        statistics.mean(cell(runs, game, reward, sticky, partial(value, start=stop - width, stop=stop), **varied))
        for stop in stops
    ]
    return stops, found


def sanity_check(runs: list[Run], sticky: bool = False, **varied) -> dict[str, statistics.Interval]:
    """The sanity check (section 5.1) on these runs at the primary window: D - PE of the scores, each game."""
    score = partial(window_score, start=PRIMARY_WINDOW[0], stop=PRIMARY_WINDOW[1])
    return {
        f"{game}: D - PE score": statistics.difference(
            *(cell(runs, game, reward, sticky, score, **varied) for reward in COMPARED_REWARDS)
        )
        for game in SCALE_GAMES
    }
