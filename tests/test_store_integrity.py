"""The results store's integrity, as the issue's faults meet it: files that lost their rows or were copied or edited,
committed runs read back, folders shared or of the wrong kind, manifests that cannot be parsed, line ends, read-only
media. Each fault is refused in one line naming the file (exit status 2), or, where nothing is wrong, simply works."""

import errno
import json
import os
import signal
import subprocess
from pathlib import Path

import pytest
from test_command_line import RANDOM_RUN
from test_disk_faults import refuse_to_open_in

from minilib.__main__ import main
from minilib.experiments import checkpoints
from minilib.experiments.files import RunRefused
from minilib.experiments.results import load_runs
from minilib.experiments.store import RESULTS_DIR, ROOT, ResultsFile


def test_a_complete_manifest_whose_csv_was_deleted_is_refused_by_load_runs_not_skipped(cli, tmp_path):
    _, results, _ = cli(*RANDOM_RUN)
    results.csv.unlink()
    with pytest.raises(RunRefused, match=f"{results.csv} is missing, but {results.manifest} says its run is complete"):
        load_runs("tabletop", "quick", tmp_path / "r")


def committed_runs() -> list[ResultsFile]:
    """The files of every run committed under data/results (<experiment>/<budget>/, or a results folder of its own
    such as scale/ or causes/ above them), by git's list of its CSVs."""
    listed = subprocess.run(["git", "ls-files", "data/results/*.csv"], cwd=ROOT, capture_output=True, text=True, check=True)
    runs = []
    for name in listed.stdout.split():
        *folder, experiment, budget, run = Path(name).relative_to("data/results").parts
        runs.append(ResultsFile(experiment, Path(run).stem, budget, RESULTS_DIR.joinpath(*folder)))
    return runs


def test_every_committed_runs_manifest_records_its_csvs_checksum():
    runs = committed_runs()
    unrecorded = [str(run.manifest) for run in runs if "csv_sha256" not in run.manifest_file.read()]
    assert len(runs) > 400 and not unrecorded, f"{len(unrecorded)} manifests without csv_sha256, e.g. {unrecorded[:3]}"
    assert [run.csv for run in runs if run.manifest_file.read()["csv_sha256"] != run.rows_file.checksum()] == []


def test_an_edited_value_in_a_committed_run_made_before_checksums_is_refused(tmp_path):
    """An Atari run of the first grid: its manifest counts its updates (its rows), and since the backfill its checksum."""
    committed = ResultsFile("atari", "breakout-disagreement-nosticky-seed0", "course")
    copy = ResultsFile("atari", "breakout-disagreement-nosticky-seed0", "course", tmp_path)
    copy.csv.parent.mkdir(parents=True)
    copy.manifest.write_bytes(committed.manifest.read_bytes())
    lines = committed.csv.read_text().splitlines(keepends=True)
    first_cell, rest = lines[1].split(",", 1)
    copy.csv.write_text("".join([lines[0], f"{int(first_cell) + 1},{rest}", *lines[2:]]))  # the same rows, one value edited
    assert json.loads(committed.manifest.read_text())["updates"] == len(lines) - 1  # its rows count as they were
    with pytest.raises(RunRefused, match=f"{copy.csv} is not the file its run ended with"):
        load_runs("atari", results_dir=tmp_path)


def test_a_run_read_again_in_one_process_is_verified_and_read_anew_once_its_files_change_and_is_the_callers_own(tmp_path):
    committed = ResultsFile("atari", "breakout-disagreement-nosticky-seed0", "course")
    copy = ResultsFile("atari", "breakout-disagreement-nosticky-seed0", "course", tmp_path)
    copy.csv.parent.mkdir(parents=True)
    copy.manifest.write_bytes(committed.manifest.read_bytes())
    copy.csv.write_bytes(committed.csv.read_bytes())
    first = load_runs("atari", results_dir=tmp_path)[0]
    first.rows[0]["update"] = -1  # a caller that changes what it was given changes no later reader's rows
    assert load_runs("atari", results_dir=tmp_path)[0].rows[0]["update"] == 1

    lines = committed.csv.read_text().splitlines(keepends=True)
    first_cell, rest = lines[1].split(",", 1)
    copy.csv.write_text("".join([lines[0], f"{int(first_cell) + 1},{rest}", *lines[2:]]))  # the same length: one digit
    with pytest.raises(RunRefused, match=f"{copy.csv} is not the file its run ended with"):
        load_runs("atari", results_dir=tmp_path)  # verified anew: the edit is refused as on a first reading
    manifest = json.loads(copy.manifest.read_text())
    copy.manifest.write_text(json.dumps({**manifest, "csv_sha256": copy.rows_file.checksum()}))  # a run that ended so
    assert load_runs("atari", results_dir=tmp_path)[0].rows[0]["update"] == 2  # its new rows, not those read before


