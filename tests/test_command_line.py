"""The command line's resume rules, as a hostile user meets them: reruns without checkpoints, cut, garbled or edited
files, two processes on one run, shorter lengths, bad arguments, Ctrl-C, kill -9. No result is lost, mixed or overwritten."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

import minilib
from minilib.__main__ import main
from minilib.experiments import catalog, command, sweep
from minilib.experiments.files import RunRefused
from minilib.experiments.results import load_runs
from minilib.experiments.runs import ResumableRun
from minilib.experiments.store import ResultsFile

ROOT = Path(__file__).resolve().parents[1]
RANDOM_RUN = ["tabletop", "--table", "2d", "--method", "random"]


def snapshot(results):
    return results.csv.read_text(), results.manifest.read_text()


def test_a_complete_run_without_its_checkpoint_is_complete_and_not_run_again(cli):
    _, results, _ = cli(*RANDOM_RUN)
    results.checkpoint.unlink()  # a fresh clone: checkpoints are not committed
    before = snapshot(results)
    status, _, err = cli(*RANDOM_RUN)
    assert status is None and "is complete (5 rows); nothing to do" in err and snapshot(results) == before
    status, _, err = cli(*RANDOM_RUN, "--samples", "400")  # longer: it cannot go on without its checkpoint
    assert status == 2 and "no checkpoint" in err and snapshot(results) == before
    # a finished result is never pointed at the flag that deletes it: what differs, and what keeps it
    assert "samples 200 made, 400 asked" in err and "--restart" not in err and "--results-dir" in err
    assert results.csv.parent.name == "quick"  # the budget is part of where the run lives


@pytest.mark.parametrize("loss", ["deleted", "emptied", "header only"])
def test_a_complete_run_whose_csv_lost_every_row_is_refused_not_made_again(cli, loss):
    # a fresh clone where the committed CSV went missing: making the run again would replace a committed result
    _, results, _ = cli(*RANDOM_RUN)
    results.checkpoint.unlink()
    header = results.csv.read_text().split("\n")[0] + "\n"
    {
        "deleted": results.csv.unlink,
        "emptied": lambda: results.csv.write_text(""),
        "header only": lambda: results.csv.write_text(header),
    }[loss]()
    manifest = results.manifest.read_text()
    status, _, err = cli(*RANDOM_RUN)
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert "complete" in err and "restore" in err and str(results.csv) in err
    assert results.manifest.read_text() == manifest and not results.checkpoint.exists()  # nothing made, nothing replaced
    status, _, _ = cli("--restart", *RANDOM_RUN)  # the explicit flag makes it anew
    assert status is None and json.loads(results.manifest.read_text())["status"] == "complete"


def test_a_runs_files_copied_under_another_seeds_name_are_refused_when_read_back(cli, tmp_path):
    import shutil

    _, results, _ = cli(*RANDOM_RUN)
    assert [run.config.seed for run in load_runs("tabletop", "quick", tmp_path / "r")] == [0]
    for part in (results.csv, results.manifest):
        shutil.copy(part, part.with_name(part.name.replace("seed0", "seed1")))
    with pytest.raises(RunRefused, match="2d-random-1steps-seed1.json: its settings are those of the run "):
        load_runs("tabletop", "quick", tmp_path / "r")


def test_an_unfinished_run_without_its_checkpoint_is_refused_until_restart(cli):
    _, results, _ = cli(*RANDOM_RUN)
    results.checkpoint.unlink()
    manifest = json.loads(results.manifest.read_text())
    results.manifest.write_text(json.dumps({**manifest, "status": "running"}))
    before = snapshot(results)
    status, _, err = cli(*RANDOM_RUN)
    assert status == 2 and "rows of a run unfinished" in err and snapshot(results) == before
    status, _, _ = cli("--restart", *RANDOM_RUN)
    assert status is None and results.status() == "complete" and len(results.rows()) == 5


def test_a_run_stopped_before_its_first_row_starts_afresh(cli):
    _, results, _ = cli(*RANDOM_RUN)
    manifest = json.loads(results.manifest.read_text())
    results.restart()
    results.manifest.write_text(json.dumps({**manifest, "status": "running"}))  # no rows, no checkpoint: nothing to lose
    status, results, _ = cli(*RANDOM_RUN)
    assert status is None and results.status() == "complete" and len(results.rows()) == 5
    assert len(json.loads(results.manifest.read_text())["sessions"]) == 1


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda text: "\n".join(text.splitlines()[:2]) + "\n", "the CSV was cut short"),
        (lambda text: text.replace("interaction_rate", "rate", 1), "is not this run's"),
        (lambda text: text.replace("\n80,", "\n81,", 1), "row 2 differs from the checkpoint's in samples"),
        (lambda text: text + "1,2\n", "does not fit the header"),
    ],
)
def test_a_cut_or_garbled_csv_is_refused_on_resume_naming_the_file(cli, damage, message):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "160")
    results.csv.write_text(damage(results.csv.read_text()))
    before = snapshot(results)
    status, _, err = cli(*RANDOM_RUN, "--samples", "240")
    assert status == 2 and message in err and str(results.csv) in err and snapshot(results) == before


def test_a_row_written_just_before_a_stop_is_cut_and_made_again(cli):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    saved = results.checkpoint.read_bytes()
    _, results, _ = cli(*RANDOM_RUN, "--samples", "120")
    results.checkpoint.write_bytes(saved)  # the checkpoint as it was before the last row: a stop between the two writes
    manifest = json.loads(results.manifest.read_text())
    results.manifest.write_text(json.dumps({**manifest, "status": "running"}))
    status, results, _ = cli(*RANDOM_RUN, "--samples", "120")
    assert status is None and [int(r["samples"]) for r in results.rows()] == [40, 80, 120]


def test_a_shorter_length_than_the_rows_made_is_refused(cli):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "160")
    before = snapshot(results)
    status, _, err = cli(*RANDOM_RUN, "--samples", "80")
    assert status == 2 and "holds 4 rows already" in err and snapshot(results) == before
    assert json.loads(results.manifest.read_text())["samples"] == 160


@pytest.mark.parametrize("part", ["checkpoint", "manifest"])
def test_a_damaged_checkpoint_or_manifest_is_refused_naming_the_file(cli, part):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    getattr(results, part).write_bytes(b"\x80\x04garbage")
    status, _, err = cli(*RANDOM_RUN, "--samples", "160")
    assert status == 2 and str(getattr(results, part)) in err and len(err.strip().splitlines()) == 1


def test_a_second_process_on_the_same_run_is_refused(cli, tmp_path):
    holder = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
    with holder.lock():
        status, results, err = cli(*RANDOM_RUN)
    assert status == 2 and "is being run by another process" in err and not results.csv.exists()
    status, results, _ = cli(*RANDOM_RUN)  # the lock released: it runs
    assert status is None and len(results.rows()) == 5
    assert not list(results.csv.parent.glob("*.tmp")) and not list(results.checkpoint.parent.glob("*.tmp"))


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["tabletop", "--table", "2d", "--method", "random", "--samples", "-40"],
            "--samples: must be a whole number from 1 to 1000000000000",
        ),
        (["tabletop", "--table", "2d", "--method", "random", "--size", "0"], "--size: must be a whole number of at least 1"),
        (
            ["tabletop", "--table", "2d", "--method", "random", "--rotations", "0"],
            "--rotations: must be a whole number of at least 1",
        ),
        (["tabletop", "--table", "2d", "--method", "random", "--seed", "-1"], "--seed: must be a whole number from 0 to"),
        (
            ["tabletop", "--table", "2d", "--method", "random", "--seed", str(2**64)],
            f"--seed: must be a whole number from 0 to {2**64 - 1}",
        ),
        (["tabletop", "--table", "2d", "--method", "random", "--size", "16"], "size must be at least 32 pixels, got 16"),
        (["--results-dir", "", "tabletop", "--table", "2d", "--method", "random"], "must name a folder, got an empty path"),
        (["noisy_tv", "--reward", "icm", "--steps", "0"], "--steps: must be a whole number from 1 to 1000000000000"),
        (
            ["atari", "--game", "Pong", "--reward", "icm", "--frames", "0"],
            "--frames: must be a whole number from 1 to 1000000000000",
        ),
        (
            ["atari", "--game", "Pong", "--reward", "disagreement", "--differentiable-coef", "nan"],
            "must be a finite number of at least 0",
        ),
        (["tabletop", "--table", "2d", "--method", "random", "--samples", "50"], "must be a multiple of log_every"),
        (["tabletop", "--table", "2d", "--method", "random", "--camera-noise", "-1"], "must be a finite number of at least 0"),
        (["tabletop", "--table", "2d", "--method", "reinforce_plain", "--lr-policy", "0"], "must be a finite number above 0"),
        (["tabletop", "--table", "2d", "--method", "random", "--camera-shift", "8"], "camera_shift must lie in [0, 7] pixels"),
        (
            ["tabletop", "--table", "2d", "--method", "random", "--outcome", "pixels"],
            "choose from 'image_change', 'random_features'",
        ),
        (
            ["tabletop", "--table", "2d", "--method", "reinforce_plain", "--policy-steps", "4"],
            "reinforce_plain takes one policy step a round and no entropy bonus",
        ),
    ],
)
def test_every_bad_argument_ends_with_one_line_naming_the_valid_range(cli, argv, message):
    status, results, err = cli(*argv)
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1 and not results.csv.exists()


def test_an_unknown_budget_in_the_environment_is_one_line(cli, monkeypatch):
    monkeypatch.setenv("MINILIB_BUDGET", "bogus")
    with pytest.raises(SystemExit) as stop:
        main(RANDOM_RUN)
    assert stop.value.code == 2


@pytest.mark.skipif(torch.cuda.is_available(), reason="the warning is for machines without a GPU")
def test_the_paper_budget_on_a_cpu_says_so(capsys, tmp_path):
    with pytest.raises(SystemExit):
        main(["--budget", "paper", "--results-dir", str(tmp_path), "noisy_tv", "--reward", "icm", "--steps", "100"])
    assert "the paper budget on a machine without a GPU" in capsys.readouterr().err


def started_as_from_a_terminal(command: list[str], **popen) -> subprocess.Popen:
    """`command` started in the repository, its stderr read as text, and Ctrl-C reaching it as from a terminal even
    under a background job (which ignores SIGINT, and its children inherit that)."""
    return subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **popen,
    )


def test_ctrl_c_pressed_twice_stops_at_a_row_boundary_and_the_same_command_resumes(tmp_path):
    command = [
        sys.executable,
        "-m",
        "minilib",
        "--budget",
        "quick",
        "--results-dir",
        str(tmp_path / "r"),
        "--checkpoints-dir",
        str(tmp_path / "c"),
        "tabletop",
        "--table",
        "2d",
        "--method",
        "reinforce_curiosity",
        "--samples",
        "240",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    results = ResultsFile("tabletop", "2d-reinforce_curiosity-4steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
    running = started_as_from_a_terminal(command, env=env)
    deadline = time.time() + 120
    while time.time() < deadline and len(results.rows()) < 2:
        time.sleep(0.05)
    running.send_signal(signal.SIGINT)
    time.sleep(0.05)
    running.send_signal(signal.SIGINT)  # pressed twice: the second, while the first stops the run, changes nothing
    _, err = running.communicate(timeout=120)
    stopped_at = len(results.rows())
    assert running.returncode == 130 and "resume with the same command" in err.strip().splitlines()[-1]
    assert 2 <= stopped_at < 6 and "Traceback" not in err
    checkpoint = results.checkpoint_file.load()
    assert checkpoint.rows_done == stopped_at and results.status() == "running"
    subprocess.run(command, cwd=ROOT, env=env, check=True, capture_output=True)
    manifest = json.loads(results.manifest.read_text())
    assert [int(r["samples"]) for r in results.rows()] == list(range(40, 241, 40)) and manifest["status"] == "complete"
    assert [s["from_row"] for s in manifest["sessions"]] == [0, stopped_at] and "new tables" in manifest["sessions"][1][
        "resumed"
    ]


def test_a_run_made_before_a_config_field_was_added_is_complete_while_the_field_stays_at_its_default(cli):
    # a fresh clone's `make minatar-results` after MinAtarConfig gained differentiable_coef: its runs are not redone
    from dataclasses import dataclass

    from minilib.experiments.settings import same_settings

    _, results, _ = cli(*RANDOM_RUN)
    results.checkpoint.unlink()
    manifest = json.loads(results.manifest.read_text())
    added = next(iter(manifest["config"]))
    results.manifest.write_text(
        json.dumps({**manifest, "config": {k: v for k, v in manifest["config"].items() if k != added}})
    )
    before = snapshot(results)
    status, _, err = cli(*RANDOM_RUN)
    assert status is None and "nothing to do" in err and snapshot(results) == before

    @dataclass
    class Settings:
        seed: int = 0
        coef: float = 0.0

    assert same_settings({"seed": 1}, Settings(seed=1)) and same_settings({"seed": 1, "coef": 0.0}, Settings(seed=1))
    assert not same_settings({"seed": 1}, Settings(seed=1, coef=1.0))  # the added field away from its default
    assert not same_settings({"seed": 2}, Settings(seed=1)) and not same_settings({"seed": 1, "gone": 3}, Settings(seed=1))


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda m: [m], "the manifest is an array where an object belongs"),
        (lambda m: None, "the manifest is null where an object belongs"),
        (lambda m: "complete", "the manifest is a string where an object belongs"),
        (lambda m: {**m, "config": None}, 'its "config" is null where an object belongs'),
        (lambda m: {**m, "sessions": "one"}, 'its "sessions" is a string where an array belongs'),
    ],
)
def test_a_manifest_of_the_wrong_shape_is_one_line_naming_it(cli, damage, message):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    results.manifest.write_text(json.dumps(damage(json.loads(results.manifest.read_text()))))
    for extra in ([], ["--samples", "160"]):  # with its checkpoint, and with it gone (as on a fresh clone)
        status, _, err = cli(*RANDOM_RUN, *extra)
        assert status == 2 and message in err and str(results.manifest) in err and len(err.strip().splitlines()) == 1
        results.checkpoint.unlink(missing_ok=True)


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda csv: csv.write_bytes(csv.read_bytes() + b"\xff\xfe,1\n"), "UnicodeDecodeError"),
        (lambda csv: csv.write_text(csv.read_text() + "1" * 200_000 + "\n"), "field larger than field limit"),
    ],
)
def test_a_csv_that_cannot_be_read_is_one_line_naming_it(cli, damage, message):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    damage(results.csv)
    status, _, err = cli(*RANDOM_RUN, "--samples", "160")
    assert status == 2 and message in err and str(results.csv) in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda text: "\n".join(text.splitlines()[:-1]) + "\n", "holds 4 rows, but its run ended with 5"),
        (lambda text: text.replace("\n80,", "\n81,", 1), "is not the file its run ended with"),
    ],
)
def test_a_complete_run_whose_csv_lost_a_row_or_a_value_is_refused_not_complete(cli, damage, message):
    from minilib.experiments.files import RunRefused
    from minilib.experiments.results import load_runs

    _, results, _ = cli(*RANDOM_RUN)
    results.checkpoint.unlink()  # a fresh clone: no checkpoint to compare the rows with
    results.csv.write_text(damage(results.csv.read_text()))
    status, _, err = cli(*RANDOM_RUN)
    assert status == 2 and message in err and str(results.csv) in err and "nothing to do" not in err
    with pytest.raises(RunRefused, match=message):  # nor does a notebook read it
        load_runs("tabletop", "quick", results.csv.parents[2])


def test_a_manifest_whose_seed_was_edited_is_not_resumed_from_the_checkpoint_of_another(cli):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    manifest = json.loads(results.manifest.read_text())
    results.manifest.write_text(json.dumps({**manifest, "seed": 7, "config": {**manifest["config"], "seed": 7}}))
    before = snapshot(results)
    status, _, err = cli(*RANDOM_RUN, "--samples", "160")
    assert status == 2 and "its seed differ from the checkpoint" in err and str(results.manifest) in err
    assert snapshot(results) == before


def test_the_temporary_files_of_a_killed_checkpoint_write_are_cleaned_up_on_the_next_start(cli):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    left = [
        path.with_name(f"{path.name}.{pid}.tmp")
        for path in (results.checkpoint, results.manifest)
        for pid in (4_000_001, 4_000_002)
    ]
    for path in left:  # what kill -9 during each write leaves behind, one per killed process
        path.write_bytes(b"half a file")
    status, _, _ = cli(*RANDOM_RUN, "--samples", "160")
    assert status is None and not any(path.exists() for path in left) and len(results.rows()) == 4


@dataclass
class CountConfig:
    """A new suite's config, as the driver meets it: flags, a config built from them, a run name."""

    seed: int = 0
    rows: int = 3

    @property
    def run_name(self):
        return f"count-seed{self.seed}"

    @classmethod
    def add_flags(cls, parser):
        parser.add_argument("--seed", type=command.SEED, default=0)
        parser.add_argument("--rows", type=command.RUN_LENGTH, default=None)

    @classmethod
    def from_flags(cls, flags, budget_name):
        return cls(seed=flags.seed, **command.given(flags, rows="rows"))


