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
import signal
import sys
import threading
from functools import partial
from typing import Callable

import torch
from tqdm.auto import tqdm

from minilib import budget
from minilib.experiments import catalog, sweep
from minilib.experiments.command import Experiment, folder
from minilib.experiments.files import RunRefused
from minilib.experiments.runs import ResumableRun
from minilib.experiments.settings import settings_differences
from minilib.experiments.store import ResultsFile


class Stopped(Exception):
    """Ctrl-C: the run stopped at a row boundary, its checkpoint holding every row written."""


def run_resumable(
    experiment: str, run_name: str, config, build: Callable[[object], ResumableRun], args: argparse.Namespace
) -> ResultsFile:
    """Start `build(config)`, or resume its checkpoint, and append its rows to the CSV until done,
    checkpointing after each (one per PPO update, or per logged block of tabletop samples) and once before the
    first, holding the run's lock throughout; a torn last row of an unfinished run is cut and made again."""
    results = ResultsFile(experiment, run_name, args.budget, args.results_dir, args.checkpoints_dir)
    if not args.restart and results.status() == "complete" and not results.checkpoint.exists():
        # a finished run with no checkpoint (a fresh clone, read-only media): it is only read, so neither lock
        # nor folder need be writable; a damaged or lost CSV is refused, other settings kept
        return _finished_without_checkpoint(results, config)
    with results.lock():
        if args.restart:
            results.restart()
        if results.status() != "complete":
            results.rows_file.cut_torn_row()
        run = results.checkpoint_file.load(run_modules=(type(config).__module__,))  # the experiment's own module too
        if run is None:
            if results.rows():
                return _finished_without_checkpoint(results, config)
            results.restart()  # at most a manifest, of a run stopped before its first row: nothing to lose
            run = build(config)
            results.checkpoint_file.save(run)  # row 0's: a run killed before its first row's checkpoint resumes from it
        else:
            if not isinstance(run, ResumableRun) or type(run.config) is not type(config):
                held = f"{type(run).__name__}, another experiment's run" if isinstance(run, ResumableRun) else "no run"
                raise RunRefused(
                    f"{results.checkpoint} holds {held}, not a checkpoint of {results.csv.stem}: restore the run's own, "
                    "or delete it and run again (its rows stay; a run without its checkpoint is not extended)"
                )
            results.agree_with_settings(run.config, run.LENGTH)
            _go_on_as_asked(results, run, config)
        results.agree_with(run.rows[: run.rows_done])
        if run.done and results.status() == "complete":  # finished already at this length: nothing to run or record
            return results
        results.manifest_file.write(
            start_row=run.rows_done,
            resumed=run.RESUMED,
            arithmetic=run.arithmetic(),
            experiment=experiment,
            run=run_name,
            seed=config.seed,
            budget=args.budget,
            config=dataclasses.asdict(config),
            status="running",
        )
        _make_rows(results, run)
        results.manifest_file.write(
            status="complete",
            rows=run.rows_done,
            csv_sha256=results.rows_file.checksum(),
            **run.length(),
            wall_seconds=round(run.wall_seconds, 1),
            **run.summary(),
        )
    return results


def _finished_without_checkpoint(results: ResultsFile, config) -> ResultsFile:
    """A run with rows but no checkpoint (a fresh clone: checkpoints are not committed): done if it is complete
    with these arguments, else refused, since going on would mean deleting its rows."""
    manifest = results.manifest_file.read()
    if manifest.get("status") == "complete":
        results.verify_complete()  # a damaged file is named as such, whatever the settings asked
    if manifest.get("status") == "complete":
        differences = settings_differences(manifest.get("config", {}), config)
        if not differences:
            print(f"python -m minilib: {results.csv} is complete ({len(results.rows())} rows); nothing to do", file=sys.stderr)
            return results
        # a finished result, perhaps a committed one made under older defaults that no flag sets: say what differs
        # and what made it, and offer what keeps it, never the flag that deletes it
        made_by = f"`{manifest['command']}`" if "command" in manifest else "another command"
        raise RunRefused(
            f"{results.csv} holds a complete run made with other settings ({'; '.join(differences)}), by {made_by} at "
            f"commit {manifest.get('git_commit', 'unknown')}, and there is no checkpoint {results.checkpoint} to go on "
            f"from; it is kept: {_KEEPING}"
        )
    raise RunRefused(
        f"{results.csv} holds {len(results.rows())} rows of a run unfinished, and there is no checkpoint "
        f"{results.checkpoint} to go on from; pass --restart to delete them and run it again from its start"
    )


# what a refusal of other settings offers for a complete run: ways that keep it (--restart would delete it)
_KEEPING = "ask for the settings it was made with, or give another --results-dir for a run with these"


