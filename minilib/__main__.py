"""python -m minilib <experiment> [options]: run a named experiment headless into data/results/<experiment>/<budget>/.

Run again with the same arguments it resumes from its checkpoint; a larger --steps (or --frames, --samples)
extends a run. A finished run is never run again, and rows are never deleted or overwritten, except with
--restart. Bad arguments and runs that cannot go on as asked end with one line and exit status 2; Ctrl-C
stops at a row boundary (exit status 130), to be resumed with the same command.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Callable

import torch
from tqdm.auto import tqdm

from minilib import budget, rewards
from minilib.envs.atari import FRAME_SKIP
from minilib.envs.minatar import GAMES as MINATAR_GAMES
from minilib.experiments.atari import AtariConfig, AtariRun
from minilib.experiments.minatar import MinAtarConfig, MinAtarRun
from minilib.experiments.noisy_tv import NoisyTVConfig, NoisyTVRun
from minilib.experiments.results import ResultsFile, RunRefused, same_settings
from minilib.experiments.runs import ResumableRun
from minilib.experiments.sweep import GRIDS, run_sweep
from minilib.experiments.tabletop import METHODS, POLICY_STEPS, TABLES, TabletopConfig, TabletopRun


class Stopped(Exception):
    """Ctrl-C: the run stopped at a row boundary, its checkpoint holding every row written."""


def run_resumable(experiment: str, run_name: str, config, build: Callable[[object], ResumableRun], args: argparse.Namespace) -> ResultsFile:
    """Start `build(config)`, or resume its checkpoint, and append its rows to the CSV until done,
    checkpointing after each (one per PPO update, or per logged block of tabletop samples), holding the
    run's lock throughout."""
    results = ResultsFile(experiment, run_name, args.budget, args.results_dir, args.checkpoints_dir)
    with results.lock():
        if args.restart:
            results.restart()
        run = results.load_checkpoint()
        if run is None:
            if results.rows():
                return _finished_without_checkpoint(results, config)
            results.restart()  # at most a manifest, of a run stopped before its first row: nothing to lose
            run = build(config)
        else:
            _go_on_as_asked(results, run, config)
        results.agree_with(run.rows[:run.rows_done])
        if run.done and results.status() == "complete":  # finished already at this length: nothing to run or record
            return results
        results.write_manifest(start_row=run.rows_done, resumed=run.RESUMED, experiment=experiment, run=run_name, seed=config.seed,
                               budget=args.budget, config=dataclasses.asdict(config), status="running")
        _make_rows(results, run)
        results.write_manifest(status="complete", rows=run.rows_done, **run.length(), wall_seconds=round(run.wall_seconds, 1),
                               **run.summary())
    return results


def _finished_without_checkpoint(results: ResultsFile, config) -> ResultsFile:
    """A run with rows but no checkpoint (a fresh clone: checkpoints are not committed): done if it is complete
    with these arguments, else refused, since going on would mean deleting its rows."""
    manifest = results.read_manifest()
    if manifest.get("status") == "complete" and same_settings(manifest.get("config", {}), config):
        print(f"python -m minilib: {results.csv} is complete ({len(results.rows())} rows); nothing to do", file=sys.stderr)
        return results
    state = "complete with other settings" if manifest.get("status") == "complete" else "unfinished"
    raise RunRefused(f"{results.csv} holds {len(results.rows())} rows of a run {state}, and there is no checkpoint "
                     f"{results.checkpoint} to go on from; pass --restart to delete them and run it again from its start")


def _go_on_as_asked(results: ResultsFile, run: ResumableRun, config) -> None:
    """Extend the checkpoint's run to the asked length, refusing other settings or a length its rows exceed."""
    length = getattr(config, run.LENGTH)
    if dataclasses.replace(run.config, **{run.LENGTH: length}) != config:
        raise RunRefused(f"the checkpoint {results.checkpoint} was made with other settings ({run.config}); pass the same "
                         "arguments to resume it, or --restart to run it again with these")
    made = getattr(run.config, run.LENGTH)
    run.extend(length)
    if run.rows_done > run.rows_total:
        raise RunRefused(f"{results.csv} holds {run.rows_done} rows already (of a run of {run.LENGTH} {made}), more than "
                         f"{run.LENGTH} {length} makes; ask for at least as many, or pass --restart")


@contextlib.contextmanager
def _interrupts_deferred():
    """Hold Ctrl-C back while a row and its checkpoint are written, then stop."""
    # nothing to hold back where Ctrl-C is ignored (a background job) or cannot be caught (not the main thread)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN or threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda *_: received.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            raise KeyboardInterrupt


def _make_rows(results: ResultsFile, run: ResumableRun) -> None:
    with tqdm(total=run.rows_total, initial=run.rows_done, desc=results.csv.stem, unit="row") as bar:
        try:
            while not run.done:
                row = run.next_row()
                with _interrupts_deferred():
                    results.append(row)
                    results.save_checkpoint(run)
                bar.update(1)
        except KeyboardInterrupt:
            raise Stopped(f"stopped after row {len(results.rows())} of {run.rows_total} of {results.csv}; "
                          "resume with the same command") from None


