"""The course's verdicts on the paper's claims, gathered from data/results/ in one place (notebook 10 and the README).

Every interval here is one that a notebook computes and asserts on the same runs; this module collects them, reads
each against its claim by the one rule of `minilib.statistics` with the margin stated here, and gives every claim
that does not reproduce its cause as the evidence stands and the cheapest test that would decide it, priced from the
committed runs' own wall times.

The margins (the smallest difference that would matter), fixed in this module before its verdicts were read:
- game scores: `minatar.SHARE_OF_GAP` of the gap between a random agent's score and the better method's (`share_of_gap`);
- rates and shares (success, remote presses, held-out touches): RATE_MARGIN;
- ratios (samples to a goal, Noisy MNIST's errors): a factor of RATIO_MARGIN either way;
- the mechanism's reward ratios: MECHANISM_MARGIN.
"Larger" claims are read against their null, "as good as" against -margin (non-inferiority), "about as often"
within +-margin (equivalence); the forest plot puts every interval in units of its margin.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache

import numpy as np

from minilib import statistics
from minilib.experiments import atari, minatar, noisy_mnist, noisy_tv, tabletop
from minilib.experiments.results import RESULTS_DIR, load_runs

RATE_MARGIN = noisy_tv.ABOUT_AS_WELL  # a tenth of the steps, episodes or touches
RATIO_MARGIN = 1.25  # a quarter more or less
MECHANISM_MARGIN = 0.1  # a tenth more reward on a replaced step than on the others, relative to the other reward's
CORES = 2  # the laptop of the course: a test's cost is its runs' wall time over this many runs at once
READINGS = {"supported": "reproduced", "undecided": "not shown", "reversed": "reversed"}  # the verdict against the paper
KINDS = ("larger", "as good as", "about equal")  # how a claim reads its interval (`Verdict.verdict`)
GROUPS = ("mechanism", "game score", "tabletop", "PPO term")  # what a claim is about, in the order of the synthesis
BENCHMARK_RESULTS = RESULTS_DIR.parents[1] / "benchmarks" / "results"


@dataclass(frozen=True)
class Verdict:
    """One of the paper's claims as this project tests it: where, what, the interval over seeds, its null and margin."""

    group: str  # one of GROUPS
    notebook: str  # the notebook that tests and asserts it
    claim: str
    kind: str  # one of KINDS
    interval: statistics.Interval
    margin: float  # additive, or a factor for a ratio (an interval on the log scale, read "larger" only)
    null: float = 0.0  # what "larger" is read against (0 for a difference, 1 or 10 for a ratio)
    sensitivity: str = ""  # how the verdict moves with a threshold it hinges on, where one does

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown kind of claim {self.kind!r}: choose one of {', '.join(KINDS)}")
        if self.interval.log_scale and self.kind != "larger":
            raise ValueError(f"a ratio's claim reads 'larger' against its null, not {self.kind!r}")

    @property
    def verdict(self) -> str:
        """supported, reversed or undecided, by the claim's kind (`statistics`' one rule)."""
        return self.read(self.interval)

    def read(self, interval: statistics.Interval) -> str:
        """`interval` (this claim's, or the same statistic's at another level) read by the claim's kind."""
        if self.kind == "larger":
            return interval.above(self.null)
        return interval.no_worse_than(self.margin) if self.kind == "as good as" else interval.within(self.margin)

    @property
    def reading(self) -> str:
        """The verdict against the paper: reproduced, not shown or reversed."""
        return READINGS[self.verdict]

    def in_margins(self) -> tuple[float, float, float]:
        """The estimate and the interval's ends as distances from the null in units of the margin (log units for a
        ratio), the common scale of the forest plot; a margin of 0 (a game no arm scores on) leaves them as they are."""
        values = np.array([self.interval.estimate, self.interval.low, self.interval.high])
        if self.interval.log_scale:
            return tuple((np.log(values) - np.log(self.null or 1.0)) / np.log(self.margin))
        return tuple((values - self.null) / (self.margin or 1.0))


@cache
def random_score(suite: str, game: str) -> float:
    """A uniformly random agent's mean score, sticky off, over as many episodes as notebook 03's at the course budget
    (each suite's default): the floor of a game's margin."""
    return float(np.mean((minatar if suite == "MinAtar" else atari).random_agent_returns(game, False)))


