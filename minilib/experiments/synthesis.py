"""The course's verdicts on the paper's claims, gathered from data/results/ in one place (notebook 10).

Every verdict here is one that a notebook computes and asserts on the same runs; this module only collects them,
says what each reads as against the paper, and adds nothing typed by hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from minilib import statistics
from minilib.experiments import minatar, noisy_mnist, noisy_tv, sweep, tabletop
from minilib.experiments.results import load_runs

# how a verdict reads against the paper, by the kind of claim: "better" (one method ahead of another, a ratio above
# 1, a collapse) or "as well" (the paper's sanity check, a difference whose interval across 0 is what it predicts)
READINGS = {
    "better": {"supported": "reproduced", "undecided": "not shown", "reversed": "reversed"},
    "as well": {"supported": "reproduced", "undecided": "consistent", "reversed": "reversed"},
}
GROUPS = ("mechanism", "game score", "tabletop", "PPO term")  # what a claim is about, in the order of the synthesis


@dataclass(frozen=True)
class Verdict:
    """One of the paper's claims as this project tests it: where, what, the interval over seeds and its verdict."""

    group: str  # one of GROUPS
    notebook: str  # the notebook that tests and asserts it
    claim: str
    kind: str  # a key of READINGS
    interval: statistics.Interval
    verdict: str  # supported, reversed or undecided

    @property
    def reading(self) -> str:
        """The verdict against the paper: reproduced, consistent, not shown or reversed."""
        return READINGS[self.kind][self.verdict]


def _noisy_tv() -> list[Verdict]:
    found = noisy_tv.claims(load_runs("noisy_tv"))
    picked = {
        "with the TV, prediction error presses the remote more than disagreement": ("mechanism", "better"),
        "with the TV, disagreement reaches the goal more often than prediction error": ("game score", "better"),
        f"without the TV, the two reach the goal about as often (within {noisy_tv.ABOUT_AS_WELL:g})": ("game score", "better"),
    }
    return [Verdict(group, "02", f"noisy TV: {name}", kind, *found[name]) for name, (group, kind) in picked.items()]


def _games() -> list[Verdict]:
    grid = minatar.grid_runs()
    found = [("03", f"MinAtar {name}", interval) for name, interval in minatar.claims(grid).items()]
    ale = load_runs("atari", game=("Breakout", "Pong"), seed=sweep.ATARI_SEEDS, differentiable_coef=0.0)
    found += [("03", f"ALE {name}", interval) for name, interval in minatar.claims(ale, games=("Breakout", "Pong")).items()]
    verdicts = []
    for notebook, name, interval in found:
        if "hurts PE more" not in name:  # this project's contrast, not one of the paper's two claims
            kind = "as well" if "sanity" in name else "better"
            verdicts.append(Verdict("game score", notebook, name, kind, interval, interval.above()))
    mechanism = minatar.mechanism_claims(grid, games=minatar.CLAIM_GAMES)
    last = list(mechanism)[-1]
    for name, interval in mechanism[last].items():
        if "PE ratio - D ratio" in name:  # prediction error pays more than disagreement for the replaced steps
            claim = f"MinAtar {name} (the steps a sticky action replaced, {last[0]:,}-{last[1]:,} steps)"
            verdicts.append(Verdict("mechanism", "08", claim, "better", interval, interval.above()))
    return verdicts


def _tabletop() -> list[Verdict]:
    found = tabletop.claims(tabletop.course_runs(load_runs("tabletop")))
    paper = (
        f"the differentiable policy reaches {tabletop.RATE:.0%} in fewer samples than REINFORCE curiosity (x, vs 1)",
        "... an order of magnitude fewer (the same ratio, vs 10)",
        "held out, the differentiable policy touches more often than random",
        "held out, REINFORCE curiosity touches less often than random (the paper's collapse)",
    )
    return [
        Verdict("tabletop", "04", f"tabletop {table}: {name}", "better", *found[table, name])
        for table in ("3d", "2d")
        for name in paper
    ]


def _ppo_term() -> list[Verdict]:
    enduro = {
        coef: load_runs("atari", game="Enduro", differentiable_coef=coef, seed=sweep.ENDURO_SEEDS) for coef in (0.0, 1.0)
    }
    runs = {
        coef: [
            r
            for r in load_runs("minatar", differentiable_coef=coef, seed=minatar.DIFFERENTIABLE_SEEDS)
            if not r.config.varied()
        ]
        for coef in (0.0, 1.0)
    }
    found = minatar.differentiable_claims(enduro[0.0], enduro[1.0], games=("Enduro",))
    found |= minatar.differentiable_claims(runs[0.0], runs[1.0], games=minatar.DIFFERENTIABLE_GAMES)
    return [
        Verdict("PPO term", "06", f"weight 1, {name}", "better", interval, interval.above())
        for name, interval in found.items()
        if "learns faster" in name
    ]


def noisy_mnist_verdicts(result: noisy_mnist.NoisyMnistResult) -> list[Verdict]:
    """Notebook 01's claims on a live run (`noisy_mnist.run`), as intervals over its seeds on the log scale: prediction
    error ends higher on the stochastic class than on the deterministic one, and disagreement falls on both."""
    ratios = noisy_mnist.claim_ratios(result)
    found = {
        "Noisy MNIST: prediction error ends higher on the stochastic class (log of the ratio)": statistics.mean(
            np.log(ratios["prediction_error_stochastic_over_deterministic"])
        ),
        **{
            f"Noisy MNIST: disagreement falls on the {kind} class (minus the log of end over start)": statistics.mean(
                -np.log(ratios[f"disagreement_end_over_start_{label}"])
            )
            for label, kind in ((0, "deterministic"), (1, "stochastic"))
        },
    }
    return [Verdict("mechanism", "01", name, "better", interval, interval.above()) for name, interval in found.items()]


def scale_by_window() -> dict[tuple[int, int], dict[str, statistics.Interval]]:
    """Notebook 08's scale curve: every claim's interval at each window (start, stop] of `minatar.scale_runs`."""
    return minatar.claims_by_window(minatar.scale_runs())


def paper_verdicts() -> list[Verdict]:
    """Every claim of the paper that the course tests on runs of data/results/, with its verdict, by GROUPS."""
    verdicts = _noisy_tv() + _games() + _tabletop() + _ppo_term()
    return sorted(verdicts, key=lambda v: GROUPS.index(v.group))
