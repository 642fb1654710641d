"""How often an interval over seeds covers a known difference: the percentile bootstrap (what the project used) and
Welch's t interval (`minilib.statistics`, what it uses), at 3 and 5 seeds a group, asked for 95%.

Two kinds of noise: normal groups of unequal spread, and noise like the runs' (each seed's final score in the MinAtar
grid minus its cell's mean, pooled, resampled and scaled per group to the cell spreads of the grid). Each trial
draws two groups whose true means differ by 1 and asks whether the interval holds 1. Run:
.venv/bin/python benchmarks/interval_coverage.py (writes benchmarks/results/interval_coverage.json; about a minute).
"""

import numpy as np
from _lib.record import write_results

from minilib import statistics
from minilib.experiments import minatar
from minilib.experiments.results import load_runs

TRIALS, RESAMPLES, SEEDS_PER_GROUP = 4000, 2000, (3, 5)


def percentile_bootstrap_covers(a: np.ndarray, b: np.ndarray, truth: float, rng: np.random.Generator) -> bool:
    """The percentile bootstrap of mean(a) - mean(b), each group resampled on its own (as the project's was)."""
    draws = a[rng.integers(len(a), size=(RESAMPLES, len(a)))].mean(1) - b[rng.integers(len(b), size=(RESAMPLES, len(b)))].mean(
        1
    )
    low, high = np.quantile(draws, [0.025, 0.975], method="inverted_cdf")
    return bool(low <= truth <= high)


def welch_covers(a: np.ndarray, b: np.ndarray, truth: float) -> bool:
    interval = statistics.difference(a, b)
    return bool(interval.low <= truth <= interval.high)


def run_like_residuals() -> tuple[np.ndarray, tuple[float, float]]:
    """Each grid run's final score minus its cell's mean, over every cell, standardised; and two cells' spreads."""
    runs = load_runs("minatar", seed=minatar.REPORTED_SEEDS, differentiable_coef=0.0, episode_end_target="final")
    cells: dict[tuple, list[float]] = {}
    for run in runs:
        cells.setdefault((run.config.game, run.config.reward, run.config.sticky), []).append(minatar.final_score(run.rows))
    residuals = np.concatenate([np.asarray(v) - np.mean(v) for v in cells.values() if len(v) > 1])
    spreads = sorted(np.std(v, ddof=1) for v in cells.values() if len(v) > 1)
    return residuals / residuals.std(), (spreads[len(spreads) // 4], spreads[3 * len(spreads) // 4])


def coverage(noise, n: int, rng: np.random.Generator) -> dict[str, float]:
    hits = {"percentile_bootstrap": 0, "welch": 0}
    for _ in range(TRIALS):
        a, b = 1.0 + noise(0, n), noise(1, n)
        hits["percentile_bootstrap"] += percentile_bootstrap_covers(a, b, 1.0, rng)
        hits["welch"] += welch_covers(a, b, 1.0)
    return {name: count / TRIALS for name, count in hits.items()}


def main() -> None:
    rng = np.random.default_rng(0)
    residuals, spreads = run_like_residuals()
    noises = {
        "normal, spreads 1 and 2": lambda group, n: rng.normal(0.0, (1.0, 2.0)[group], n),
        "the runs' residuals, their cells' quartile spreads": lambda group, n: spreads[group] * rng.choice(residuals, n),
    }
    results = {}
    for label, noise in noises.items():
        for n in SEEDS_PER_GROUP:
            results[f"{label}, {n} seeds"] = found = coverage(noise, n, rng)
            print(f"{label:52s} n={n}: " + ", ".join(f"{k} {v:.3f}" for k, v in found.items()))
    write_results(
        __file__,
        results,
        {"trials": TRIALS, "resamples": RESAMPLES, "asked": 0.95, "residuals": len(residuals), "spreads": list(spreads)},
    )


if __name__ == "__main__":
    main()