def _noisy_tv() -> list[Verdict]:
    found = noisy_tv.claims(load_runs("noisy_tv"))
    picked = {
        "with the TV, prediction error presses the remote more than disagreement": ("mechanism", "larger"),
        "with the TV, disagreement reaches the goal more often than prediction error": ("game score", "larger"),
        f"without the TV, the two reach the goal about as often (within {noisy_tv.ABOUT_AS_WELL:g})": (
            "game score",
            "about equal",
        ),
        "with the TV, the ensemble reaches the goal more often than dropout disagreement": ("game score", "larger"),
        "with the TV, dropout disagreement presses the remote more than the ensemble": ("mechanism", "larger"),
    }
    return [Verdict(g, "02", f"noisy TV: {name}", kind, found[name][0], RATE_MARGIN) for name, (g, kind) in picked.items()]


def _score_verdicts(runs, games, suite: str, notebook: str) -> list[Verdict]:
    """The sanity ("as good as", against `minatar.sanity_margins`) and sticky ("larger") claims of `minatar.claims`."""
    margins = minatar.sanity_margins(runs, {game: random_score(suite, game) for game in games})
    verdicts = []
    for name, interval in minatar.claims(runs, games=games).items():
        if "hurts PE more" in name:  # this project's contrast, not one of the paper's two claims
            continue
        kind = "larger" if "sticky on" in name else "as good as"  # the sticky claim's forest unit: the game's margin
        verdicts.append(Verdict("game score", notebook, f"{suite} {name}", kind, interval, margins[name.split(" ")[0]]))
    return verdicts


def _games() -> list[Verdict]:
    grid = minatar.grid_runs()
    verdicts = _score_verdicts(grid, minatar.CLAIM_GAMES, "MinAtar", "03")
    ale = load_runs("atari", game=("Breakout", "Pong"), seed=atari.ATARI_SEEDS, differentiable_coef=0.0)
    verdicts += _score_verdicts(ale, ("Breakout", "Pong"), "ALE", "03")
    mechanism = minatar.mechanism_claims(grid, games=minatar.CLAIM_GAMES)
    last = list(mechanism)[-1]  # the primary window
    for name, interval in mechanism[last].items():
        if "PE ratio - D ratio" in name:  # prediction error pays more than disagreement for the replaced steps
            claim = f"MinAtar {name} (the steps a sticky action replaced, {last[0]:,}-{last[1]:,} steps)"
            verdicts.append(Verdict("mechanism", "08", claim, "larger", interval, MECHANISM_MARGIN))
    return verdicts


def _tabletop() -> list[Verdict]:
    runs = load_runs("tabletop")
    course = tabletop.course_runs(runs)
    faster = f"the differentiable policy reaches {tabletop.RATE:.0%} in fewer samples than REINFORCE curiosity (x, vs 1)"
    paper = {
        faster: 1.0,
        "... an order of magnitude fewer (the same ratio, vs 10)": 10.0,
        "held out, the differentiable policy touches more often than random": 0.0,
        "held out, REINFORCE curiosity touches less often than random (the paper's collapse)": 0.0,
    }
    found = tabletop.claims(course)
    verdicts = []
    for table in ("3d", "2d"):
        sensitivity = tabletop.threshold_sensitivity(course, table, "reinforce_curiosity", "differentiable")
        for name, null in paper.items():
            ratio = null != 0.0
            verdicts.append(
                Verdict(
                    "tabletop",
                    "04",
                    f"tabletop {table}: {name}",
                    "larger",
                    found[table, name][0],
                    RATIO_MARGIN if ratio else RATE_MARGIN,
                    null,
                    tabletop.sensitivity_summary(sensitivity, null) if ratio else "",
                )
            )
    settings = {
        **tabletop.setup_claims(runs),
        **{(f"plain REINFORCE, {t}", c): v for (t, c), v in tabletop.plain_claims(runs).items()},
    }
    pairs = {
        "random_features": ("2d", "reinforce_curiosity", "random_features"),
        "large_actions": ("2d", "reinforce_curiosity", "large_actions"),
    }
    pairs |= {f"plain REINFORCE, {t}": (t, "reinforce_plain", "course") for t in ("3d", "2d")}
    for (setting, name), (interval, _) in settings.items():
        if not name.startswith("the straight-through policy reaches"):
            continue
        table, slower, setup = pairs[setting]
        sensitivity = tabletop.threshold_sensitivity(runs, table, slower, "differentiable", setup)
        verdicts.append(
            Verdict(
                "tabletop",
                "07",
                f"tabletop, {setting.replace('_', ' ')}: {name}",
                "larger",
                interval,
                RATIO_MARGIN,
                1.0,
                tabletop.sensitivity_summary(sensitivity),
            )
        )
    return verdicts


