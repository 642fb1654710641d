"""A learner's function drives the live run or measurement after its exercise: in a student copy, a deliberately
wrong answer (a slip its check names) changes what that run prints, against the same cells run with the exercise
not yet attempted (which use the library's function). One kernel runs both at the quick budget (the run that
`test_student_copies` reads too): the cells before the exercise once, then the slip up to the live run's last cell,
then the copy as it is from the exercise on (tests/wrong_answers.py)."""

import re

import nbformat
import pytest
from wrong_answers import WRONG_ANSWERS, live_cells

# a throughput that a cell prints, with the spaces that align it: other on every run, whatever the learner's function did
THROUGHPUT = re.compile(r"\s*[\d.,]+ \w+/s\b")


def printed(notebook, indices: list[int]) -> tuple[str, list[str]]:
    """The text the cells printed, and the lines of it (and any error) that do not say whose function ran, each without
    its throughput: the run's outcome alone. Progress bars (stderr) are left out: their timings differ on every run."""
    outputs = [out for i in indices for out in notebook.cells[i].outputs]
    text = "".join(out.get("text", "") for out in outputs if out.get("name") == "stdout")
    errors = [f"{out['ename']}: {out['evalue']}" for out in outputs if out.get("output_type") == "error"]
    lines = [THROUGHPUT.sub("", line) for line in text.splitlines() if "yours" not in line and "the library's" not in line]
    return text, lines + errors


@pytest.mark.parametrize("name", sorted(WRONG_ANSWERS))
def test_a_wrong_answer_changes_what_the_live_run_after_its_exercise_shows(executed_student_copy, name):
    wrong = WRONG_ANSWERS[name]
    not_yet_copy, slipped = executed_student_copy(name)  # not yet: no traceback, the library's function ran the live cells
    not_yet, not_yet_lines = printed(not_yet_copy, live_cells(not_yet_copy, wrong))
    with_slip, slip_lines = printed(slipped, live_cells(slipped, wrong))
    assert "the library's, until you attempt the exercise" in not_yet, not_yet
    assert "yours, which its check does not pass yet" in with_slip, with_slip
    assert slip_lines != not_yet_lines, (not_yet, with_slip)


def test_two_runs_that_differ_in_their_throughputs_alone_print_the_same_outcome():
    # a right-aligned throughput takes other spaces when its digits change: those spaces are not the run's outcome
    def run_that_printed(text):
        return nbformat.from_dict({"cells": [{"outputs": [{"output_type": "stream", "name": "stdout", "text": text}]}]})

    runs = (
        "[80.]  rate [0.7]      2.1 samples/s\n",
        "[80.]  rate [0.7]   1918.4 samples/s\n",
        "[90.]  rate [0.7]  2.1 samples/s\n",
    )
    outcomes = [printed(run_that_printed(text), [0])[1] for text in runs]
    assert outcomes[0] == outcomes[1] == ["[80.]  rate [0.7]"] != outcomes[2]