class CountRun(ResumableRun):
    """Its run: one row a step, checkpointed by the driver like any other."""

    LENGTH = "rows"

    def __init__(self, config):
        self.config, self.rows, self.wall_seconds = config, [], 0.0

    @property
    def rows_total(self):
        return self.config.rows

    def next_row(self):
        self.rows.append({"row": len(self.rows) + 1, "value": 0.5 * (len(self.rows) + 1) + self.config.seed})
        return self.rows[-1]

    def length(self):
        return {"rows_made": len(self.rows)}


def test_an_experiment_the_driver_has_never_heard_of_runs_resumes_and_is_read_back(tmp_path, monkeypatch):
    # a new suite is one module declaring EXPERIMENT: its config's flags and run name, and its run; no driver code
    import minilib.__main__ as driver
    from minilib.experiments.results import load_runs

    count = command.Experiment("count", CountConfig, CountRun, help="counts")
    monkeypatch.setattr(catalog, "experiments", lambda: {"count": count})
    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
    driver.main([*dirs, "count", "--seed", "2"])
    driver.main([*dirs, "count", "--seed", "2", "--rows", "5"])  # extended from its checkpoint
    (run,) = load_runs("count", "quick", tmp_path / "r")
    assert run.config == CountConfig(seed=2, rows=5) and [r["value"] for r in run.rows] == [2.5, 3.0, 3.5, 4.0, 4.5]
    assert [s["from_row"] for s in run.manifest["sessions"]] == [0, 3] and run.manifest["rows_made"] == 5