def _ppo_term() -> list[Verdict]:
    enduro = {
        coef: load_runs("atari", game="Enduro", differentiable_coef=coef, seed=atari.ENDURO_SEEDS) for coef in (0.0, 1.0)
    }
    weights = (0.0, 1.0, minatar.TUNED_DIFFERENTIABLE_COEF)
    runs = {
        coef: [
            r
            for r in load_runs("minatar", differentiable_coef=coef, seed=minatar.DIFFERENTIABLE_SEEDS)
            if not r.config.varied()
        ]
        for coef in weights
    }
    found = {
        ("Enduro", 1.0, name): i for name, i in minatar.differentiable_claims(enduro[0.0], enduro[1.0], ("Enduro",)).items()
    }
    for coef in weights[1:]:
        claims = minatar.differentiable_claims(runs[0.0], runs[coef], games=minatar.DIFFERENTIABLE_GAMES)
        found |= {(name.split(":")[0], coef, name): interval for name, interval in claims.items()}
    verdicts = []
    for (game, coef, name), interval in found.items():
        if "learns faster" not in name:
            continue
        arms = (runs[0.0], runs[coef]) if game != "Enduro" else (enduro[0.0], enduro[1.0])
        means = [np.mean(minatar.cell_scores(arm, game, "disagreement", True)) for arm in arms]
        if any(means):
            floor = random_score("ALE" if game == "Enduro" else "MinAtar", game)
            margin = statistics.share_of_gap(max(means), floor, minatar.SHARE_OF_GAP)
        else:  # no arm scored (Enduro): no gap to take a share of
            margin = 0.0
        verdicts.append(Verdict("PPO term", "06", f"weight {coef:g}, {name}", "larger", interval, margin))
    return verdicts


def noisy_mnist_verdicts(result: noisy_mnist.NoisyMnistResult) -> list[Verdict]:
    """Notebook 01's claims on a live run (`noisy_mnist.run`), as intervals over its seeds of the ratios: prediction
    error ends higher on the stochastic class than on the deterministic one, and disagreement falls on both."""
    ratios = noisy_mnist.claim_ratios(result)
    found = {
        "Noisy MNIST: prediction error ends higher on the stochastic class (end error, stochastic over deterministic)": ratios[
            "prediction_error_stochastic_over_deterministic"
        ],
        **{
            f"Noisy MNIST: disagreement falls on the {kind} class (start over end)": 1
            / ratios[f"disagreement_end_over_start_{label}"]
            for label, kind in ((0, "deterministic"), (1, "stochastic"))
        },
    }
    return [
        Verdict("mechanism", "01", name, "larger", statistics.ratio(values, np.ones_like(values)), RATIO_MARGIN, 1.0)
        for name, values in found.items()
    ]


def scale_by_window(band: bool = False) -> dict[tuple[int, int], dict[str, statistics.Interval]]:
    """Notebook 08's scale curve: every claim's interval at each window (start, stop] of `minatar.scale_runs`, with
    `band` the simultaneous band over the windows (`minatar.claims_by_window`)."""
    return minatar.claims_by_window(minatar.scale_runs(), band=band)


def paper_verdicts() -> list[Verdict]:
    """Every claim of the paper that the course tests on runs of data/results/, with its verdict, by GROUPS."""
    verdicts = _noisy_tv() + _games() + _tabletop() + _ppo_term()
    return sorted(verdicts, key=lambda v: GROUPS.index(v.group))


def family_verdicts(verdicts: list[Verdict]) -> dict[str, str]:
    """Each claim's verdict when all of `verdicts` are read at once (Bonferroni, `statistics.simultaneous_level`):
    what stands after chance's share of verdicts over so many claims is taken out."""
    level = statistics.simultaneous_level(len(verdicts))
    return {v.claim: v.read(v.interval.at_level(level)) for v in verdicts}


