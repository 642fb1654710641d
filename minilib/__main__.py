"""python -m minilib <experiment> [options]: run a named experiment headless into data/results/.

It resumes from its checkpoint when run again with the same arguments; a larger --steps extends a run.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from tqdm.auto import tqdm

from minilib import budget, rewards
from minilib.experiments.noisy_tv import NoisyTVConfig, NoisyTVRun
from minilib.experiments.results import ResultsFile


def noisy_tv(args: argparse.Namespace) -> ResultsFile:
    """PPO with one intrinsic reward in the noisy-TV maze; one CSV row per PPO update."""
    overrides = {"total_steps": args.steps} if args.steps else {}
    config = NoisyTVConfig.for_budget(args.budget, reward=args.reward, tv=args.tv, seed=args.seed, **overrides)
    run_name = f"{config.reward}-{'tv' if config.tv else 'notv'}-seed{config.seed}"
    results = ResultsFile("noisy_tv", run_name, args.results_dir, args.checkpoints_dir)
    agent = results.load_checkpoint()
    if agent is None:
        agent = NoisyTVRun(config)
    else:
        agent = _extend(agent, config, results)
    results.keep_rows(agent.trainer.updates_done)
    results.write_manifest(experiment="noisy_tv", run=run_name, seed=config.seed, budget=args.budget,
                           config=dataclasses.asdict(config), status="running")
    with tqdm(total=agent.trainer.config.n_updates, initial=agent.trainer.updates_done, desc=run_name, unit="update") as bar:
        while not agent.done:
            results.append(agent.run_update())
            results.save_checkpoint(agent)
            bar.update(1)
    results.write_manifest(status="complete", steps=agent.trainer.steps_done, updates=agent.trainer.updates_done,
                           wall_seconds=round(agent.wall_seconds, 1), visits=agent.visits().tolist())
    return results


def _extend(agent: NoisyTVRun, config: NoisyTVConfig, results: ResultsFile) -> NoisyTVRun:
    """Resume a checkpointed run; only its length may differ from the arguments given now."""
    saved = dataclasses.replace(agent.config, total_steps=config.total_steps)
    if saved != config:
        raise SystemExit(f"the checkpoint {results.checkpoint} was made with {agent.config}; delete it to start afresh "
                         f"with {config}, or pass the same arguments to resume it")
    agent.config = config
    agent.trainer.config = dataclasses.replace(agent.trainer.config, total_steps=config.total_steps)
    return agent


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
    return top


def main(argv: list[str] | None = None) -> ResultsFile:
    args = parser().parse_args(argv)
    args.budget = budget.validate(args.budget) if args.budget else budget.current()
    return args.run(args)


if __name__ == "__main__":
    main(sys.argv[1:])