def _go_on_as_asked(results: ResultsFile, run: ResumableRun, config) -> None:
    """Extend the checkpoint's run to the asked length, refusing other settings or a length its rows exceed."""
    length = getattr(config, run.LENGTH)
    # --restart is offered only for an unfinished run: for a complete one it would delete a finished result
    complete = results.status() == "complete"
    if dataclasses.replace(run.config, **{run.LENGTH: length}) != config:
        raise RunRefused(
            f"the checkpoint {results.checkpoint} was made with other settings ({run.config}); "
            + (
                f"its run is complete and kept: {_KEEPING}"
                if complete
                else "pass the same arguments to resume it, or --restart to run it again with these"
            )
        )
    made = getattr(run.config, run.LENGTH)
    run.extend(length)
    if run.rows_done > run.rows_total:
        raise RunRefused(
            f"{results.csv} holds {run.rows_done} rows already (of a run of {run.LENGTH} {made}), more than "
            f"{run.LENGTH} {length} makes; ask for at least as many"
            + (
                ", or give another --results-dir for a shorter run (it is complete and kept)"
                if complete
                else ", or pass --restart"
            )
        )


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
        if received:  # the held Ctrl-C, as the handler before would have taken it
            if callable(previous):
                previous(signal.SIGINT, None)
            raise KeyboardInterrupt


def _make_rows(results: ResultsFile, run: ResumableRun) -> None:
    with tqdm(total=run.rows_total, initial=run.rows_done, desc=results.csv.stem, unit="row") as bar:
        try:
            while not run.done:
                row = run.next_row()
                with _interrupts_deferred():
                    results.append(row)
                    results.checkpoint_file.save(run)
                bar.update(1)
        except KeyboardInterrupt:
            raise Stopped(
                f"stopped after row {len(results.rows())} of {run.rows_total} of {results.csv}; resume with the same command"
            ) from None
        except FloatingPointError as error:  # a NaN or inf in training: resumed, the same settings diverge again
            raise RunRefused(
                f"training diverged in row {len(results.rows()) + 1} of {run.rows_total} of {results.csv}: {error}; "
                "lower the learning rate or coefficient that drove it (another run: its flags name it)"
            ) from None


def run_experiment(experiment: Experiment, args: argparse.Namespace) -> ResultsFile:
    """One run of `experiment`, its config built from the command line's flags."""
    try:
        config = experiment.config.from_flags(args, args.budget)
    except ValueError as error:  # an unknown game, a run shorter than a rollout: one line naming the valid choices
        raise RunRefused(str(error)) from None
    return run_resumable(experiment.name, config.run_name, config, experiment.run, args)


class _Parser(argparse.ArgumentParser):
    """argparse, with every error one line (exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message}\n")


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog="python -m minilib", description=__doc__)
    top.add_argument("--budget", choices=budget.BUDGETS, default=None, help="run sizes (default: $MINILIB_BUDGET or course)")
    top.add_argument("--results-dir", type=folder, default=None, help="where the CSV and JSON go (default data/results)")
    top.add_argument("--checkpoints-dir", type=folder, default=None, help="where checkpoints go (default data/checkpoints)")
    top.add_argument(
        "--restart", action="store_true", help="delete the run's rows, manifest and checkpoint and run it again from its start"
    )
    commands = top.add_subparsers(dest="experiment", required=True, metavar="experiment")
    for experiment in catalog.experiments().values():
        flags = commands.add_parser(experiment.name, help=experiment.help)
        experiment.config.add_flags(flags)
        flags.set_defaults(run=partial(run_experiment, experiment))
    sweep.add_flags(commands.add_parser("sweep", help=sweep.__doc__.splitlines()[0]))
    return top


def main(argv: list[str] | None = None) -> ResultsFile | dict[str, tuple[int, str]]:
    """Run one experiment (its ResultsFile) or a sweep (each run's exit status and last line)."""
    top = parser()
    args = top.parse_args(argv)
    try:
        args.budget = budget.resolve(args.budget)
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
    except sweep.Terminated:
        top.exit(143, f"{top.prog}: terminated; run the same command to resume\n")
    except KeyboardInterrupt:  # a sweep: its runs stop with their Ray workers, each at a whole row
        top.exit(130, f"{top.prog}: stopped; run the same command to resume\n")


def _interrupt_once(signum, frame):
    """Ctrl-C: an interrupt, and every later one ignored, so that a second Ctrl-C while the first stops the process
    (its last line, the interpreter's and torch's exit) cannot cut the stopping short."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


if __name__ == "__main__":
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not where Ctrl-C is ignored (a background job)
        signal.signal(signal.SIGINT, _interrupt_once)
    main(sys.argv[1:])
