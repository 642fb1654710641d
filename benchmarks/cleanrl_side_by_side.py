"""minilib's PPO side by side with CleanRL's `ppo_atari.py` on the same CPU, at CleanRL's sizes, with the compute-only
limit of minilib's networks at those sizes.

CleanRL (Huang et al. 2022) is the field's reference for a readable single-file PPO. Its script is read at run time
from a CleanRL git checkout at a pinned commit (CLEANRL_COMMIT; `git clone https://github.com/vwxyzjn/cleanrl` and pass
its folder), never copied into this repository, and run as it is, in a process of its own, with three adaptations
that change no arithmetic: gymnasium 1.4's names for two wrappers it calls by their old names (GrayScaleObservation,
FrameStack), a `tyro` that returns the arguments given here instead of parsing a command line, and a SummaryWriter
that, where the script logs an iteration's "charts/SPS" (its last line), reports the iteration's agent steps a
second and waits for the next turn (neither package is a dependency of the project). Its first iteration, with the
start-up, is not timed.

The sizes are CleanRL's defaults: Breakout without sticky actions, 8 envs x 128 steps, the Nature CNN and its 512-unit
layer, 4 epochs x 4 minibatches. minilib's plain PPO (`ppo.PPOTrainer` without a reward module: the extrinsic reward,
one value head) at the same sizes runs on its own ALE vector env, in each layout; the compute-only limit is the same
trainer on observations replayed at no cost (`_lib.replay`), in each layout, each round's faster being the limit
that round. Every process waits in OpenMP as the caller's environment says (libgomp's own spin where nothing is set:
in earlier runs of this side by side a short spin made plain PPO as often slower as faster, round by round).

A measurement is one iteration: CleanRL's rollout and update, one `run_update` of minilib's, the 8 envs stepped alone
for one rollout. Each process takes its turn, one measurement a round, in an order that rotates, so that all are
measured within a few seconds of one another and a machine whose speed drifts slows a round's measurements alike.
Each round gives a ratio, the median of the rounds is reported, with a distribution-free interval for it
(`median_interval`: the k-th lowest and k-th highest round, which hold the median of independent rounds with a
binomial probability, the widest k whose probability is at least 0.9), and the lag-1 autocorrelation of the rounds'
ratios, which tells whether rounds in a row hang together (their independence is what the interval assumes; at n
rounds, |r| beyond about 2 / sqrt(n) says they do). The fastest plain PPO names the layout that pays on this CPU.

The rollout bound. PPO's rollout alternates the policy's pass (it needs the observation) and the step (it needs the
action), and an update needs the whole rollout, so on two cores the stepping adds to the compute:
`rollout_overlap.py` finds a double-buffered rollout, which would hide it, slower than the rollout in turn, and one
on a core each hiding far less of it than the goal needs. The bound of each round is then the compute-only limit and
the stepping alone added up, 1 / (1 / limit + 1 / stepping) agent steps a second, and the real run's gap to it the
cost of the two taking turns.
Hypothesis: that bound is below twice CleanRL's speed, so that no plain PPO of minilib's networks and this emulator
reaches the goal on this CPU. Two earlier runs of this side by side measured five updates (or iterations) at a time,
a round lasting two and a half minutes: their medians were 1.75x (five rounds) and 1.93x (nine), and the interval
of the second reached 2.05x, wide because the machine's speed drifted between a round's measurements. Prediction:
measured an iteration at a time, over 61 rounds, the interval of the median bound lies below 2x CleanRL's speed.
Refuted if its upper end reaches 2x: the goal is then within reach of the data, and the gap between plain PPO and
the bound is what to close.

Run: .venv/bin/python benchmarks/cleanrl_side_by_side.py CLEANRL_CHECKOUT [rounds]
(writes benchmarks/results/cleanrl_side_by_side.json; about twenty seconds a round on a 2-core laptop).
"""

import math
import multiprocessing
import re
import subprocess
import sys
import time
import types
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from _lib.record import write_results
from _lib.replay import ReplayedObservations

CLEANRL_COMMIT = "fe8d8a03"  # "docs: fix PPO title, ..." (#549), 2025: ppo_atari.py on gymnasium, cleanrl_utils' wrappers
ROUNDS = 61
ENVS, STEPS = 8, 128  # CleanRL's defaults: an iteration is ENVS x STEPS agent steps
LEAST_COVERAGE = 0.9  # an interval read as a verdict holds the median at least this often (five rounds or more)
GOAL = 2.0  # plain PPO at twice CleanRL's speed, or at 0.8 of the limit where the limit is below twice CleanRL's
CLEANRL = "CleanRL ppo_atari.py"
LAYOUTS = {"fp32 NCHW": False, "fp32 channels_last": True}  # each layout's label: channels-last or not
PLAIN_PPO = {f"minilib plain PPO, {layout}": layout for layout in LAYOUTS}
LIMITS = {f"compute-only limit (minilib's networks), {layout}": layout for layout in LAYOUTS}
STEPPING = "ALE stepping alone (the 8 envs, ale-py's threads, random actions)"