@pytest.mark.parametrize(
    "forge, recorded",
    [
        (lambda manifest, files: manifest.update(seed=1), '"seed" 1'),  # the manifest's own seed, not its config's
        (lambda manifest, files: manifest.update(run="2d-random-1steps-seed1"), "\"run\" '2d-random-1steps-seed1'"),
        (lambda manifest, files: files.rename(files.with_name("course")), "\"budget\" 'quick'"),  # another budget's
    ],
)
def test_a_manifest_that_records_another_run_than_its_file_name_and_folder_is_refused_by_load_runs(
    cli, tmp_path, forge, recorded
):
    _, results, _ = cli(*RANDOM_RUN)
    manifest = json.loads(results.manifest.read_text())
    forge(manifest, results.csv.parent)
    budget = "course" if not results.csv.exists() else "quick"
    folder = tmp_path / "r" / "tabletop" / budget
    (folder / results.manifest.name).write_text(json.dumps(manifest))
    with pytest.raises(
        RunRefused, match=f"{folder / results.manifest.name}: its {recorded} .*not those of its file"
    ) as refused:
        load_runs("tabletop", budget, tmp_path / "r")
    assert len(str(refused.value).splitlines()) == 1


def test_a_fresh_clones_committed_run_made_under_older_defaults_is_kept_with_what_differs_and_what_made_it(tmp_path, capsys):
    """A noisy-TV run committed before forward_init became a setting (it used PyTorch's init, which no flag asks for):
    the refusal says what differs and the command that made it, and offers only what keeps the result."""
    committed = ResultsFile("noisy_tv", "disagreement-tv-seed0", "course")
    copy = ResultsFile("noisy_tv", "disagreement-tv-seed0", "course", tmp_path / "r", tmp_path / "c")
    copy.csv.parent.mkdir(parents=True)
    for part in ("csv", "manifest"):
        getattr(copy, part).write_bytes(getattr(committed, part).read_bytes())
    with pytest.raises(SystemExit) as stop:
        main(["--budget", "course", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
             + ["noisy_tv", "--reward", "disagreement", "--tv", "--seed", "0"])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and len(err.splitlines()) == 1, err
    made_by = json.loads(committed.manifest.read_text())["command"]
    assert "forward_init 'pytorch' made, 'glorot' asked" in err and f"by `{made_by}` at commit " in err
    assert "--restart" not in err and "another --results-dir" in err
    assert (
        copy.csv.read_bytes() == committed.csv.read_bytes() and copy.manifest.read_bytes() == committed.manifest.read_bytes()
    )


def test_a_complete_run_with_its_checkpoint_asked_for_fewer_rows_is_never_pointed_at_restart(cli):
    _, results, _ = cli(*RANDOM_RUN)
    before = results.csv.read_bytes(), results.manifest.read_bytes()
    status, _, err = cli(*RANDOM_RUN, "--samples", "80")
    assert status == 2 and len(err.strip().splitlines()) == 1 and "holds 5 rows already" in err, err
    assert "--restart" not in err and "another --results-dir" in err
    assert (results.csv.read_bytes(), results.manifest.read_bytes()) == before


def test_one_folder_for_the_results_and_the_checkpoints_simply_works(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for samples in ("80", "200"):  # made, then resumed from its checkpoint in the same folder (spelled two ways) and extended
        main(["--budget", "quick", "--results-dir", "both", "--checkpoints-dir", str(tmp_path / "both"), *RANDOM_RUN]
             + ["--samples", samples])  # fmt: skip
    results = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "both", tmp_path / "both")
    assert results.status() == "complete" and len(results.rows()) == 5 and results.checkpoint.exists()
    assert "Traceback" not in capsys.readouterr().err


@pytest.fixture
def no_hang():
    """Fail a test whose run blocks for good (opening a FIFO that no process writes waits for one) instead of hanging."""

    def hung(*_):
        raise TimeoutError("the run blocked")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize("kind", ["FIFO", "folder"])
@pytest.mark.parametrize("part", ["csv", "manifest", "checkpoint", "lock"])
@pytest.mark.parametrize("restart", [[], ["--restart"]])
def test_a_fifo_or_folder_in_a_runs_files_place_is_one_line_naming_it(cli, no_hang, kind, part, restart):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    path = results.run_lock.lock_files[-1] if part == "lock" else getattr(results, part)
    path.unlink(missing_ok=True)
    os.mkfifo(path) if kind == "FIFO" else path.mkdir()
    status, _, err = cli(*restart, *RANDOM_RUN, "--samples", "160")
    refusal = f"python -m minilib: {path} is a {kind}, not a file: move it away, then run the same command again"
    assert status == 2 and err.strip().splitlines() == [refusal]


def test_a_manifest_nested_too_deeply_for_the_parser_is_one_line_naming_it(cli, tmp_path):
    _, results, _ = cli(*RANDOM_RUN)
    results.manifest.write_text('{"a": ' * 200_000 + "1" + "}" * 200_000)
    status, _, err = cli(*RANDOM_RUN)
    assert status == 2 and err.strip().splitlines() == [
        f"python -m minilib: {results.manifest} is nested too deeply to be read (RecursionError); "
        "restore it from git or pass --restart"
    ]
    with pytest.raises(RunRefused, match="is nested too deeply to be read"):
        load_runs("tabletop", "quick", tmp_path / "r")


def test_a_complete_run_on_read_only_media_is_complete_and_nothing_is_written(cli, monkeypatch):
    _, results, _ = cli(*RANDOM_RUN)
    results.checkpoint.unlink()  # as a committed result on a read-only mount
    before = results.csv.read_bytes(), results.manifest.read_bytes()
    for folder in (results.csv.parent, results.checkpoint.parent):
        refuse_to_open_in(monkeypatch, folder, errno.EROFS)
    status, _, err = cli(*RANDOM_RUN)
    assert status is None and "is complete (5 rows); nothing to do" in err
    assert (results.csv.read_bytes(), results.manifest.read_bytes()) == before


@pytest.mark.parametrize("checkpoint", [True, False], ids=["with-checkpoint", "without"])
def test_a_csv_whose_line_ends_were_converted_is_the_same_run_with_or_without_its_checkpoint(cli, tmp_path, checkpoint):
    # the store writes CRLF (the csv module's line end); a checkout with autocrlf, or an editor, may leave LF: no value
    # changed, so a resume (which compares parsed values) and a complete run's check (its checksum) take it alike
    _, results, _ = cli(*RANDOM_RUN, "--samples", "160")
    data = results.csv.read_bytes()
    assert data.count(b"\r\n") == data.count(b"\n") > 0
    results.csv.write_bytes(data.replace(b"\r\n", b"\n"))
    if not checkpoint:
        results.checkpoint.unlink()
    status, results, err = cli(*RANDOM_RUN, "--samples", "160")
    assert status in (None, 0), err
    assert [int(row["samples"]) for row in load_runs("tabletop", "quick", tmp_path / "r")[0].rows] == [40, 80, 120, 160]
    edited = results.csv.read_bytes().replace(b"\n80,", b"\n81,", 1)  # a changed value is still caught, LF or not
    results.csv.write_bytes(edited)
    with pytest.raises(RunRefused, match="is not the file its run ended with|differs from the checkpoint"):
        load_runs("tabletop", "quick", tmp_path / "r")


@pytest.mark.parametrize("how", ["deleted", "replaced"])
def test_a_run_whose_lock_was_deleted_or_replaced_stops_before_its_next_row(tmp_path, how):
    # a lock is a file anyone can delete; a second process would then lock a new one and run the same run beside this
    files = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
    with files.lock():
        files.append({"samples": 40, "interaction_rate": 0.1})
        for lock_file in files.run_lock.lock_files:
            lock_file.unlink()
            if how == "replaced":
                lock_file.write_text("")  # a second process's new lock, under the same name
        with pytest.raises(RunRefused, match=f"was {how} while 2d-random-1steps-seed0 ran"):
            files.append({"samples": 80, "interaction_rate": 0.2})
    assert [row["samples"] for row in files.rows()] == ["40"]
    with files.lock():  # a lock taken anew is held as its own file
        files.append({"samples": 80, "interaction_rate": 0.2})
    assert [row["samples"] for row in files.rows()] == ["40", "80"]


def test_a_checkpoint_of_another_experiment_or_of_no_run_is_one_line_naming_it(cli, tmp_path):
    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    own = checkpoints.load(results.checkpoint)
    main(
        [
            "--budget",
            "quick",
            "--results-dir",
            str(tmp_path / "m"),
            "--checkpoints-dir",
            str(tmp_path / "mc"),
            "minatar",
            "--game",
            "breakout",
            "--reward",
            "prediction_error",
            "--seed",
            "0",
            "--steps",
            "2048",
        ]
    )
    other = next((tmp_path / "mc").rglob("*.pt"))
    for foreign, holds in ((other.read_bytes(), "holds MinAtarRun"), (None, "holds no run")):
        if foreign is None:
            results.checkpoint.write_bytes(checkpoints.save({"state": 42, "rngs": own["rngs"]}))
        else:
            results.checkpoint.write_bytes(foreign)
        status, _, err = cli(*RANDOM_RUN, "--samples", "120")
        said = err.strip().splitlines()
        assert status == 2 and holds in said[-1] and str(results.checkpoint) in said[-1], said
        assert "Traceback" not in err and [int(row["samples"]) for row in results.rows()] == [40, 80]


class _RunsACommand:
    """What a hostile checkpoint holds: unpickled by plain pickle, it runs a shell command."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def test_a_checkpoint_that_would_run_code_is_refused_before_it_is_unpickled(cli, tmp_path):
    import torch

    _, results, _ = cli(*RANDOM_RUN, "--samples", "80")
    marker = tmp_path / "the-command-ran"
    own = checkpoints.load(results.checkpoint)
    torch.save({"state": _RunsACommand(marker), "rngs": own["rngs"]}, results.checkpoint)
    status, _, err = cli(*RANDOM_RUN, "--samples", "120")
    said = err.strip().splitlines()[-1]
    assert status == 2 and not marker.exists() and "Traceback" not in err
    assert f"names {os.system.__module__}.system" in said and str(results.checkpoint) in said
    assert [int(row["samples"]) for row in results.rows()] == [40, 80]


def test_a_checkpoint_may_name_what_a_run_holds_and_nothing_its_modules_import():
    import torch

    from minilib.ppo import PPOTrainer

    assert checkpoints.permitted("minilib.ppo.PPOTrainer") is PPOTrainer
    assert checkpoints.permitted("torch.nn.modules.linear.Linear") is torch.nn.Linear
    for name in (
        "posix.system",
        "builtins.eval",
        "minilib.experiments.minatar.load_runs",  # imported there from the results store, which writes files
        "minilib.experiments.store.ResultsFile",
        "minilib.ppo.torch.load",  # reached through a module the run-state module imports
        "minilib.ppo.no_such_name",
        "torch.load",
    ):
        assert checkpoints.permitted(name) is None, name


def test_a_checkpoint_of_an_earlier_minilib_is_one_line_saying_so_and_a_finished_run_stays(cli, tmp_path):
    import torch

    learning = ["tabletop", "--table", "2d", "--method", "reinforce_plain", "--samples", "80"]  # a run with an optimizer
    cli(*learning)
    results = ResultsFile("tabletop", "2d-reinforce_plain-lr0.01-1steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
    before = results.csv.read_bytes()
    torch.save(checkpoints.load(results.checkpoint), results.checkpoint)  # pickled as minilib's were before
    status, _, err = cli(*learning)
    said = err.strip().splitlines()[-1]
    assert status == 2 and "written by an earlier minilib" in said and str(results.checkpoint) in said
    assert results.csv.read_bytes() == before and results.status() == "complete"
    results.checkpoint.unlink()  # as the line says: the finished run is kept
    status, _, err = cli(*learning)
    assert status is None and "is complete" in err and results.csv.read_bytes() == before


@pytest.mark.parametrize(
    "text, value",
    [("", None), ("True", True), ("False", False), ("0", 0), ("-12", -12), ("007", 7), ("1_000", 1000), (" 1", 1),
     ("+1", 1), ("1.5", 1.5), ("-0.0", -0.0), ("1.", 1.0), ("1e-05", 1e-05), ("2E+3", 2000.0), ("nan", float("nan")),
     ("inf", float("inf")), ("-inf", float("-inf")), ("text", "text"), ("\u00b2", "\u00b2"), ("1.2.3", "1.2.3"),
     ("--1", "--1"), ("-", "-"), (".", ".")],
)  # fmt: skip
def test_a_csv_cell_is_typed_as_an_int_else_a_float_else_its_text_as_python_reads_them(text, value):
    from minilib.experiments.rows_file import typed

    assert type(typed(text)) is type(value) and repr(typed(text)) == repr(value)
