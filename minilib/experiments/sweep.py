"""Sweeps: a named grid of command-line runs, run as Ray tasks, on this machine or on a Ray cluster.

Every task is one `python -m minilib <experiment> ...` process with one torch thread, so a task is a
resumable run like any other: it writes into the same `data/results/<experiment>/<budget>/` layout, holds
its run's lock, and a rerun of the sweep finds complete runs complete (and skips them) and resumes the rest
from their checkpoints. A run that fails is reported, with its last line, and the others go on.

On a cluster (`ray start --head` on one node, `ray start --address=<head>:6379` on the others, then
`--address auto` or `<head>:6379` here), every node needs this checkout at the same path and the same
`data/` (a shared filesystem, or point --results-dir and --checkpoints-dir at one); `--gpus-per-run 1` puts
each run on a node with a free GPU (what the `paper` budget's runs want). Without `--address` the sweep starts a
Ray of its own on this machine's cores, even where a Ray head runs here. A sweep that could not run (nothing
answers at the address, a cluster without the GPUs or CPUs a run asks for) ends with one line before any run is
sent, and Ctrl-C stops it with one line; its runs resume with the same command.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import threading
from pathlib import Path
from typing import Callable

from tqdm.auto import tqdm

from minilib.experiments import catalog
from minilib.experiments.command import gpu_share
from minilib.experiments.files import RunRefused
from minilib.experiments.sweep_task import run_in_its_own_process

# a few short runs, to try a machine or a cluster before a long sweep: the sweep's own grid; every other is an
# experiment's (`command.Experiment.grids`), beside its command. The longest first: the short ones fill the other
# cores while it runs, and the sweep ends with it.
SMOKE = [["noisy_tv", "--reward", "prediction_error", "--tv", "--seed", "0"]] + [
    ["tabletop", "--table", "2d", "--method", "random", "--seed", str(s)] for s in (0, 1)
]
GRIDS: dict[str, list[list[str]]] = {
    **{name: runs for experiment in catalog.experiments().values() for name, runs in experiment.grids.items()},
    "smoke": SMOKE,
}


def run_sweep(
    runs: list[list[str]], options: list[str], address: str | None = None, gpus_per_run: float = 0, progress: bool = True
) -> dict[str, tuple[int, str]]:
    """Run every argv of `runs` (after the shared `options`: budget and folders) as a Ray task of one CPU (and
    `gpus_per_run` GPUs), as many at once as the cluster allows; -> each run's command: (exit status, last line)."""
    import ray  # only the sweep needs it

    connect(address)
    # SIGTERM as Ctrl-C, in place of the handler of Ray's core, which prints its C++ stack before the driver aborts:
    # an interrupt, since Ray's wait lets only that through from a signal handler (as a plain KeyboardInterrupt)
    terminated = []
    in_main_thread = threading.current_thread() is threading.main_thread()  # where alone a handler can be set
    if in_main_thread:
        previous = signal.signal(
            signal.SIGTERM, lambda *received: terminated.append(True) or signal.default_int_handler(*received)
        )
    outcomes = {}
    try:
        check_resources(address, ray.cluster_resources(), gpus_per_run)
        task = ray.remote(num_cpus=1, num_gpus=gpus_per_run, max_retries=0)(run_in_its_own_process)
        pending = {task.remote([*options, *argv]): " ".join(argv) for argv in runs}
        with tqdm(total=len(runs), desc="sweep", unit="run", disable=not progress) as bar:
            while pending:
                (ready,), _ = ray.wait(list(pending), num_returns=1)
                command = pending.pop(ready)
                outcomes[command] = outcome(ready, ray.get)
                if outcomes[command][0] != 0:
                    tqdm.write(f"failed (exit status {outcomes[command][0]}): {command}: {outcomes[command][1]}")
                bar.update(1)
    except KeyboardInterrupt:
        if terminated:
            raise Terminated from None
        raise
    finally:
        ray.shutdown()
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)
    return outcomes