def noisy_tv(args: argparse.Namespace) -> ResultsFile:
    """PPO with one intrinsic reward in the noisy-TV maze; one CSV row per PPO update."""
    overrides = {"total_steps": args.steps} if args.steps is not None else {}
    config = _valid(NoisyTVConfig.for_budget, args.budget, reward=args.reward, tv=args.tv, seed=args.seed, **overrides)
    run_name = f"{config.reward}-{'tv' if config.tv else 'notv'}-seed{config.seed}"
    return run_resumable("noisy_tv", run_name, config, NoisyTVRun, args)


def atari(args: argparse.Namespace) -> ResultsFile:
    """PPO with one intrinsic reward alone on an Atari game; the score is logged, never rewarded."""
    overrides = {"total_steps": args.frames // FRAME_SKIP} if args.frames is not None else {}
    config = _valid(AtariConfig.for_budget, args.budget, game=args.game, reward=args.reward, sticky=args.sticky, seed=args.seed,
                    differentiable_coef=args.differentiable_coef, **overrides)
    return run_resumable("atari", config.run_name, config, AtariRun, args)


def minatar(args: argparse.Namespace) -> ResultsFile:
    """PPO with one intrinsic reward alone on a MinAtar game; the score is logged, never rewarded."""
    overrides = {"total_steps": args.steps} if args.steps is not None else {}
    config = _valid(MinAtarConfig.for_budget, args.budget, game=args.game, reward=args.reward, sticky=args.sticky, seed=args.seed,
                    differentiable_coef=args.differentiable_coef, **overrides)
    return run_resumable("minatar", config.run_name, config, MinAtarRun, args)


def tabletop(args: argparse.Namespace) -> ResultsFile:
    """One exploring method on a tabletop; one CSV row per logged block of samples, the held-out test at the end."""
    overrides = {name: getattr(args, name) for name in ("samples", "size", "rotations", "policy_steps")
                 if getattr(args, name) is not None}
    config = _valid(TabletopConfig.for_budget, args.budget, table=args.table, method=args.method, seed=args.seed, **overrides)
    sized = TabletopConfig.for_budget(args.budget)
    resized = f"-{config.size}px-r{config.rotations}" if (config.size, config.rotations) != (sized.size, sized.rotations) else ""
    run_name = f"{config.table}-{config.method}{resized}-{config.policy_steps}steps-seed{config.seed}"
    return run_resumable("tabletop", run_name, config, TabletopRun, args)


def sweep(args: argparse.Namespace) -> dict[str, tuple[int, str]]:
    """A named grid of runs as Ray tasks, here or on a cluster; a rerun skips complete runs and resumes the rest."""
    extra = args.extra[1:] if args.extra[:1] == ["--"] else args.extra
    if {"-h", "--help"} & set(extra):
        raise RunRefused(f"--help after the grid's name would reach every run; ask python -m minilib {GRIDS[args.grid][0][0]} --help")
    options = ["--budget", args.budget] + [f"--{name.replace('_', '-')}={getattr(args, name)}"
                                           for name in ("results_dir", "checkpoints_dir") if getattr(args, name)]
    runs = [[*argv, *extra] for argv in GRIDS[args.grid]]
    outcomes = run_sweep(runs, options + (["--restart"] if args.restart else []), args.address, args.gpus_per_run)
    failed = [command for command, (status, _) in outcomes.items() if status != 0]
    print(f"python -m minilib sweep {args.grid}: {len(runs) - len(failed)} of {len(runs)} runs complete"
          + (f"; failed: {'; '.join(failed)}" if failed else ""), file=sys.stderr)
    if failed:
        raise RunRefused(f"{len(failed)} of {len(runs)} runs of the sweep failed (each named above); run the sweep again to resume them")
    return outcomes


def _valid(make_config, *args, **kwargs):
    """The config, or a one-line refusal naming the valid choices (an unknown game, a run shorter than a rollout)."""
    try:
        return make_config(*args, **kwargs)
    except ValueError as error:
        raise RunRefused(str(error)) from None


class _Parser(argparse.ArgumentParser):
    """argparse, with every error one line (exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message}\n")


def _at_least(low: int):
    def whole_number(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low:
            raise argparse.ArgumentTypeError(f"must be a whole number of at least {low}, got {text!r}")
        return value
    return whole_number


def _coefficient(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number of at least 0, got {text!r}")
    return value


SEED, LENGTH = _at_least(0), _at_least(1)
DIFFERENTIABLE_COEF = dict(type=_coefficient, default=0.0, help="weight of the differentiable disagreement term added to "
                           "PPO's loss (at 1 its gradient on the policy has the surrogate's norm; default 0: PPO alone)")


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog="python -m minilib", description=__doc__)
    top.add_argument("--budget", choices=budget.BUDGETS, default=None, help="run sizes (default: $MINILIB_BUDGET or course)")
    top.add_argument("--results-dir", type=Path, default=None, help="where the CSV and JSON go (default data/results)")
    top.add_argument("--checkpoints-dir", type=Path, default=None, help="where checkpoints go (default data/checkpoints)")
    top.add_argument("--restart", action="store_true", help="delete the run's rows, manifest and checkpoint and run it again from its start")
    experiments = top.add_subparsers(dest="experiment", required=True, metavar="experiment")

    maze = experiments.add_parser("noisy_tv", help=noisy_tv.__doc__)
    maze.add_argument("--reward", choices=sorted(rewards.REWARDS), required=True)
    maze.add_argument("--tv", action=argparse.BooleanOptionalAction, default=True, help="with the TV (--no-tv: without)")
    maze.add_argument("--seed", type=SEED, default=0)
    maze.add_argument("--steps", type=LENGTH, default=None, help="agent steps in all (default: the budget's)")
    maze.set_defaults(run=noisy_tv)

    game = experiments.add_parser("atari", help=atari.__doc__)
    game.add_argument("--game", required=True, help="an Atari game that ships with ale-py, e.g. Breakout, Pong")
    game.add_argument("--reward", choices=sorted(rewards.REWARDS), required=True)
    game.add_argument("--sticky", action=argparse.BooleanOptionalAction, default=True, help="sticky actions (--no-sticky: off)")
    game.add_argument("--seed", type=SEED, default=0)
    game.add_argument("--frames", type=LENGTH, default=None, help="raw frames in all, 4 per agent step (default: the budget's)")
    game.add_argument("--differentiable-coef", **DIFFERENTIABLE_COEF)
    game.set_defaults(run=atari)

    mini = experiments.add_parser("minatar", help=minatar.__doc__)
    mini.add_argument("--game", required=True, help=f"a MinAtar game: {', '.join(MINATAR_GAMES.values())}")
    mini.add_argument("--reward", choices=sorted(rewards.REWARDS), required=True)
    mini.add_argument("--sticky", action=argparse.BooleanOptionalAction, default=True, help="sticky actions, 0.25 a step (--no-sticky: off)")
    mini.add_argument("--seed", type=SEED, default=0)
    mini.add_argument("--steps", type=LENGTH, default=None, help="agent steps in all (default: the budget's)")
    mini.add_argument("--differentiable-coef", **DIFFERENTIABLE_COEF)
    mini.set_defaults(run=minatar)

    table = experiments.add_parser("tabletop", help=tabletop.__doc__)
    table.add_argument("--table", choices=sorted(TABLES), required=True, help="2d (pymunk) or 3d (MuJoCo)")
    table.add_argument("--method", choices=METHODS, required=True)
    table.add_argument("--seed", type=SEED, default=0)
    table.add_argument("--samples", type=LENGTH, default=None, help="actions on the table in all (default: the budget's)")
    table.add_argument("--size", type=LENGTH, default=None, help="pixels a side of the image and the action grid (default: the budget's)")
    table.add_argument("--rotations", type=LENGTH, default=None, help="orientations of each primitive (default: the budget's)")
    table.add_argument("--policy-steps", type=LENGTH, default=None,
                       help="the policy's steps after each round of samples (default: the method's tuned ones, "
                            + ", ".join(f"{m} {n}" for m, n in POLICY_STEPS.items() if m != "random") + ")")
    table.set_defaults(run=tabletop)

    grid = experiments.add_parser("sweep", help=sweep.__doc__)
    grid.add_argument("grid", choices=sorted(GRIDS), help="the grid of runs (see minilib/experiments/sweep.py)")
    grid.add_argument("--address", default=None, help="a Ray cluster's address (e.g. auto, or <head>:6379); default: a local Ray on this machine's cores")
    grid.add_argument("--gpus-per-run", type=_coefficient, default=0, help="GPUs each run asks of the cluster (default 0)")
    grid.add_argument("extra", nargs=argparse.REMAINDER, help="after --: options added to every run, e.g. -- --frames 4000000")
    grid.set_defaults(run=sweep)
    return top


def main(argv: list[str] | None = None) -> ResultsFile | dict[str, tuple[int, str]]:
    """Run one experiment (its ResultsFile) or a sweep (each run's exit status and last line)."""
    top = parser()
    args = top.parse_args(argv)
    try:
        args.budget = budget.validate(args.budget) if args.budget else budget.current()
    except ValueError as error:
        top.error(str(error))
    if args.budget == "paper" and not torch.cuda.is_available():
        print("python -m minilib: the paper budget on a machine without a GPU: expect a run to take days", file=sys.stderr)
    try:
        return args.run(args)
    except RunRefused as error:
        top.exit(2, f"{top.prog}: {error}\n")
    except Stopped as stop:
        top.exit(130, f"{top.prog}: {stop}\n")


if __name__ == "__main__":
    main(sys.argv[1:])
