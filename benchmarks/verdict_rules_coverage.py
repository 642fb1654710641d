"""How often the project's two newer verdict rules cover what they state, on simulated experiments with a known answer.

1. The band over windows (`statistics.simultaneous_level`): two groups of 5 seeds, 30 windows of a learning curve
   whose true difference is 0 everywhere, the windows' noise as correlated from one window to the next as the scale
   curve's runs (an AR(1) whose coefficient is the runs' lag-one correlation of each seed's window score about its
   cell's mean). Asked: how often do all 30 intervals hold 0 at once, pointwise at 95% and in the band.
2. The ratio of restricted geometric means of times to a goal (`statistics.ratio(..., censored_at=)`): two groups
   of 5 log-normal times, censored at a common horizon that about a fifth of the slower group's runs do not reach.
   Its truth, exp(E log min(T_a, h) - E log min(T_b, h)), comes from a million draws. Asked: how often the 95%
   interval holds it.

Run: .venv/bin/python benchmarks/verdict_rules_coverage.py (writes benchmarks/results/verdict_rules_coverage.json).
"""

import numpy as np
from _lib.record import write_results

from minilib import statistics
from minilib.experiments import minatar

TRIALS, SEEDS, WINDOWS = 4000, 5, 30
HORIZON, MEDIANS, LOG_SPREAD = 1040.0, (600.0, 300.0), 0.6  # the slower group's median, the faster's


def lag_one_correlation() -> float:
    """The scale curve's runs: each seed's window score minus its cell's mean at that window, correlated with the
    same seed's at the next window, pooled over cells."""
    runs = [run for run in minatar.scale_runs() if run.config.reward in minatar.COMPARED_REWARDS]
    spans = minatar.windows(runs)
    cells: dict[tuple, list[list[float]]] = {}
    for run in runs:
        scores = [minatar.window_score(run.rows, start, stop) for start, stop in spans]
        cells.setdefault((run.config.game, run.config.reward, run.config.sticky), []).append(scores)
    residuals = [np.asarray(c) - np.mean(c, axis=0) for c in cells.values() if len(c) > 1]  # [seed, window] each
    now = np.concatenate([r[:, :-1].ravel() for r in residuals])
    later = np.concatenate([r[:, 1:].ravel() for r in residuals])
    return float(np.corrcoef(now, later)[0, 1])


def correlated_windows(rng: np.random.Generator, rho: float) -> np.ndarray:
    """[SEEDS, WINDOWS] stationary AR(1) noise of unit variance."""
    noise = np.empty((SEEDS, WINDOWS))
    noise[:, 0] = rng.normal(size=SEEDS)
    for window in range(1, WINDOWS):
        noise[:, window] = rho * noise[:, window - 1] + np.sqrt(1 - rho**2) * rng.normal(size=SEEDS)
    return noise


def band_coverage(rng: np.random.Generator, rho: float) -> dict[str, float]:
    levels = {"pointwise 95%": 0.95, "band (Bonferroni over the windows)": statistics.simultaneous_level(WINDOWS)}
    hits = dict.fromkeys(levels, 0)
    for _ in range(TRIALS):
        a, b = correlated_windows(rng, rho), 2.0 * correlated_windows(rng, rho)  # unequal spreads, as the rewards'
        for name, level in levels.items():
            intervals = [statistics.difference(a[:, w], b[:, w], level) for w in range(WINDOWS)]
            hits[name] += all(i.low <= 0.0 <= i.high for i in intervals)
    return {name: count / TRIALS for name, count in hits.items()}


def restricted_ratio_coverage(rng: np.random.Generator) -> dict[str, float]:
    draw = lambda median, n: np.exp(np.log(median) + LOG_SPREAD * rng.normal(size=n))  # noqa: E731
    restricted_log_mean = lambda median: np.log(np.minimum(draw(median, 1_000_000), HORIZON)).mean()  # noqa: E731
    truth = float(np.exp(restricted_log_mean(MEDIANS[0]) - restricted_log_mean(MEDIANS[1])))
    hits, censored = 0, 0
    for _ in range(TRIALS):
        slow, fast = draw(MEDIANS[0], SEEDS), draw(MEDIANS[1], SEEDS)
        censored += int((slow > HORIZON).sum())
        slow[slow > HORIZON] = np.inf  # a run that never reached the goal within the horizon
        interval = statistics.ratio(slow, fast, censored_at=HORIZON)
        hits += interval.low <= truth <= interval.high
    return {"truth": truth, "share_censored_in_the_slower_group": censored / (TRIALS * SEEDS), "coverage": hits / TRIALS}


def main() -> None:
    rng = np.random.default_rng(0)
    rho = lag_one_correlation()
    results = {"lag_one_correlation_of_the_windows": rho, "all_windows_covered": band_coverage(rng, rho)}
    results["restricted_ratio"] = restricted_ratio_coverage(rng)
    print(results)
    write_results(
        __file__,
        results,
        {"trials": TRIALS, "seeds": SEEDS, "windows": WINDOWS, "asked": 0.95, "horizon": HORIZON, "medians": list(MEDIANS)},
    )


if __name__ == "__main__":
    main()