def git_file(checkout: Path, path: str) -> str:
    """A file of CleanRL at CLEANRL_COMMIT, read from the checkout's history."""
    found = subprocess.run(["git", "-C", str(checkout), "show", f"{CLEANRL_COMMIT}:{path}"], capture_output=True, text=True)
    if found.returncode != 0:
        raise SystemExit(f"{checkout} holds no {path} at CleanRL's commit {CLEANRL_COMMIT}: {found.stderr.strip()}")
    return found.stdout


class RoundsDone(Exception):
    """Raised inside CleanRL's loop, where it logs an iteration, once the caller wants no more measurements."""


def cleanrl_worker(checkout: str, rounds: int, connection) -> None:
    """CleanRL's ppo_atari.py, run as `python ppo_atari.py` would run it, with the three adaptations of the docstring:
    one iteration a measurement, the first (with the start-up) not timed."""
    import ale_py
    import gymnasium as gym

    gym.register_envs(ale_py)
    gym.wrappers.GrayScaleObservation = gym.wrappers.GrayscaleObservation  # gymnasium 1.x's names
    gym.wrappers.FrameStack = gym.wrappers.FrameStackObservation
    utils = types.ModuleType("cleanrl_utils")
    utils.__path__ = []
    wrappers = types.ModuleType("cleanrl_utils.atari_wrappers")
    exec(compile(git_file(Path(checkout), "cleanrl_utils/atari_wrappers.py"), "atari_wrappers.py", "exec"), wrappers.__dict__)
    turn = {"resumed": None, "steps": None}

    class SummaryWriter:
        def __init__(self, *args, **kwargs): ...

        def add_text(self, *args, **kwargs): ...

        def add_scalar(self, tag, value, step):
            if tag != "charts/SPS":  # the iteration's last line: it ends here
                return
            if turn["resumed"] is None:
                connection.send("ready")
            else:
                connection.send((step - turn["steps"]) / (time.perf_counter() - turn["resumed"]))
            if connection.recv() != "measure":
                raise RoundsDone
            turn["resumed"], turn["steps"] = time.perf_counter(), step

        def close(self): ...

    tensorboard = types.ModuleType("torch.utils.tensorboard")
    tensorboard.SummaryWriter = SummaryWriter
    tyro = types.ModuleType("tyro")
    tyro.cli = lambda args_class: args_class(total_timesteps=(rounds + 1) * ENVS * STEPS, cuda=False)
    sys.modules.update({"cleanrl_utils": utils, "cleanrl_utils.atari_wrappers": wrappers, "tyro": tyro})
    sys.modules["torch.utils.tensorboard"] = tensorboard
    try:
        script = compile(git_file(Path(checkout), "cleanrl/ppo_atari.py"), "ppo_atari.py", "exec")
        exec(script, {"__name__": "__main__", "__file__": "ppo_atari.py"})
    except RoundsDone:
        pass


def minilib_config():
    from minilib import nets, ppo

    return ppo.PPOConfig(
        n_envs=ENVS,
        n_steps=STEPS,
        epochs=4,
        n_minibatches=4,
        lr=2.5e-4,
        ext_coef=1.0,
        int_coef=0.0,
        conv=nets.REFERENCE_CONV,
        hidden=512,
        total_steps=1_000_000,
    )


def minilib_trainer(channels_last: bool, replayed: bool):
    """minilib's plain PPO at CleanRL's sizes on ALE Breakout (sticky off), or on its replayed observations."""
    from minilib import ppo
    from minilib.envs.atari import AtariVector

    envs = AtariVector("Breakout", ENVS, sticky=False)
    return ppo.PPOTrainer(
        ReplayedObservations(envs) if replayed else envs, replace(minilib_config(), channels_last=channels_last)
    )


def serve(connection, iteration) -> None:
    """A worker's turns: `iteration()` once not timed, then timed once for each "measure", its ENVS x STEPS agent steps
    a second sent back, until any other message."""
    iteration()
    connection.send("ready")
    while connection.recv() == "measure":
        start = time.perf_counter()
        iteration()
        connection.send(ENVS * STEPS / (time.perf_counter() - start))


