"""Sweeps on a local Ray: every run of a grid made, failures reported without stopping the others, a rerun
that skips complete runs and resumes the rest, and a sweep killed mid-run that the next one completes."""

import contextlib
import csv
import fcntl
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_command_line import started_as_from_a_terminal

from minilib.__main__ import main, parser
from minilib.experiments.sweep import GRIDS, _take_own_options, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize(
    "grid, size",
    [
        ("noisy-tv", 50),
        ("minatar", 80),
        ("minatar-scale", 40),
        ("minatar-causes", 40),
        ("minatar-causes-fit", 40),
        ("minatar-causes-tuning", 56),
        ("minatar-causes-ablation", 10),
        ("minatar-causes-tuned", 20),
        ("atari", 30),
        ("enduro", 4),
        ("minatar-differentiable", 30),
        ("minatar-differentiable-tuning", 6),
        ("tabletop-tuning", 39),
        ("tabletop-results", 60),
        ("tabletop-plain-tuning", 9),
        ("tabletop-setups-tuning", 27),
        ("tabletop-setups", 25),
        ("smoke", 3),
    ],
)
def test_every_grid_is_a_list_of_distinct_runs_the_command_line_accepts(grid, size):
    runs = GRIDS[grid]
    assert len(runs) == size and len({tuple(argv) for argv in runs}) == size
    for argv in runs:
        parser().parse_args(["--budget", "quick", *argv])  # exits on a bad argument


def test_the_tabletop_factors_tune_on_the_tuning_seeds_and_report_fresh_ones_each_run_in_its_setup():
    from minilib.experiments import tabletop
    from minilib.experiments.finished import Run

    def configs(grid):
        return [tabletop.TabletopConfig.from_flags(parser().parse_args(argv), "course") for argv in GRIDS[grid]]

    tuning, reported = configs("tabletop-setups-tuning") + configs("tabletop-plain-tuning"), configs("tabletop-setups")
    assert {c.seed for c in tuning} == set(tabletop.TUNING_SEEDS) and {c.seed for c in reported} == set(
        tabletop.REPORTED_SEEDS
    )
    for setup in ("random_features", "large_actions"):
        made = tabletop.in_setup([Run("", c, [], {}) for c in reported], setup)
        assert {run.config.method for run in made} == set(tabletop.SETUP_METHODS[setup])
        assert all(run.config.policy_steps == tabletop.setup_policy_steps(setup, run.config.method) for run in made)
    plain = [c for c in tuning if c.method == "reinforce_plain"]
    assert sorted({c.lr_policy for c in plain}) == list(tabletop.LR_POLICY_GRID) and len(plain) == 9


# the commits of the ALE runs made before the fidelity fixes (b7e6482), kept in data/results/atari/course/
PRE_FIX_COMMITS = ("21e52fe", "339e55a", "3c76065", "9c95c6c", "b917f38", "b92f4e6")


def test_the_ale_grids_take_other_seeds_than_the_runs_made_before_the_fidelity_fixes():
    # a rerun of a grid skips a complete run of the same name and settings: a pre-fix run must not pass for a new one
    from minilib.experiments.results import load_runs

    committed = load_runs("atari")
    made_before = {
        (run.config.game, run.config.seed) for run in committed if run.manifest["git_commit"][:7] in PRE_FIX_COMMITS
    }
    assert made_before, "the pre-fix ALE runs are committed in data/results/atari/course/"
    grid_runs = {
        (argv[argv.index("--game") + 1], int(argv[argv.index("--seed") + 1])) for argv in GRIDS["atari"] + GRIDS["enduro"]
    }
    assert not grid_runs & made_before
    made_after = {
        (run.config.game, run.config.seed) for run in committed if run.manifest["git_commit"][:7] not in PRE_FIX_COMMITS
    }
    assert made_after <= grid_runs, "every other committed ALE run is one of the grids'"


def test_the_differentiable_term_on_minatar_takes_seeds_apart_from_the_grids_and_the_committed_runs_stay_complete():
    # its PPO-alone arm has the grid's file names: on the grid's seeds it would pass the grid's runs (another commit)
    # for its own
    from minilib.experiments import minatar
    from minilib.experiments.results import load_runs
    from minilib.experiments.settings import same_settings

    def seeds(grid):
        return {int(argv[argv.index("--seed") + 1]) for argv in GRIDS[grid]}

    assert seeds("minatar-differentiable") == set(minatar.DIFFERENTIABLE_SEEDS) and not seeds("minatar") & seeds(
        "minatar-differentiable"
    )
    tuning = load_runs("minatar", seed=minatar.DIFFERENTIABLE_TUNING_SEEDS)
    assert minatar.best_differentiable_coef(tuning) == minatar.TUNED_DIFFERENTIABLE_COEF  # the committed tuning runs chose it
    committed = load_runs("minatar", seed=minatar.REPORTED_SEEDS)
    assert committed, "the MinAtar grid's runs are committed in data/results/minatar/course/"
    assert all(run.config.differentiable_coef == 0.0 for run in committed)
    # notebook 06's runs were made before MinAtarConfig had forward_init: they read back as PyTorch's init, complete
    for run in load_runs("minatar", seed=minatar.DIFFERENTIABLE_SEEDS):
        assert "forward_init" not in run.manifest["config"] and run.config.forward_init == "pytorch"
    for run in committed + load_runs("minatar", seed=minatar.DIFFERENTIABLE_SEEDS):
        assert same_settings(run.manifest["config"], run.config)


