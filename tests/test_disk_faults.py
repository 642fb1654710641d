"""Faults of the disk, as a run meets them: a disk that fills while a row, a checkpoint or a manifest is written, a
process's file-size limit, a torn last row, folders that cannot be written. Each ends with one line naming the file
and exit status 2 and leaves every file whole; the same command then resumes: with the rows of an unbroken run (a
PPO run resumes bit for bit), or, on the tabletop, with the rows its checkpoint held and new tables from there
(`TabletopRun.RESUMED`)."""

import errno
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from minilib.__main__ import main
from minilib.experiments import checkpoints, tabletop
from minilib.experiments.store import ResultsFile

ROOT = Path(__file__).resolve().parents[1]
RANDOM_RUN = ["tabletop", "--table", "2d", "--method", "random"]  # 5 rows at the quick budget, in well under a second


def run_in(capsys, where: Path, *argv):
    """main() at the quick budget with results and checkpoints under `where`: (exit status or None, files, stderr)."""
    status = None
    try:
        main(["--budget", "quick", "--results-dir", str(where / "r"), "--checkpoints-dir", str(where / "c"), *argv])
    except SystemExit as stop:
        status = stop.code
    return (
        status,
        ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", where / "r", where / "c"),
        capsys.readouterr().err,
    )


SPEEDS = ("samples_per_second", "steps_per_second", "reward_module_share")  # they differ from one process to the next


def measured(results: ResultsFile) -> list[dict]:
    """The rows without their speeds."""
    return [{k: v for k, v in row.items() if k not in SPEEDS} for row in results.rows()]


def last_line(err: str) -> str:
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


