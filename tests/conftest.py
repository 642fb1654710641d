import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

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
    """The student copies, as `make student` writes them with nbgrader."""
    made, course = tmp_path_factory.mktemp("student"), tmp_path_factory.mktemp("nbgrader")
    subprocess.run(
        ["make", "--no-print-directory", "student", f"STUDENT_DIR={made}", f"STUDENT_COURSE={course}"],
        cwd=Path(__file__).resolve().parents[1],
        check=True,
        capture_output=True,
    )
    return made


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
