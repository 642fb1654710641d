import fcntl
import os
import subprocess
from functools import partial
from pathlib import Path

import nbformat
import numpy as np
import pytest
import torch
from nbclient import NotebookClient
from wrong_answers import WRONG_ANSWERS, executed_with_the_slip_first

from minilib.__main__ import main
from minilib.experiments.store import ResultsFile

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def mnist():
    from minilib.data import load_mnist

    return load_mnist()


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def student_dir(tmp_path_factory):
    """The student copies, as `make student` writes them with nbgrader: those that `make test` made before the tests
    (the folder TEST_STUDENT_COPIES names), or else made once for all xdist workers, by the first that asks, under the
    session's temporary folder (which holds each worker's); the others wait on its lock."""
    if os.environ.get("TEST_STUDENT_COPIES"):
        return Path(os.environ["TEST_STUDENT_COPIES"])
    shared = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = shared.parent
    made, course, complete = shared / "student", shared / "nbgrader", shared / "student-copies-made"
    with (shared / "student-copies.lock").open("a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not complete.exists():
            subprocess.run(
                ["make", "--no-print-directory", "student", f"STUDENT_DIR={made}", f"STUDENT_COURSE={course}"],
                cwd=Path(__file__).resolve().parents[1],
                check=True,
                capture_output=True,
            )
            complete.touch()
    return made


QUICK_KERNEL = {"MINILIB_BUDGET": "quick", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}  # a kernel inherits them


def execute_notebook(notebook, folder: Path, allow_errors: bool = False):
    """Execute `notebook` (an nbformat node, in place) at the quick budget, as from `folder`; return it."""
    with pytest.MonkeyPatch.context() as patch:
        for variable, value in QUICK_KERNEL.items():
            patch.setenv(variable, value)
        NotebookClient(
            notebook,
            timeout=600,
            kernel_name="python3",
            allow_errors=allow_errors,
            resources={"metadata": {"path": str(folder)}},
        ).execute()
    return notebook


@pytest.fixture(scope="session")
def executed_student_copy(student_dir):
    """name -> the student copy `name` (no .ipynb) executed at the quick budget: (the copy as it is, executed through
    with no exercise attempted; the copy with its exercise's wrong answer (tests/wrong_answers.py), executed up to its
    live run's last cell, or None where none is written). Once a worker, in one kernel for both, for each test that
    reads it (`pytest_collection_modifyitems` keeps those tests on one worker)."""
    executed = {}

    def execute(name: str):
        if name not in executed:
            student = nbformat.read(student_dir / f"{name}.ipynb", as_version=4)
            if name in WRONG_ANSWERS:
                run = partial(execute_notebook, folder=student_dir)
                not_yet, slipped = executed_with_the_slip_first(student, WRONG_ANSWERS[name], run)
            else:
                not_yet, slipped = execute_notebook(student, student_dir), None
            errors = [out for cell in not_yet.cells for out in cell.get("outputs", []) if out.output_type == "error"]
            assert not errors, f"{name}, as it is: {errors[0].ename}: {errors[0].evalue}"
            executed[name] = not_yet, slipped
        return executed[name]

    return execute


def pytest_collection_modifyitems(items):
    """The tests that share a costly fixture run on one worker (`pytest --dist loadgroup`; xdist reads the marks after
    this hook), which makes it once for them all: each executed student copy (by the test's parameter `name`), and
    test_sweep's Ray head. So do a notebook's cells under nbval, in their order: one kernel runs them all."""
    for item in items:
        uses = getattr(item, "fixturenames", ())
        if item.path.suffix == ".ipynb":
            item.add_marker(pytest.mark.xdist_group(f"notebook-{item.path.stem}"))
        elif "executed_student_copy" in uses:
            item.add_marker(pytest.mark.xdist_group(f"student-{item.callspec.params['name']}"))
        elif "ray_head" in uses:
            item.add_marker(pytest.mark.xdist_group("ray-head"))


@pytest.fixture
def cli(tmp_path, capsys):
    """main() at the quick budget in tmp_path: returns (exit status or None, the files, stderr)."""
    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]

    def run(*argv):
        status = None
        try:
            main([*dirs, *argv])
        except SystemExit as stop:
            status = stop.code
        results = ResultsFile("tabletop", "2d-random-1steps-seed0", "quick", tmp_path / "r", tmp_path / "c")
        return status, results, capsys.readouterr().err

    return run
