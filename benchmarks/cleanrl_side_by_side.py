"""minilib's PPO side by side with CleanRL's `ppo_atari.py` on the same CPU, at CleanRL's sizes, with the compute-only
limit of minilib's networks at those sizes.

CleanRL (Huang et al. 2022) is the field's reference for a readable single-file PPO. Its script is read at run time
from a CleanRL git checkout at a pinned commit (CLEANRL_COMMIT; `git clone https://github.com/vwxyzjn/cleanrl` and pass
its folder), never copied into this repository, and run as it is, in a process of its own, with three adaptations
that change no arithmetic: gymnasium 1.4's names for two wrappers it calls by their old names (GrayScaleObservation,
FrameStack), a `tyro` that returns the arguments given here instead of parsing a command line, and a SummaryWriter
that records the time of each iteration's "charts/SPS" instead of writing TensorBoard files (neither package is a
dependency of the project). Its speed is agent steps over iterations 2 and after (the first holds the start-up).

The sizes are CleanRL's defaults: Breakout without sticky actions, 8 envs x 128 steps, the Nature CNN and its 512-unit
layer, 4 epochs x 4 minibatches. minilib's plain PPO (`ppo.PPOTrainer` without a reward module: the extrinsic reward,
one value head) at the same sizes runs on its own ALE vector env, in each layout; the compute-only limit is the same
trainer on observations replayed at no cost (`_lib.replay`). How torch's OpenMP threads wait is the other default
measured: libgomp's own spin, as CleanRL and minilib run, or a short spin (`_lib.waiting.SHORT_SPIN`), meant to leave
the emulator's threads the cores after a forward pass (`omp_wait_policy.py`); plain PPO runs in the default layout both
ways and the limit too, each round's higher limit being the limit that round. They take turns, one measurement each
a round in a rotating order, so that a machine whose speed drifts slows them alike; each round gives a ratio, and
the median of the rounds is reported, with a distribution-free interval for it (`median_interval`: the k-th lowest
and k-th highest round, which hold the median of independent rounds with a binomial probability, the widest k whose
probability is at least 0.9: at five rounds the lowest and highest, 0.94; at nine the second of each end, 0.96). The
fastest plain PPO names the layout and the waiting that pay on this CPU.

The rollout bound. The same 8 envs stepped alone, with random actions and no forward pass, are measured in the same
rotation. PPO's rollout alternates the policy's pass (it needs the observation) and the step (it needs the action),
and an update needs the whole rollout, so on two cores the stepping adds to the compute: `rollout_overlap.py`
finds a double-buffered rollout, which would hide it, slower than the rollout in turn. The bound of each round is
then the compute-only limit and the stepping alone added up, 1 / (1 / limit + 1 / stepping) agent steps a second,
and the real run's gap to it the cost of the two taking turns.
Hypothesis: that bound is below twice CleanRL's speed, so that no plain PPO of minilib's networks and this emulator
reaches the goal on this CPU. Prediction: the interval of the median bound, over nine rounds, below 2x CleanRL's
speed (five rounds gave a median of 1.75x). Refuted if its upper end reaches 2x: the goal is then within reach of the
data, and the gap between plain PPO and the bound is what to close.

Run: .venv/bin/python benchmarks/cleanrl_side_by_side.py CLEANRL_CHECKOUT [rounds]
(writes benchmarks/results/cleanrl_side_by_side.json; about two and a half minutes a round on a 2-core laptop).
"""

import math
import multiprocessing
import os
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
from _lib.waiting import SHORT_SPIN, environment

CLEANRL_COMMIT = "fe8d8a03"  # "docs: fix PPO title, ..." (#549), 2025: ppo_atari.py on gymnasium, cleanrl_utils' wrappers
CLEANRL_ITERATIONS = 6  # 1,024 agent steps each; the first is not timed
MINILIB_UPDATES = 5  # after one warm-up update
GOAL = 2.0  # plain PPO at twice CleanRL's speed, or at 0.8 of the limit where the limit is below twice CleanRL's
CLEANRL = "CleanRL ppo_atari.py"
DEFAULT_SPIN, SHORT = "libgomp's default spin", f"GOMP_SPINCOUNT={SHORT_SPIN['GOMP_SPINCOUNT']}"
WAITING = {DEFAULT_SPIN: {}, SHORT: SHORT_SPIN}  # each worker's OpenMP waiting
PLAIN_PPO = {  # its label: channels-last or not, and the OpenMP waiting
    f"fp32 NCHW, {DEFAULT_SPIN}": (False, DEFAULT_SPIN),
    f"fp32 channels_last, {DEFAULT_SPIN}": (True, DEFAULT_SPIN),
    f"fp32 channels_last, {SHORT}": (True, SHORT),
}
LIMITS = {f"compute-only limit (minilib's networks, channels_last), {spin}": spin for spin in WAITING}
STEPPING = "ALE stepping alone (the 8 envs, ale-py's threads, random actions)"