def chance_verdicts(n_claims: int, level: float = 0.95) -> float:
    """How many of `n_claims` claims chance alone would decide, were no claim's effect real, each read by its own
    interval at `level`: (1 - level) a claim, in expectation, however the claims are correlated."""
    return (1 - level) * n_claims


@dataclass(frozen=True)
class Cause:
    """Why a claim does not reproduce, as the evidence stands, and the cheapest test that would decide it."""

    kind: str  # method, budget, setup or seeds
    evidence: str  # what supports it: the notebook and figure
    test: str  # the cheapest decisive test
    runs: int  # the runs it needs
    like: tuple[str, dict]  # the committed runs (experiment, load_runs filter) whose mean wall time prices one
    falsifier: str = ""  # for a budget: what result would have falsified "not reproduced at this budget"
    factor: float = 1.0  # a run of the test's wall time over one of `like`'s, at least, where it is larger

    def hours(self) -> float:
        """The test's cost on the course's laptop: its runs at the mean wall time of the runs it repeats (`like`, as
        many of each method as the test makes), CORES at once; a run at the paper's budget priced by
        `benchmarks/paper_budget_cost.py`."""
        experiment, where = self.like
        if experiment == "paper":
            found = json.loads((BENCHMARK_RESULTS / "paper_budget_cost.json").read_text())["results"]
            return self.runs * found["days_per_paper_run"] * 24 / CORES
        seconds = [run.manifest["wall_seconds"] for run in load_runs(experiment, **where)]
        return self.runs * self.factor * float(np.mean(seconds)) / 3600 / CORES