class Terminated(Exception):
    """SIGTERM to a sweep: it stops as at Ctrl-C, its runs with their Ray workers, each at a whole row."""


def outcome(task, get: Callable) -> tuple[int, str]:
    """A finished task's (exit status, last line); a task whose Ray worker died (killed, out of memory) is a failed
    run of its own, so that the sweep reports it and goes on with the others (its run resumes on the next sweep)."""
    import ray

    try:
        return get(task)
    except ray.exceptions.RayError as error:
        return 1, f"its Ray worker died ({type(error).__name__}): run the sweep again to resume it"


# how long a head may take to answer Ray's own protocol: a live head answers in well under a second
HANDSHAKE_SECONDS = 10


def connect(address: str | None) -> None:
    """Join the Ray cluster at `address` (auto, or <head>:<port>), or start a Ray of this machine's cores; refuse
    with one line an address where nothing answers, before Ray's own waiting and warnings."""
    import ray

    if not address:  # "local": a Ray of its own, not a head that `ray start` left running here
        ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
        return
    head = _auto_address() if address == "auto" else address
    host, _, port = head.rpartition(":")
    if not host or not port.isdigit():
        raise RunRefused(f"--address {address!r} is not auto or <host>:<port> (e.g. 10.0.0.1:6379)")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as error:
        raise RunRefused(
            f"nothing answers at {head} ({error.strerror or error}): start a Ray head there "
            f"(ray start --head --port {port}), or leave --address out to run on this machine's cores"
        ) from None
    if not speaks_http2(head, HANDSHAKE_SECONDS):  # ray.init would wait on it for minutes, deaf to SIGTERM
        raise RunRefused(
            f"{head} answers, but not as a Ray head (no gRPC reply within {HANDSHAKE_SECONDS} s): give the address "
            "that `ray start --head` printed, or leave --address out to run on this machine's cores"
        )
    ray.init(address=head, log_to_driver=False)


def speaks_http2(head: str, seconds: float) -> bool:
    """Whether the server at `head` answers an HTTP/2 client's greeting with its own SETTINGS frame within `seconds`, as
    every gRPC server (a Ray head's GCS) does; an HTTP/1 server, or a port that accepts and stays silent, does not."""
    host, _, port = head.rpartition(":")
    preface = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])  # then an empty SETTINGS
    try:
        with socket.create_connection((host, int(port)), timeout=seconds) as connection:
            connection.settimeout(seconds)
            connection.sendall(preface)
            header = b""
            while len(header) < 9:  # a frame's header: length (3 bytes), type, flags, stream (4)
                received = connection.recv(9 - len(header))
                if not received:
                    return False
                header += received
    except OSError:  # a timeout is one
        return False
    return header[3] == 4  # SETTINGS


def _auto_address() -> str:
    """The head `--address auto` means, as Ray finds it: $RAY_ADDRESS, else the one `ray start --head` on this
    machine wrote down (a head since stopped leaves its address there: the caller tries it)."""
    written = Path(os.environ.get("RAY_TMPDIR", "/tmp")) / "ray" / "ray_current_cluster"
    head = os.environ.get("RAY_ADDRESS") or (written.read_text().strip() if written.exists() else "")
    if not head:
        raise RunRefused(
            "--address auto finds no Ray head started on this machine: start one (ray start --head), give its "
            "<host>:<port>, or leave --address out to run on this machine's cores"
        )
    return head


def check_resources(address: str | None, resources: dict, gpus_per_run: float) -> None:
    """Refuse a sweep whose runs could never start, rather than wait for ever at 0 runs: a cluster without a CPU,
    or with fewer GPUs than one run asks for."""
    where, more = (
        (f"the Ray cluster at {address}", "add a node with one (ray start --address=<head>:<port>)")
        if address
        else ("this machine", "run it where there is one (--address of a cluster)")
    )
    if resources.get("CPU", 0) < 1:
        raise RunRefused(f"{where} has no CPU for a run: {more}")
    if gpus_per_run and resources.get("GPU", 0) < gpus_per_run:
        raise RunRefused(
            f"{where} has {resources.get('GPU', 0):g} GPUs, and each run asks for {gpus_per_run:g} (--gpus-per-run): "
            f"no run could start; {more}, or leave --gpus-per-run out to run on CPUs"
        )