def test_a_sweep_refuses_help_meant_for_its_runs(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "smoke", "--", "--help"])
    assert stop.value.code == 2 and "python -m minilib noisy_tv --help" in capsys.readouterr().err


def test_a_local_sweep_makes_every_run_reports_a_failure_and_a_rerun_skips_complete_runs(tmp_path):
    options = ["--budget", "quick", f"--results-dir={tmp_path / 'r'}", f"--checkpoints-dir={tmp_path / 'c'}"]
    good = [["tabletop", "--table", "2d", "--method", "random", "--seed", str(s)] for s in (0, 1)]
    bad = ["tabletop", "--table", "2d", "--method", "random", "--seed", "2", "--samples", "50"]
    outcomes = run_sweep([*good, bad], options, progress=False)
    assert [outcomes[" ".join(argv)][0] for argv in good] == [0, 0]
    status, said = outcomes[" ".join(bad)]
    assert status == 2 and "must be a multiple of log_every" in said
    made = sorted((tmp_path / "r" / "tabletop" / "quick").glob("*.csv"))
    assert [p.name for p in made] == ["2d-random-1steps-seed0.csv", "2d-random-1steps-seed1.csv"]
    before = [p.read_text() for p in made] + [p.with_suffix(".json").read_text() for p in made]
    for checkpoint in (tmp_path / "c").rglob("*.pt"):
        checkpoint.unlink()  # as on a fresh clone: the rerun must find the runs complete, not make them again
    again = run_sweep(good, options, progress=False)
    assert all(status == 0 and "is complete" in said for status, said in again.values())
    assert [p.read_text() for p in made] + [p.with_suffix(".json").read_text() for p in made] == before


def let_go(lock: Path, seconds: float = 60) -> None:
    """Wait until no process holds the run's lock: a run outliving its sweep for a moment would otherwise write rows
    that the next sweep seems to have made, and be stopped before it could answer the signal."""
    deadline = time.time() + seconds
    with lock.open("a") as handle:
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                assert time.time() < deadline, f"{lock} is still held {seconds} s after its sweep stopped"
                time.sleep(0.05)
                continue
            fcntl.flock(handle, fcntl.LOCK_UN)
            return