def test_a_second_process_on_the_same_results_with_other_checkpoints_is_refused(cli, tmp_path):
    """Two processes with one --results-dir and two --checkpoints-dir would append the same rows twice: the lock
    beside the CSV refuses the second."""
    holder = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "r", tmp_path / "other-checkpoints")
    with holder.lock():
        status, results, err = cli(*RANDOM_RUN)
    assert status == 2 and f"it holds {results.csv.with_suffix('.lock')}" in err and not results.csv.exists()


def test_the_committed_noisy_tv_csv_cut_to_19_of_its_32_rows_is_refused_not_complete(cli, tmp_path):
    """A run committed before manifests recorded their rows and checksum: its manifest's updates count them."""
    committed = ROOT / "data" / "results" / "noisy_tv" / "course"
    copy = tmp_path / "r" / "noisy_tv" / "course"
    copy.mkdir(parents=True)
    for suffix in (".csv", ".json"):
        (copy / f"disagreement-tv-seed0{suffix}").write_bytes((committed / f"disagreement-tv-seed0{suffix}").read_bytes())
    csv_file = copy / "disagreement-tv-seed0.csv"
    csv_file.write_text("".join(csv_file.read_text().splitlines(keepends=True)[:20]))  # the header and 19 rows
    status, _, err = cli("--budget", "course", "noisy_tv", "--reward", "disagreement", "--tv", "--seed", "0")
    assert status == 2 and f"{csv_file} holds 19 rows, but its run ended with 32" in err
    with pytest.raises(RunRefused, match="holds 19 rows, but its run ended with 32"):
        load_runs("noisy_tv", budget="course", results_dir=tmp_path / "r")