def git_file(checkout: Path, path: str) -> str:
    """A file of CleanRL at CLEANRL_COMMIT, read from the checkout's history."""
    found = subprocess.run(["git", "-C", str(checkout), "show", f"{CLEANRL_COMMIT}:{path}"], capture_output=True, text=True)
    if found.returncode != 0:
        raise SystemExit(f"{checkout} holds no {path} at CleanRL's commit {CLEANRL_COMMIT}: {found.stderr.strip()}")
    return found.stdout


def cleanrl_worker(checkout: str, connection) -> None:
    """CleanRL's ppo_atari.py, run as `python ppo_atari.py` would run it, with the three adaptations of the docstring."""
    import ale_py
    import gymnasium as gym

    gym.register_envs(ale_py)
    gym.wrappers.GrayScaleObservation = gym.wrappers.GrayscaleObservation  # gymnasium 1.x's names
    gym.wrappers.FrameStack = gym.wrappers.FrameStackObservation
    utils = types.ModuleType("cleanrl_utils")
    utils.__path__ = []
    wrappers = types.ModuleType("cleanrl_utils.atari_wrappers")
    exec(compile(git_file(Path(checkout), "cleanrl_utils/atari_wrappers.py"), "atari_wrappers.py", "exec"), wrappers.__dict__)
    iteration_ends = []

    class SummaryWriter:
        def __init__(self, *args, **kwargs): ...

        def add_text(self, *args, **kwargs): ...

        def add_scalar(self, tag, value, step):
            if tag == "charts/SPS":
                iteration_ends.append((step, time.perf_counter()))

        def close(self): ...

    tensorboard = types.ModuleType("torch.utils.tensorboard")
    tensorboard.SummaryWriter = SummaryWriter
    tyro = types.ModuleType("tyro")
    tyro.cli = lambda args_class: args_class(total_timesteps=CLEANRL_ITERATIONS * 8 * 128, cuda=False)
    sys.modules.update({"cleanrl_utils": utils, "cleanrl_utils.atari_wrappers": wrappers, "tyro": tyro})
    sys.modules["torch.utils.tensorboard"] = tensorboard
    script = git_file(Path(checkout), "cleanrl/ppo_atari.py")
    connection.send("ready")
    while connection.recv() == "measure":
        iteration_ends.clear()
        exec(compile(script, "ppo_atari.py", "exec"), {"__name__": "__main__", "__file__": "ppo_atari.py"})
        (first_step, first_time), (last_step, last_time) = iteration_ends[0], iteration_ends[-1]
        connection.send((last_step - first_step) / (last_time - first_time))