def test_a_sweep_killed_terminated_or_interrupted_mid_run_is_completed_by_the_next_with_no_row_lost_or_repeated(tmp_path):
    """Three stops of one grid, each mid-run and each resumed by the same command: kill -9 of the sweep's process
    group, SIGTERM (one line, none of Ray's own), Ctrl-C as from a terminal (one line); then a sweep to the end."""
    command = sweep_command(tmp_path, "smoke")
    maze_csv = tmp_path / "r" / "noisy_tv" / "quick" / "prediction_error-tv-seed0.csv"
    said_at = {signal.SIGTERM: (143, "terminated"), signal.SIGINT: (130, "stopped")}
    stopped_at = []
    for stop in (signal.SIGKILL, signal.SIGTERM, signal.SIGINT):
        target = (len(rows(maze_csv)) if maze_csv.exists() else 0) + 2  # two rows more than the last stop left
        sweep = started_as_from_a_terminal(command, start_new_session=True)  # its own group, for kill -9 of all of it
        deadline = time.time() + 180
        while time.time() < deadline and (not maze_csv.exists() or len(rows(maze_csv)) < target):
            time.sleep(0.05)
        if stop == signal.SIGKILL:
            os.killpg(sweep.pid, signal.SIGKILL)
        else:
            sweep.send_signal(stop)
        err = sweep.communicate(timeout=120)[1]
        let_go(maze_csv.with_suffix(".lock"))  # the run's process, which dies with its Ray worker, wrote its last row
        stopped_at.append(len(rows(maze_csv)))
        assert target <= stopped_at[-1] < 16, f"the sweep was not stopped mid-run by {stop.name}"
        if stop in said_at:
            status, word = said_at[stop]
            assert sweep.returncode == status and "Traceback" not in err and "SIGTERM received" not in err, err
            assert err.strip().splitlines()[-1] == f"python -m minilib: {word}; run the same command to resume"
    subprocess.run(command, cwd=ROOT, check=True, capture_output=True, timeout=300)
    manifest = json.loads(maze_csv.with_suffix(".json").read_text())
    assert [r["update"] for r in rows(maze_csv)] == [str(u) for u in range(1, 17)] and manifest["status"] == "complete"
    resumed_from = [session["from_row"] for session in manifest["sessions"][1:]]
    assert len(resumed_from) == 3 and all(start >= stop - 1 for start, stop in zip(resumed_from, stopped_at))
    assert all(json.loads(p.read_text())["status"] == "complete" for p in (tmp_path / "r").rglob("*.json"))


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def started_ray_head(log: Path) -> tuple[subprocess.Popen, int] | None:
    """`ray start --head` on a free port of this machine, without a GPU, its output in `log`: (the head, its port) once
    its port answers, or None if it ended first."""
    port = free_port()
    with log.open("w") as output:
        head = subprocess.Popen(
            [Path(sys.executable).parent / "ray", "start", "--head", "--block", "--port", str(port)]
            + ["--node-ip-address", "127.0.0.1", "--num-cpus", "2", "--num-gpus", "0"]
            + ["--include-dashboard", "false", "--disable-usage-stats"],
            start_new_session=True,
            stdout=output,
            stderr=subprocess.STDOUT,
        )
    deadline = time.time() + 120
    while head.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return head, port
        except OSError:
            assert time.time() < deadline, f"the Ray head did not answer in 120 s: {log.read_text()[-3000:]}"
            time.sleep(0.5)
    with contextlib.suppress(ProcessLookupError):  # what it started of its own before it ended
        os.killpg(head.pid, signal.SIGKILL)
    return None


@pytest.fixture(scope="module")
def ray_head(tmp_path_factory):
    """A Ray head started apart from the sweeps, as the engineering page's cluster section starts one (`ray start --head`),
    stopped by its process group at the end. -> its address. The port that `free_port` found free may be taken before
    the head binds it, by a Ray that a sweep of the other test worker starts: a head that ends before its port answers
    is started again on another port, three tries in all, and the output of each is kept for the failure's message."""
    folder = tmp_path_factory.mktemp("ray-head")
    logs = [folder / f"start-{attempt}.log" for attempt in range(3)]
    started = next(filter(None, map(started_ray_head, logs)), None)  # the tries stop at the first head that answers
    if started is None:
        pytest.fail(f"the Ray head ended before it answered, three times; the last said: {logs[-1].read_text()[-3000:]}")
    head, port = started
    yield f"127.0.0.1:{port}"
    os.killpg(head.pid, signal.SIGTERM)
    try:
        head.wait(timeout=5)
    except subprocess.TimeoutExpired:  # its graceful stop waits on its workers for half a minute, which no test needs
        os.killpg(head.pid, signal.SIGKILL)
        head.wait(timeout=60)


def sweep_command(tmp_path, *argv):
    return [sys.executable, "-m", "minilib", "--budget", "quick", "--results-dir", str(tmp_path / "r")] + [
        "--checkpoints-dir",
        str(tmp_path / "c"),
        "sweep",
        *argv,
    ]