def fill_disk_at(monkeypatch, is_target, nth: int):
    """The disk fills during the `nth` write to a file opened for writing whose path `is_target(path)`: half of
    the bytes land, then the write fails with ENOSPC (as write(2) on a full disk: a short write, then the error)."""
    real_open, seen = Path.open, []

    class Filling:
        def __init__(self, handle):
            self.handle = handle

        def write(self, data):
            seen.append(len(data))
            if len(seen) == nth:
                self.handle.write(data[: len(data) // 2])
                self.handle.flush()
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return self.handle.write(data)

        def __getattr__(self, name):
            return getattr(self.handle, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return self.handle.__exit__(*exc)

    def opening(self, mode="r", *args, **kwargs):
        handle = real_open(self, mode, *args, **kwargs)
        return Filling(handle) if ("a" in mode or "w" in mode) and is_target(self) else handle

    monkeypatch.setattr(Path, "open", opening)


@pytest.mark.parametrize(
    "part, nth, rows_left, checkpoint_rows",
    [
        ("csv", 3, 2, 2),  # the third row: the file is cut back to the two whole rows before it
        ("checkpoint", 4, 3, 2),  # row 3's checkpoint (the first is row 0's): row 3 is written, the last checkpoint holds 2
        # row 1's: the files a process killed between its first row and that row's checkpoint leaves behind
        ("checkpoint", 2, 1, 0),
        ("manifest", 2, 5, 5),  # the manifest that says "complete": every row is written, the run is not yet complete
    ],
)
def test_a_disk_full_during_a_write_is_one_line_leaves_whole_files_and_the_same_command_resumes(
    capsys, tmp_path, monkeypatch, part, nth, rows_left, checkpoint_rows
):
    _, unbroken, _ = run_in(capsys, tmp_path / "unbroken", *RANDOM_RUN)
    results = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
    target = {"csv": results.csv, "checkpoint": results.checkpoint, "manifest": results.manifest}[part]
    with monkeypatch.context() as patched:
        fill_disk_at(patched, lambda path: path.name.startswith(target.name), nth)
        status, results, err = run_in(capsys, tmp_path, *RANDOM_RUN)
    assert status == 2
    assert last_line(err) == (
        f"python -m minilib: no space left writing {target} (No space left on device); "
        "free space and run the same command to resume"
    )
    assert results.csv.read_bytes().endswith(b"\n") and len(results.rows()) == rows_left
    assert results.status() == "running" and not list(results.checkpoint.parent.glob("*.tmp"))
    saved = checkpoints.load(results.checkpoint)["state"]  # the last checkpoint is whole
    assert saved.rows_done == checkpoint_rows
    status, results, err = run_in(capsys, tmp_path, *RANDOM_RUN)
    assert status is None and results.status() == "complete" and len(results.rows()) == 5
    assert measured(results)[:checkpoint_rows] == measured(unbroken)[:checkpoint_rows]


def test_a_ppo_run_whose_disk_filled_mid_row_resumes_to_the_rows_of_an_unbroken_run(capsys, tmp_path, monkeypatch):
    maze = ["noisy_tv", "--reward", "prediction_error", "--tv", "--seed", "0", "--steps", "4096"]  # 8 rows at quick
    _, unbroken, _ = run_in(capsys, tmp_path / "unbroken", *maze)
    unbroken = ResultsFile("noisy_tv", "prediction_error-tv-seed0", "quick", tmp_path / "unbroken" / "r")
    results = ResultsFile("noisy_tv", "prediction_error-tv-seed0", "quick", tmp_path / "r", tmp_path / "c")
    with monkeypatch.context() as patched:
        fill_disk_at(patched, lambda path: path == results.csv, 4)  # row 5: row 1 goes in with the header, renamed
        status, _, err = run_in(capsys, tmp_path, *maze)
    assert status == 2 and "no space left writing" in last_line(err) and len(results.rows()) == 4
    status, _, _ = run_in(capsys, tmp_path, *maze)
    assert status is None and results.status() == "complete" and measured(results) == measured(unbroken)


def test_a_process_file_size_limit_is_one_line_and_the_same_command_resumes(capsys, tmp_path):
    """The operating system's own refusal (EFBIG under RLIMIT_FSIZE, with SIGXFSZ ignored, as a full disk's
    ENOSPC), in a process of its own: the checkpoint (16 kB) does not fit under a 4 kB limit."""

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    command = [sys.executable, "-m", "minilib", "--budget", "quick", "--results-dir", str(tmp_path / "r")]
    command += ["--checkpoints-dir", str(tmp_path / "c"), *RANDOM_RUN]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, preexec_fn=limited, timeout=120)
    checkpoint = tmp_path / "c" / "tabletop" / "quick" / "2d-random-1steps-seed0.pt"
    assert done.returncode == 2
    assert last_line(done.stderr) == (
        f"python -m minilib: no space left writing {checkpoint} (File too large); "
        "free space and run the same command to resume"
    )
    status, results, _ = run_in(capsys, tmp_path, *RANDOM_RUN)
    _, unbroken, _ = run_in(capsys, tmp_path / "unbroken", *RANDOM_RUN)
    assert status is None and results.status() == "complete" and measured(results) == measured(unbroken)  # from its start


def test_a_torn_last_row_of_a_killed_process_is_cut_and_made_again(capsys, tmp_path):
    _, unbroken, _ = run_in(capsys, tmp_path / "unbroken", *RANDOM_RUN, "--samples", "120")
    run_in(capsys, tmp_path, *RANDOM_RUN, "--samples", "80")
    results = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
    results.manifest_file.write(status="running")  # as while the extension to 120 samples makes its third row
    with results.csv.open("a") as handle:
        handle.write("120,0.0")  # killed while it wrote the row: no line end
    status, results, _ = run_in(capsys, tmp_path, *RANDOM_RUN, "--samples", "120")
    assert status is None and len(results.rows()) == 3 and measured(results)[:2] == measured(unbroken)[:2]


def refuse_to_open_in(monkeypatch, folder: Path, code: int):
    """os.open of a file in `folder` fails with `code`, as on a read-only file system (a test run as root writes
    through a folder's permissions, so the refusal is injected where the run first opens a file there)."""
    real_open = os.open

    def opening(path, *args, **kwargs):
        if Path(path).parent == folder:
            raise OSError(code, os.strerror(code), str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", opening)


@pytest.mark.parametrize(
    "where, hint",
    [
        ("read-only results", "it is read-only to this process"),
        ("read-only checkpoints", "it is read-only to this process"),
        ("results dir is a file", "a part of the path is a file where a folder belongs"),
        ("name too long", "a name in it is too long for the file system"),
    ],
)
def test_a_folder_that_cannot_be_written_is_one_line_naming_it_before_the_run_is_built(
    capsys, tmp_path, monkeypatch, where, hint
):
    results_dir, checkpoints_dir = tmp_path / "r", tmp_path / "c"
    folders = {"results": results_dir / "tabletop" / "quick", "checkpoints": checkpoints_dir / "tabletop" / "quick"}
    if where.startswith("read-only"):
        named = folders[where.split()[1]]
        named.mkdir(parents=True)
        refuse_to_open_in(monkeypatch, named, errno.EROFS)
    elif where == "results dir is a file":
        results_dir.write_text("a file\n")
        named = folders["results"]
    else:
        results_dir = tmp_path / ("n" * 300)
        named = results_dir / "tabletop" / "quick"

    def never_built(self, config):
        raise AssertionError("the run was built before its folders were tried")

    monkeypatch.setattr(tabletop.TabletopRun, "__init__", never_built)
    status = None
    try:
        main(["--budget", "quick", "--results-dir", str(results_dir), "--checkpoints-dir", str(checkpoints_dir), *RANDOM_RUN])
    except SystemExit as stop:
        status = stop.code
    line = last_line(capsys.readouterr().err)
    assert status == 2 and line.startswith("python -m minilib: cannot write ") and hint in line
    assert str(named) in line


@pytest.mark.parametrize("left", ["as the failed write left it", "a 0-byte CSV, as a kill right after its creation left it"])
def test_a_disk_full_at_the_first_row_leaves_no_csv_that_reads_as_one_with_rows(capsys, tmp_path, monkeypatch, left):
    """The header and the first row are one write: no file that holds the one without the other, nor an empty file
    that the next start would append row 1 to as if it were the header."""
    results = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
    with monkeypatch.context() as patched:
        fill_disk_at(patched, lambda path: path.name.startswith(results.csv.name), 1)
        status, results, err = run_in(capsys, tmp_path, *RANDOM_RUN)
    assert status == 2 and last_line(err).startswith(f"python -m minilib: no space left writing {results.csv}")
    if left.startswith("a 0-byte CSV"):
        results.csv.unlink(missing_ok=True)
        results.csv.touch()
    else:
        assert not results.csv.exists() and not list(results.csv.parent.glob("*.tmp"))
    status, results, _ = run_in(capsys, tmp_path, *RANDOM_RUN)
    _, unbroken, _ = run_in(capsys, tmp_path / "unbroken", *RANDOM_RUN)
    assert status is None and results.status() == "complete"
    assert results.rows_file.header() == unbroken.rows_file.header() and measured(results) == measured(unbroken)