def minilib_config():
    from minilib import nets, ppo

    return ppo.PPOConfig(
        n_envs=8,
        n_steps=128,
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

    envs = AtariVector("Breakout", 8, sticky=False)
    return ppo.PPOTrainer(
        ReplayedObservations(envs) if replayed else envs, replace(minilib_config(), channels_last=channels_last)
    )


def minilib_worker(channels_last: bool, replayed: bool, connection) -> None:
    """`minilib_trainer`'s agent steps a second, each measurement over MINILIB_UPDATES updates."""
    trainer = minilib_trainer(channels_last, replayed)
    trainer.run_update()  # warm-up
    connection.send("ready")
    while connection.recv() == "measure":
        start = time.perf_counter()
        for _ in range(MINILIB_UPDATES):
            trainer.run_update()
        connection.send(MINILIB_UPDATES * trainer.config.batch_size / (time.perf_counter() - start))


def stepping_worker(connection) -> None:
    """The 8 envs of `minilib_trainer` stepped alone, MINILIB_UPDATES rollouts' worth of agent steps a measurement."""
    from minilib.envs.atari import AtariVector

    config = minilib_config()
    envs = AtariVector("Breakout", config.n_envs, sticky=False)
    envs.reset(seed=0)
    actions = np.random.default_rng(0)

    def rollout():
        for _ in range(config.n_steps):
            envs.step(actions.integers(envs.single_action_space.n, size=config.n_envs))

    rollout()  # warm-up
    connection.send("ready")
    while connection.recv() == "measure":
        start = time.perf_counter()
        for _ in range(MINILIB_UPDATES):
            rollout()
        connection.send(MINILIB_UPDATES * config.batch_size / (time.perf_counter() - start))


def median_interval(values: np.ndarray, least_coverage: float = 0.9) -> tuple[float, float, float]:
    """The k-th lowest and k-th highest of `values`, independent draws, with the probability that they hold the draws'
    median, 1 - 2 P(Binomial(n, 1/2) < k), for the largest k whose probability is at least `least_coverage`."""
    ordered, n = np.sort(values), len(values)
    coverage = [1 - 2 * sum(math.comb(n, i) for i in range(k)) / 2**n for k in range(1, (n + 1) // 2 + 1)]
    k = max((k for k, held in enumerate(coverage, start=1) if held >= least_coverage), default=1)
    return float(ordered[k - 1]), float(ordered[n - k]), coverage[k - 1]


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


def main(checkout: str, rounds: int = 3) -> None:
    git_file(Path(checkout), "cleanrl/ppo_atari.py")  # refuse a checkout without the pinned commit before any work
    spawn = multiprocessing.get_context("spawn")
    targets = {CLEANRL: (cleanrl_worker, (checkout,), WAITING[DEFAULT_SPIN])}
    for label, (last, spin) in PLAIN_PPO.items():
        targets[f"minilib plain PPO, {label}"] = (minilib_worker, (last, False), WAITING[spin])
    targets |= {name: (minilib_worker, (True, True), WAITING[spin]) for name, spin in LIMITS.items()}
    targets[STEPPING] = (stepping_worker, (), WAITING[DEFAULT_SPIN])  # no OpenMP work: its waiting is moot
    workers = {}
    caller = dict(os.environ)
    for name, (target, args, waiting) in targets.items():  # built one at a time, so that no build competes for the cores
        ours, theirs = spawn.Pipe()
        process = spawn.Process(target=target, args=(*args, theirs), daemon=True)
        os.environ.clear()
        os.environ.update(environment(waiting))  # what the spawned interpreter, and its libgomp, start with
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
            print(f"round {round_ + 1}: {name:84s} {speeds[name][-1]:6.0f} agent steps/s", flush=True)
        order = order[1:] + order[:1]
    for process, connection in workers.values():
        connection.send("stop")
        process.join()
    os.environ.clear()
    os.environ.update(caller)
    cleanrl = np.array(speeds[CLEANRL])
    limit = np.max([speeds[name] for name in LIMITS], axis=0)  # each round's higher limit
    bound = 1 / (1 / limit + 1 / np.array(speeds[STEPPING]))  # the docstring's rollout bound, each round's
    results = {"speeds": speeds, "median_ratio_to_cleanrl": {}, "median_share_of_limit": {}, "median_share_of_bound": {}}
    for label in PLAIN_PPO:
        ours = np.array(speeds[f"minilib plain PPO, {label}"])
        results["median_ratio_to_cleanrl"][label] = float(np.median(ours / cleanrl))
        results["median_share_of_limit"][label] = float(np.median(ours / limit))
        results["median_share_of_bound"][label] = float(np.median(ours / bound))
    limit_ratio, bound_ratios = float(np.median(limit / cleanrl)), bound / cleanrl
    best = max(PLAIN_PPO, key=lambda label: results["median_ratio_to_cleanrl"][label])
    ratio, share = results["median_ratio_to_cleanrl"][best], results["median_share_of_limit"][best]
    rounds_ratios = np.array(speeds[f"minilib plain PPO, {best}"]) / cleanrl
    results["limit_over_cleanrl"] = limit_ratio
    bound_median, bound_interval = float(np.median(bound_ratios)), median_interval(bound_ratios)
    results["bound_over_cleanrl"] = {"median": bound_median, "interval": bound_interval}
    results["fastest_plain_ppo"] = best
    results["fastest_over_cleanrl_interval"] = median_interval(rounds_ratios)
    results["hypothesis"] = "refuted" if bound_interval[1] >= GOAL else "not refuted"
    results["goal"] = goal_reading(
        ratio, share, limit_ratio, (bound_median, bound_interval), results["median_share_of_bound"][best]
    )
    for label in PLAIN_PPO:
        print(
            f"minilib plain PPO, {label}: {results['median_ratio_to_cleanrl'][label]:.2f}x CleanRL (median of the rounds' "
            f"ratios), {results['median_share_of_limit'][label]:.2f} of the compute-only limit, "
            f"{results['median_share_of_bound'][label]:.2f} of the rollout bound"
        )
    print(
        f"compute-only limit (each round's higher): {limit_ratio:.2f}x CleanRL; "
        f"the rollout bound {bound_median:.2f}x (interval {bound_interval[0]:.2f}-{bound_interval[1]:.2f}; "
        f"hypothesis {results['hypothesis']})"
    )
    print(f"goal {results['goal']}")
    print(f"the fastest plain PPO, whose layout and waiting pay on this CPU: {best}")
    write_results(
        __file__,
        results,
        {
            "cleanrl_commit": CLEANRL_COMMIT,
            "sizes": "Breakout, sticky off, 8 envs x 128 steps, Nature CNN + 512, 4 epochs x 4 minibatches",
            "cleanrl_iterations": CLEANRL_ITERATIONS,
            "minilib_updates": MINILIB_UPDATES,
            "rounds": rounds,
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "openmp_waiting": {name: waiting for name, (_, _, waiting) in targets.items()},
        },
    )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(
            f"usage: python benchmarks/cleanrl_side_by_side.py CLEANRL_CHECKOUT [rounds] (commit {CLEANRL_COMMIT})"
        )
    main(sys.argv[1], *map(int, sys.argv[2:3]))