def test_a_sweep_runs_on_a_ray_head_at_its_address_written_after_the_grid_as_the_readme_does(ray_head, tmp_path):
    done = subprocess.run(
        sweep_command(tmp_path, "smoke", "--address", ray_head), cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "python -m minilib sweep smoke: 3 of 3 runs complete" in done.stderr
    assert all(json.loads(p.read_text())["status"] == "complete" for p in (tmp_path / "r").rglob("*.json"))


def test_a_plain_sweep_on_a_machine_where_a_ray_head_runs_starts_a_ray_of_its_own(ray_head, tmp_path):
    options = ["--budget", "quick", f"--results-dir={tmp_path / 'r'}", f"--checkpoints-dir={tmp_path / 'c'}"]
    outcomes = run_sweep([["tabletop", "--table", "2d", "--method", "random", "--seed", "0"]], options, progress=False)
    assert [status for status, _ in outcomes.values()] == [0]


def test_a_sweep_asking_for_gpus_of_a_cluster_without_one_is_one_line_not_a_wait(ray_head, tmp_path):
    done = subprocess.run(
        sweep_command(tmp_path, "smoke", "--address", ray_head, "--gpus-per-run", "1"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"python -m minilib: the Ray cluster at {ray_head} has 0 GPUs, and each run asks for 1 (--gpus-per-run): "
        "no run could start; add a node with one (ray start --address=<head>:<port>), or leave --gpus-per-run out "
        "to run on CPUs"
    )
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("given", ["host:port", "auto"])
def test_an_address_where_nothing_answers_is_one_line_at_once(tmp_path, given):
    address = f"127.0.0.1:{free_port()}"
    started = time.time()
    done = subprocess.run(
        sweep_command(tmp_path, "smoke", "--address", address if given == "host:port" else "auto"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "RAY_ADDRESS": address},  # where auto looks first (a head stopped since, here)
    )
    assert done.returncode == 2 and time.time() - started < 30
    assert done.stderr.strip().splitlines() == [
        f"python -m minilib: nothing answers at {address} (Connection refused): start a Ray head there "
        f"(ray start --head --port {address.split(':')[1]}), or leave --address out to run on this machine's cores"
    ]


@pytest.mark.parametrize("target", ["noisy-tv-results", "minatar-results"])
def test_the_makefiles_cluster_line_gives_the_sweep_its_address_and_the_runs_their_options(target):
    printed = subprocess.run(
        ["make", "-n", target, "ADDRESS=10.0.0.1:6379", "STAMP=/dev/null"], cwd=ROOT, capture_output=True, text=True
    ).stdout
    (line,) = [line for line in printed.splitlines() if " sweep " in line]
    args = parser().parse_args(line.split(" -m minilib ", 1)[1].split())
    for_runs = _take_own_options(args)
    assert args.address == "10.0.0.1:6379" and "--address" not in for_runs
    assert for_runs == ([] if target == "noisy-tv-results" else ["--steps", "300000"])


@pytest.mark.parametrize("server", ["http", "silent"])
def test_an_address_that_answers_but_not_as_a_ray_head_is_one_line_within_seconds(tmp_path, server):
    import http.server
    import threading

    if server == "http":
        listening = http.server.HTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
        threading.Thread(target=listening.serve_forever, daemon=True).start()
        port = listening.server_address[1]
    else:  # accepts every connection and never says a word
        listening = socket.socket()
        listening.bind(("127.0.0.1", 0))
        listening.listen(8)
        port = listening.getsockname()[1]
    started = time.time()
    done = subprocess.run(
        sweep_command(tmp_path, "smoke", "--address", f"127.0.0.1:{port}"), cwd=ROOT, capture_output=True, text=True
    )
    listening.shutdown() if server == "http" else listening.close()
    assert done.returncode == 2 and time.time() - started < 60
    assert done.stderr.strip().splitlines() == [
        f"python -m minilib: 127.0.0.1:{port} answers, but not as a Ray head (no gRPC reply within 10 s): give the "
        "address that `ray start --head` printed, or leave --address out to run on this machine's cores"
    ]


@pytest.mark.parametrize("share", ["1.5", "0.000001", "0.12345", "-1", "nan"])
def test_a_gpu_share_that_ray_cannot_grant_is_refused_with_the_valid_ones(capsys, share):
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "smoke", "--gpus-per-run", share])
    said = capsys.readouterr().err.strip().splitlines()[-1]
    assert stop.value.code == 2 and ("a whole number of GPUs" in said or "at least 0" in said), said


def test_the_gpu_shares_that_ray_grants_are_taken():
    from minilib.experiments.command import gpu_share

    assert [gpu_share(text) for text in ("0", "0.25", "0.0001", "1", "2")] == [0, 0.25, 0.0001, 1, 2]


@pytest.mark.parametrize("option", ["--results-dir", "--checkpoints-dir", "--budget", "--restart"])
def test_an_option_of_every_run_given_after_the_grids_name_is_refused_before_any_run(capsys, tmp_path, option):
    argv = [option] if option == "--restart" else [option, "quick" if option == "--budget" else str(tmp_path / "x")]
    with pytest.raises(SystemExit) as stop:
        main(["sweep", "smoke", *argv])
    said = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(said) == 1 and f"{option} after the grid's name would reach every run" in said[0]
    assert not (tmp_path / "x").exists()


def test_a_run_whose_ray_worker_died_is_a_failed_run_of_its_own_not_the_sweeps_end():
    import ray

    from minilib.experiments.sweep import outcome

    def died(task):
        raise ray.exceptions.WorkerCrashedError()

    assert outcome("task", lambda task: (0, "")) == (0, "")
    status, said = outcome("task", died)
    assert status == 1 and "WorkerCrashedError" in said and "run the sweep again to resume it" in said


def test_a_length_past_what_the_counters_hold_is_one_line(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--budget", "quick", "minatar", "--game", "breakout", "--reward", "disagreement", "--steps", "1" + "0" * 400])
    said = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and "must be a whole number from 1 to 1000000000000" in said[-1], said
