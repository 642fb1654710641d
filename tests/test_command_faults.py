"""Faults of a run's arguments that the command line refuses in one line, exit status 2, before any file is made."""

import pytest

from minilib.__main__ import main


def refused(capsys, tmp_path, *argv) -> str:
    with pytest.raises(SystemExit) as stop:
        main(["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c"), *argv])
    said = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(said) == 1, said
    assert not any(path.is_file() for path in tmp_path.rglob("*")), "a refused run leaves no file"
    return said[0]


TABLETOP = ("tabletop", "--table", "2d", "--method", "random", "--seed", "0")


def test_a_table_too_large_for_this_machines_memory_is_refused_with_what_it_would_need(capsys, tmp_path):
    said = refused(capsys, tmp_path, *TABLETOP, "--size", "100000")
    assert "size 100000 needs at least" in said and "GiB" in said and "give a smaller --size" in said


def test_a_table_smaller_than_the_least_size_is_refused_for_its_size_not_for_the_camera(capsys, tmp_path):
    said = refused(capsys, tmp_path, *TABLETOP, "--size", "1")
    assert "size must be at least" in said and "camera_shift" not in said


@pytest.mark.parametrize(
    "argv, quantity",
    [
        (("tabletop", "--table", "2d", "--method", "reinforce_curiosity", "--seed", "0", "--lr-policy", "1e308"), "loss"),
        (
            ("minatar", "--game", "breakout", "--reward", "disagreement", "--seed", "0", "--differentiable-coef", "1e308"),
            "logits",
        ),
    ],
    ids=["tabletop-lr-policy", "minatar-differentiable-coef"],
)
def test_training_that_diverges_is_one_line_with_the_row_and_the_quantity(capsys, tmp_path, argv, quantity):
    with pytest.raises(SystemExit) as stop:
        main(["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c"), *argv])
    said = capsys.readouterr().err.strip().splitlines()[-1]
    assert stop.value.code == 2 and "training diverged in row 1 of" in said and quantity in said, said
    assert "lower the learning rate or coefficient" in said