def test_a_sweep_takes_a_relative_results_folder_from_where_it_was_started_as_a_single_run_does(tmp_path, monkeypatch):
    started_in = tmp_path / "here"
    started_in.mkdir()
    monkeypatch.chdir(started_in)
    sent = []
    monkeypatch.setattr(sweep, "run_sweep", lambda runs, options, *rest: sent.extend(options) or {})
    main(["--results-dir", "mine", "--checkpoints-dir", "../theirs", "sweep", "smoke"])
    assert f"--results-dir={started_in / 'mine'}" in sent and f"--checkpoints-dir={tmp_path / 'theirs'}" in sent


def test_every_replaced_file_is_synced_to_the_disk_and_so_is_its_folder_and_sessions_record_the_threads(
    cli, tmp_path, monkeypatch
):
    synced, real_fsync = [], os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(Path(os.readlink(f"/proc/self/fd/{fd}"))) or real_fsync(fd))
    _, results, _ = cli(*RANDOM_RUN)
    for path in (results.checkpoint, results.manifest):
        temporaries = [p for p in synced if p.name.startswith(path.name) and p.name.endswith(".tmp")]
        assert temporaries and path.parent in synced  # the file before its rename, the folder after it
    assert results.csv in synced  # each row as it is appended
    session = json.loads(results.manifest.read_text())["sessions"][-1]
    assert session["torch_threads"] == torch.get_num_threads() and session["openmp_waiting"] == minilib.OPENMP_WAITING
    assert session["arithmetic"] == {"cpu_capability": torch.backends.cpu.get_cpu_capability()}  # no layout to choose