SCALE_FALSIFIER = "a window of the scale curve's band to 3,000,000 steps (notebook 08) whose interval lay above 0"
PAPER_RUN = ("paper", {})
MINATAR_RUN = ("minatar", {"seed": minatar.REPORTED_SEEDS, "total_steps": minatar.GRID_STEPS})
FRESH_PAIR = {"method": ("differentiable", "reinforce_curiosity"), "seed": tabletop.REPORTED_SEEDS}  # one of each
MECHANISM_CAUSE = Cause(
    "setup",
    "notebook 08, figure 08_mechanism_grid: in the random features a sticky action moves the next observation by a "
    "few per cent of a step's change, so neither reward has much to pay for",
    "a MinAtar game with a noisy-TV-like distractor, five seeds of each reward",
    10,
    MINATAR_RUN,
)
HELD_OUT_CAUSE = Cause(
    "setup",
    "notebook 07: neither REINFORCE collapses here, the plain one of the paper's text neither; the paper's robot had "
    "1.6 million actions and real objects",
    "the held-out test of the 65,536-action runs, against a random agent's five runs at that size",
    5,
    ("tabletop", {"method": "random"}),
)
CAUSES = {  # a claim's opening words: its cause; every claim that does not reproduce has one (tests/test_synthesis.py)
    **{f"MinAtar {game}: PE ratio": MECHANISM_CAUSE for game in minatar.CLAIM_GAMES},
    **{f"tabletop {table}: held out, REINFORCE curiosity": HELD_OUT_CAUSE for table in ("3d", "2d")},
    "noisy TV: with the TV, disagreement reaches": Cause(
        "seeds",
        "notebook 02, figure 02_noisy_tv_five_rewards: one disagreement seed of five never reaches the goal, the others do "
        "on most episodes",
        "ten more seeds of each reward with the TV",
        20,
        ("noisy_tv", {}),
    ),
    "noisy TV: with the TV, the ensemble reaches": Cause(
        "seeds",
        "notebook 02, figure 02_noisy_tv_five_rewards: the same seed of the ensemble fails; dropout's success varies by seed",
        "ten more seeds of each with the TV",
        20,
        ("noisy_tv", {}),
    ),
    "noisy TV: with the TV, dropout disagreement presses": Cause(
        "method",
        "notebook 02: dropout's masks share one network, whose disagreement on the TV's images is smaller than an "
        "ensemble's (the interval excludes 0, so seeds are not the cause); untested",
        "the remote share of dropout disagreement at a higher dropout rate, five seeds",
        5,
        ("noisy_tv", {}),
    ),
    "MinAtar space_invaders": Cause(
        "method",
        "notebook 09: prediction error pays more than disagreement for the scoring transitions, and flattening that pay "
        "costs it part of its lead, not all",
        "notebook 09's neighbourhood ablation: prediction error flattened around the scoring events, ten runs",
        10,
        MINATAR_RUN,
    ),
    "MinAtar breakout sanity": Cause(
        "seeds",
        "notebook 03, figure 03_minatar_sanity_check: the interval is wider than the margin on both sides",
        "ten more seeds of each reward, sticky off",
        20,
        MINATAR_RUN,
    ),
    "MinAtar freeway": Cause(
        "seeds",
        "notebook 03, figures 03_minatar_sanity_check and 03_minatar_sticky: two of five seeds of each reward score "
        "near 0 and the rest near the top, so the interval spans the margin",
        "ten more seeds of each reward, sticky on and off",
        40,
        MINATAR_RUN,
    ),
    "MinAtar breakout sticky": Cause(
        "budget",
        "notebook 08, figure 08_minatar_scale: undecided at every window of the band to ten times the grid's length",
        "the paper's length, 1e8 agent steps, five seeds of each reward on a GPU node",
        10,
        PAPER_RUN,
        SCALE_FALSIFIER,
    ),
    "ALE": Cause(
        "budget",
        "notebook 03, figure 03_ale: 1M frames, a quarter of a per cent of the paper's 4e8; where a claim is reversed, "
        "the reversal is MinAtar Space Invaders', whose cause notebook 09 narrows",
        "the paper's length, three seeds of each reward on a GPU node",
        6,
        PAPER_RUN,
        "disagreement ahead of prediction error on either game at 1M frames",
    ),
    "tabletop": Cause(
        "setup",
        "notebook 07, figure 07_ratio_by_setting: four times the actions gave the straight-through policy its one lead, "
        "at the goal 0.5 and at no other",
        "the tabletop at 262,144 actions (128 px), five seeds of each method, priced at four times the 65,536-action "
        "runs' wall time",
        10,
        ("tabletop", {**tabletop.setup_settings("large_actions"), **FRESH_PAIR}),
        factor=4.0,
    ),
    "tabletop, plain REINFORCE": Cause(
        "seeds",
        "notebook 07: one plain-REINFORCE run of five on each table never reaches the goal, and the verdict turns "
        "supported at the highest goals (the sensitivity beside it)",
        "ten more seeds of plain REINFORCE and of the straight-through policy on both tables",
        40,
        ("tabletop", {**tabletop.setup_settings("course"), **FRESH_PAIR, "method": ("reinforce_plain", "differentiable")}),
    ),
    "tabletop, random features": Cause(
        "seeds",
        "notebook 07: one run of each method never reaches the goal, which widens the interval on both sides",
        "ten more seeds of each method in the random features' setup",
        20,
        ("tabletop", {**tabletop.setup_settings("random_features"), **FRESH_PAIR}),
    ),
    "weight 1,": Cause(
        "method",
        "notebook 06, figure 06_minatar_differentiable: at the surrogate's weight the term drives the policy's entropy "
        "to 0 within tens of thousands of steps",
        "the tuned weight on fresh seeds, whose claims are the rows of weight 0.1",
        0,
        MINATAR_RUN,
    ),
    "weight 0.1,": Cause(
        "seeds",
        "notebook 06, the verdicts at weight 0.1: no interval above 0, and five seeds leave most of them undecided",
        "ten more seeds of each arm at the tuned weight",
        40,
        MINATAR_RUN,
    ),
    "weight 1, Enduro": Cause(
        "budget",
        "notebook 06: no episode of either arm scores in 1M frames",
        "the paper's length on Enduro, three seeds of each arm on a GPU node",
        6,
        PAPER_RUN,
        "a run of either arm that scored at 1M frames",
    ),
}


def cause_of(verdict: Verdict) -> Cause | None:
    """The cause of a claim that does not reproduce: the entry of CAUSES whose key opens the claim, the longest one."""
    keys = [key for key in CAUSES if verdict.claim.startswith(key)]
    return CAUSES[max(keys, key=len)] if keys else None