def add_flags(parser: argparse.ArgumentParser) -> None:
    """The command line of `python -m minilib sweep`."""
    parser.add_argument("grid", choices=sorted(GRIDS), help="the grid of runs (each experiment's GRIDS, beside its command)")
    _add_own_options(parser)
    parser.add_argument(
        "extra", nargs=argparse.REMAINDER, help="after --: options added to every run, e.g. -- --frames 4000000"
    )
    parser.set_defaults(run=run_grid)


def _add_own_options(parser: argparse.ArgumentParser) -> None:
    """The sweep's own options, before or after the grid's name."""
    parser.add_argument(
        "--address",
        default=None,
        help="a Ray cluster's address (e.g. auto, or <head>:6379); default: a local Ray on this machine's cores",
    )
    parser.add_argument(
        "--gpus-per-run",
        type=gpu_share,
        default=0,
        help="GPUs each run asks of the cluster: 0 (default), a share, or whole GPUs",
    )


def _take_own_options(args: argparse.Namespace) -> list[str]:
    """The runs' options: those after `--`, and any others after the grid's name except the sweep's own
    (`sweep noisy-tv --address auto` is `sweep --address auto noisy-tv`), which are set on `args`."""
    cut = args.extra.index("--") if "--" in args.extra else len(args.extra)
    own = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    _add_own_options(own)
    try:  # into `args`, whose values given before the grid stand unless given again here
        _, for_runs = own.parse_known_args(args.extra[:cut], namespace=args)
    except argparse.ArgumentError as error:
        raise RunRefused(f"sweep: {error}") from None
    for_runs += args.extra[cut + 1 :]
    shared = sorted({option.split("=")[0] for option in for_runs} & set(SHARED_OPTIONS))
    if shared:  # each run would take it as its own, after the sweep's: refused there, or runs that collapse into one
        raise RunRefused(
            f"{', '.join(shared)} after the grid's name would reach every run as its own: give it before the "
            f"sweep, e.g. python -m minilib {shared[0]} <value> sweep {args.grid}"
        )
    return for_runs


# the command line's options that the sweep hands to every run itself (`run_grid`): before `sweep`, never after the grid
SHARED_OPTIONS = ("--budget", "--results-dir", "--checkpoints-dir", "--restart")


def run_grid(args: argparse.Namespace) -> dict[str, tuple[int, str]]:
    """A named grid of runs as Ray tasks, here or on a cluster; a rerun skips complete runs and resumes the rest."""
    extra = _take_own_options(args)
    if {"-h", "--help"} & set(extra):
        raise RunRefused(
            f"--help after the grid's name would reach every run; ask python -m minilib {GRIDS[args.grid][0][0]} --help"
        )
    # a folder relative to where the sweep was started, as a single run takes it (the runs start in the checkout)
    options = ["--budget", args.budget] + [
        f"--{name.replace('_', '-')}={getattr(args, name).resolve()}"
        for name in ("results_dir", "checkpoints_dir")
        if getattr(args, name)
    ]
    runs = [[*argv, *extra] for argv in GRIDS[args.grid]]
    outcomes = run_sweep(runs, options + (["--restart"] if args.restart else []), args.address, args.gpus_per_run)
    failed = [command for command, (status, _) in outcomes.items() if status != 0]
    print(
        f"python -m minilib sweep {args.grid}: {len(runs) - len(failed)} of {len(runs)} runs complete"
        + (f"; failed: {'; '.join(failed)}" if failed else ""),
        file=sys.stderr,
    )
    if failed:
        raise RunRefused(
            f"{len(failed)} of {len(runs)} runs of the sweep failed, each named above with what to do; those that "
            "stopped resume when the sweep is run again"
        )
    return outcomes