def test_importing_minilib_leaves_how_openmp_threads_wait_to_the_caller_and_records_it():
    caller = {key: value for key, value in os.environ.items() if key not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")}
    show = "import os; print(os.environ.get('GOMP_SPINCOUNT'), *minilib.OPENMP_WAITING.values())"

    def said(imports: str, **chosen) -> list[str]:  # what the process's libgomp will read, and what manifests record
        done = subprocess.run(
            [sys.executable, "-c", f"{imports}; {show}"], env=caller | chosen, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        return done.stdout.split()

    assert said("import minilib") == ["None"] * 3  # libgomp's own spin, none set
    assert said("import minilib", GOMP_SPINCOUNT="5", OMP_WAIT_POLICY="PASSIVE") == ["5", "PASSIVE", "5"]


def test_a_ppo_runs_sessions_record_the_layout_and_precision_it_computed_in(tmp_path):
    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
    main([*dirs, "minatar", "--game", "breakout", "--reward", "prediction_error", "--no-sticky"])
    (manifest,) = (tmp_path / "r").rglob("*.json")
    arithmetic = json.loads(manifest.read_text())["sessions"][-1]["arithmetic"]
    # the defaults: channels-last paid on the AVX512 Xeons and is level on an AVX2 EPYC (benchmarks/), bf16 only with AMX
    assert arithmetic == {"cpu_capability": torch.backends.cpu.get_cpu_capability(), "channels_last": True, "bf16": False}


def test_a_committed_tabletop_csv_that_lost_its_last_row_is_refused_by_its_samples(tmp_path):
    """A tabletop run committed before manifests recorded their rows: its last row counts the samples made."""
    committed = ROOT / "data" / "results" / "tabletop" / "course"
    copy = tmp_path / "r" / "tabletop" / "course"
    copy.mkdir(parents=True)
    for suffix in (".csv", ".json"):
        name = f"2d-differentiable-16steps-seed0{suffix}"
        (copy / name).write_bytes((committed / name).read_bytes())
    csv_file = copy / "2d-differentiable-16steps-seed0.csv"
    assert "rows" not in json.loads(csv_file.with_suffix(".json").read_text())
    csv_file.write_text("".join(csv_file.read_text().splitlines(keepends=True)[:-1]))
    with pytest.raises(RunRefused, match="ends at 960 samples, but its run ended at 1000"):
        load_runs("tabletop", budget="course", results_dir=tmp_path / "r")