def minilib_worker(channels_last: bool, replayed: bool, connection) -> None:
    """`minilib_trainer`'s agent steps a second, one update a measurement."""
    serve(connection, minilib_trainer(channels_last, replayed).run_update)


def stepping_worker(connection) -> None:
    """The 8 envs of `minilib_trainer` stepped alone with random actions, one rollout a measurement."""
    from minilib.envs.atari import AtariVector

    envs = AtariVector("Breakout", ENVS, sticky=False)
    envs.reset(seed=0)
    actions = np.random.default_rng(0)

    def rollout():
        for _ in range(STEPS):
            envs.step(actions.integers(envs.single_action_space.n, size=ENVS))

    serve(connection, rollout)


def median_interval(values: np.ndarray, least_coverage: float = LEAST_COVERAGE) -> tuple[float, float, float]:
    """The k-th lowest and k-th highest of `values`, independent draws, with the probability that they hold the draws'
    median, 1 - 2 P(Binomial(n, 1/2) < k), for the largest k whose probability is at least `least_coverage`."""
    ordered, n = np.sort(values), len(values)
    coverage = [1 - 2 * sum(math.comb(n, i) for i in range(k)) / 2**n for k in range(1, (n + 1) // 2 + 1)]
    k = max((k for k, held in enumerate(coverage, start=1) if held >= least_coverage), default=1)
    return float(ordered[k - 1]), float(ordered[n - k]), coverage[k - 1]


def lag1_autocorrelation(values: np.ndarray) -> float:
    """How much each round's value follows the one before: the correlation of the series with itself a round later."""
    centred = values - values.mean()
    spread = np.sum(centred**2)
    return float(np.sum(centred[1:] * centred[:-1]) / spread) if spread else float("nan")  # a constant series: none


def goal_reading(
    ratio: float, share: float, limit_ratio: float, bound: tuple[float, tuple[float, float, float]], share_of_bound: float
) -> str:
    """Whether the fastest plain PPO meets the goal: GOAL x CleanRL's speed, or 0.8 of the compute-only limit where the
    limit is below GOAL x; where neither, whether the rollout bound (its median ratio to CleanRL and `median_interval`)
    forbids it (the docstring)."""
    if ratio >= GOAL:
        return f"met: {ratio:.2f}x CleanRL (goal {GOAL:g}x)"
    if limit_ratio < GOAL:
        return (
            f"{'met' if share >= 0.8 else 'not met'}: the limit is {limit_ratio:.2f}x CleanRL, below {GOAL:g}x, and "
            f"plain PPO runs at {share:.2f} of it (goal 0.8)"
        )
    median, (low, high, coverage) = bound
    if coverage < LEAST_COVERAGE:
        return f"not met: {ratio:.2f}x CleanRL (goal {GOAL:g}x), and too few rounds to read the rollout bound's interval"
    if high < GOAL:
        return (
            f"not met, and forbidden by the rollout bound: {ratio:.2f}x CleanRL (goal {GOAL:g}x); the compute-only limit "
            f"is {limit_ratio:.2f}x, but with the stepping that the rollout cannot hide the bound is "
            f"{median:.2f}x, its interval ({low:.2f}-{high:.2f}, {coverage:.2f}) below {GOAL:g}x, "
            f"and plain PPO runs at {share_of_bound:.2f} of it"
        )
    return (
        f"not met: {ratio:.2f}x CleanRL (goal {GOAL:g}x), and the interval of the rollout bound reaches {high:.2f}x "
        f"({low:.2f}-{high:.2f}, {coverage:.2f})"
    )


def measure(checkout: str, rounds: int) -> dict[str, list[float]]:
    """Each worker's agent steps a second, one measurement a round, the workers taking turns in a rotating order."""
    spawn = multiprocessing.get_context("spawn")
    targets = {CLEANRL: (cleanrl_worker, (checkout, rounds))}
    targets |= {name: (minilib_worker, (LAYOUTS[layout], False)) for name, layout in PLAIN_PPO.items()}
    targets |= {name: (minilib_worker, (LAYOUTS[layout], True)) for name, layout in LIMITS.items()}
    targets[STEPPING] = (stepping_worker, ())
    workers = {}
    for name, (target, args) in targets.items():  # built one at a time, so that no build competes for the cores
        ours, theirs = spawn.Pipe()
        process = spawn.Process(target=target, args=(*args, theirs), daemon=True)
        process.start()
        theirs.close()  # the worker's end: closed here, so that a worker that dies ends recv() with EOFError
        if ours.recv() != "ready":
            raise RuntimeError(f"the {name!r} worker did not start")
        workers[name] = (process, ours)
    speeds = {name: [] for name in targets}
    order = list(targets)
    for round_ in range(rounds):
        for name in order:
            workers[name][1].send("measure")
            speeds[name].append(workers[name][1].recv())
        measured = (f"{re.sub(r' [(][^)]*[)]', '', name)} {speeds[name][-1]:.0f}" for name in order)
        print(f"round {round_ + 1} (agent steps/s): " + "; ".join(measured), flush=True)
        order = order[1:] + order[:1]
    for process, connection in workers.values():
        connection.send("stop")
        process.join()
    return speeds


def main(checkout: str, rounds: int = ROUNDS) -> None:
    import minilib

    git_file(Path(checkout), "cleanrl/ppo_atari.py")  # refuse a checkout without the pinned commit before any work
    speeds = measure(checkout, rounds)
    cleanrl = np.array(speeds[CLEANRL])
    limit = np.max([speeds[name] for name in LIMITS], axis=0)  # each round's faster limit
    bound = 1 / (1 / limit + 1 / np.array(speeds[STEPPING]))  # the docstring's rollout bound, each round's
    results = {"speeds": speeds, "median_ratio_to_cleanrl": {}, "median_share_of_limit": {}, "median_share_of_bound": {}}
    for name, layout in PLAIN_PPO.items():
        ours = np.array(speeds[name])
        results["median_ratio_to_cleanrl"][layout] = float(np.median(ours / cleanrl))
        results["median_share_of_limit"][layout] = float(np.median(ours / limit))
        results["median_share_of_bound"][layout] = float(np.median(ours / bound))
    limit_ratio, bound_ratios = float(np.median(limit / cleanrl)), bound / cleanrl
    best = max(LAYOUTS, key=lambda layout: results["median_ratio_to_cleanrl"][layout])
    ratio, share = results["median_ratio_to_cleanrl"][best], results["median_share_of_limit"][best]
    rounds_ratios = np.array(speeds[f"minilib plain PPO, {best}"]) / cleanrl
    results["limit_over_cleanrl"] = limit_ratio
    bound_median, bound_interval = float(np.median(bound_ratios)), median_interval(bound_ratios)
    results["bound_over_cleanrl"] = {
        "median": bound_median,
        "interval": bound_interval,
        "lag1_autocorrelation": lag1_autocorrelation(bound_ratios),
    }
    results["fastest_plain_ppo"] = best
    results["fastest_over_cleanrl_interval"] = median_interval(rounds_ratios)
    results["hypothesis"] = (
        "refuted" if bound_interval[1] >= GOAL else "not refuted" if bound_interval[2] >= LEAST_COVERAGE else "undecided"
    )
    results["goal"] = goal_reading(
        ratio, share, limit_ratio, (bound_median, bound_interval), results["median_share_of_bound"][best]
    )
    for layout in LAYOUTS:
        print(
            f"minilib plain PPO, {layout}: {results['median_ratio_to_cleanrl'][layout]:.2f}x CleanRL (median of the "
            f"rounds' ratios), {results['median_share_of_limit'][layout]:.2f} of the compute-only limit, "
            f"{results['median_share_of_bound'][layout]:.2f} of the rollout bound"
        )
    print(
        f"compute-only limit (each round's faster layout): {limit_ratio:.2f}x CleanRL; the rollout bound "
        f"{bound_median:.2f}x (interval {bound_interval[0]:.2f}-{bound_interval[1]:.2f}, lag-1 autocorrelation of the "
        f"rounds {results['bound_over_cleanrl']['lag1_autocorrelation']:.2f}; hypothesis {results['hypothesis']})"
    )
    print(f"goal {results['goal']}")
    print(f"the fastest plain PPO, whose layout pays on this CPU: {best}")
    write_results(
        __file__,
        results,
        {
            "cleanrl_commit": CLEANRL_COMMIT,
            "sizes": "Breakout, sticky off, 8 envs x 128 steps, Nature CNN + 512, 4 epochs x 4 minibatches",
            "measurement": "one iteration (rollout and update) each, after one not timed; the stepping one rollout",
            "rounds": rounds,
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "openmp_waiting": minilib.OPENMP_WAITING,
        },
    )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(
            f"usage: python benchmarks/cleanrl_side_by_side.py CLEANRL_CHECKOUT [rounds] (commit {CLEANRL_COMMIT})"
        )
    main(sys.argv[1], *map(int, sys.argv[2:3]))
