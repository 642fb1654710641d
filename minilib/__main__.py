"""python -m minilib <experiment> [options]: run a named experiment headless into data/results/.

It resumes from its checkpoint when run again with the same arguments; a larger --steps (or --frames,
--samples) extends a run.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Callable

from tqdm.auto import tqdm

from minilib import budget, rewards
from minilib.envs.atari import FRAME_SKIP
from minilib.experiments.atari import AtariConfig, AtariRun
from minilib.experiments.noisy_tv import NoisyTVConfig, NoisyTVRun
from minilib.experiments.results import ResultsFile
from minilib.experiments.runs import ResumableRun
from minilib.experiments.tabletop import METHODS, POLICY_STEPS, TABLES, TabletopConfig, TabletopRun


def run_resumable(experiment: str, run_name: str, config, build: Callable[[object], ResumableRun], args: argparse.Namespace) -> ResultsFile:
    """Start `build(config)`, or resume its checkpoint, and append its rows to the CSV until done,
    checkpointing after each (one per PPO update, or per logged block of tabletop samples)."""
    results = ResultsFile(experiment, run_name, args.results_dir, args.checkpoints_dir)
    run = results.load_checkpoint()
    if run is None:
        run = build(config)
    else:
        length = getattr(config, run.LENGTH)
        if dataclasses.replace(run.config, **{run.LENGTH: length}) != config:
            raise SystemExit(f"the checkpoint {results.checkpoint} was made with {run.config}; delete it to start afresh "
                             f"with {config}, or pass the same arguments to resume it")
        run.extend(length)
    results.keep_rows(run.rows_done)
    if run.done and results.status() == "complete":  # finished already at this length: nothing to run or record
        return results
    results.write_manifest(start_row=run.rows_done, experiment=experiment, run=run_name, seed=config.seed, budget=args.budget,
                           config=dataclasses.asdict(config), status="running")
    with tqdm(total=run.rows_total, initial=run.rows_done, desc=run_name, unit="row") as bar:
        while not run.done:
            results.append(run.next_row())
            results.save_checkpoint(run)
            bar.update(1)
    results.write_manifest(status="complete", **run.length(), wall_seconds=round(run.wall_seconds, 1), **run.summary())
    return results


def noisy_tv(args: argparse.Namespace) -> ResultsFile:
    """PPO with one intrinsic reward in the noisy-TV maze; one CSV row per PPO update."""
    overrides = {"total_steps": args.steps} if args.steps else {}
    config = _valid(NoisyTVConfig.for_budget, args.budget, reward=args.reward, tv=args.tv, seed=args.seed, **overrides)
    run_name = f"{config.reward}-{'tv' if config.tv else 'notv'}-seed{config.seed}"
    return run_resumable("noisy_tv", run_name, config, NoisyTVRun, args)


def atari(args: argparse.Namespace) -> ResultsFile:
    """PPO with one intrinsic reward alone on an Atari game; the score is logged, never rewarded."""
    overrides = {"total_steps": args.frames // FRAME_SKIP} if args.frames else {}
    config = _valid(AtariConfig.for_budget, args.budget, game=args.game, reward=args.reward, sticky=args.sticky, seed=args.seed,
                    differentiable_coef=args.differentiable_coef, **overrides)
    differentiable = f"-differentiable{config.differentiable_coef:g}" if config.differentiable_coef else ""
    run_name = f"{config.game.lower()}-{config.reward}{differentiable}-{'sticky' if config.sticky else 'nosticky'}-seed{config.seed}"
    return run_resumable("atari", run_name, config, AtariRun, args)


def tabletop(args: argparse.Namespace) -> ResultsFile:
    """One exploring method on a tabletop; one CSV row per logged block of samples, the held-out test at the end."""
    overrides = {name: getattr(args, name) for name in ("samples", "size", "rotations", "policy_steps")
                 if getattr(args, name) is not None}
    config = _valid(TabletopConfig.for_budget, args.budget, table=args.table, method=args.method, seed=args.seed, **overrides)
    sized = TabletopConfig.for_budget(args.budget)
    resized = f"-{config.size}px-r{config.rotations}" if (config.size, config.rotations) != (sized.size, sized.rotations) else ""
    run_name = f"{config.table}-{config.method}{resized}-{config.policy_steps}steps-seed{config.seed}"
    return run_resumable("tabletop", run_name, config, TabletopRun, args)


def _valid(make_config, *args, **kwargs):
    """The config, or a one-line error naming the valid choices (an unknown game, a run shorter than a rollout)."""
    try:
        return make_config(*args, **kwargs)
    except ValueError as error:
        raise SystemExit(f"python -m minilib: {error}") from error


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="python -m minilib", description=__doc__)
    top.add_argument("--budget", choices=budget.BUDGETS, default=None, help="run sizes (default: $MINILIB_BUDGET or course)")
    top.add_argument("--results-dir", type=Path, default=None, help="where the CSV and JSON go (default data/results)")
    top.add_argument("--checkpoints-dir", type=Path, default=None, help="where checkpoints go (default data/checkpoints)")
    experiments = top.add_subparsers(dest="experiment", required=True, metavar="experiment")

    maze = experiments.add_parser("noisy_tv", help=noisy_tv.__doc__)
    maze.add_argument("--reward", choices=sorted(rewards.REWARDS), required=True)
    maze.add_argument("--tv", action=argparse.BooleanOptionalAction, default=True, help="with the TV (--no-tv: without)")
    maze.add_argument("--seed", type=int, default=0)
    maze.add_argument("--steps", type=int, default=None, help="agent steps in all (default: the budget's)")
    maze.set_defaults(run=noisy_tv)

    game = experiments.add_parser("atari", help=atari.__doc__)
    game.add_argument("--game", required=True, help="an Atari game that ships with ale-py, e.g. Breakout, Pong")
    game.add_argument("--reward", choices=sorted(rewards.REWARDS), required=True)
    game.add_argument("--sticky", action=argparse.BooleanOptionalAction, default=True, help="sticky actions (--no-sticky: off)")
    game.add_argument("--seed", type=int, default=0)
    game.add_argument("--frames", type=int, default=None, help="raw frames in all, 4 per agent step (default: the budget's)")
    game.add_argument("--differentiable-coef", type=float, default=0.0,
                      help="weight of the differentiable disagreement term added to PPO's loss (default 0: PPO alone)")
    game.set_defaults(run=atari)

    table = experiments.add_parser("tabletop", help=tabletop.__doc__)
    table.add_argument("--table", choices=sorted(TABLES), required=True, help="2d (pymunk) or 3d (MuJoCo)")
    table.add_argument("--method", choices=METHODS, required=True)
    table.add_argument("--seed", type=int, default=0)
    table.add_argument("--samples", type=int, default=None, help="actions on the table in all (default: the budget's)")
    table.add_argument("--size", type=int, default=None, help="pixels a side of the image and the action grid (default: the budget's)")
    table.add_argument("--rotations", type=int, default=None, help="orientations of each primitive (default: the budget's)")
    table.add_argument("--policy-steps", type=int, default=None,
                       help="the policy's steps after each round of samples (default: the method's tuned ones, "
                            + ", ".join(f"{m} {n}" for m, n in POLICY_STEPS.items() if m != "random") + ")")
    table.set_defaults(run=tabletop)
    return top


def main(argv: list[str] | None = None) -> ResultsFile:
    args = parser().parse_args(argv)
    args.budget = budget.validate(args.budget) if args.budget else budget.current()
    return args.run(args)


if __name__ == "__main__":
    main(sys.argv[1:])
