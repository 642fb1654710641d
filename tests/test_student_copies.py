"""The student copies that `make student` writes with nbgrader: no solution left in them, and at the quick budget
every exercise's check answers "not attempted yet" (no traceback) while every other cell runs."""

import json
import re
from pathlib import Path

import nbformat
import pytest

from minilib.checks import VERDICTS

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted(p.name for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))


def solutions(notebook: dict) -> list[tuple[int, str, str]]:
    """(index, cell type, source) of each cell that nbgrader marks as a solution."""
    return [
        (i, cell["cell_type"], "".join(cell["source"]))
        for i, cell in enumerate(notebook["cells"])
        if cell["metadata"].get("nbgrader", {}).get("solution")
    ]


@pytest.mark.parametrize("name", [Path(name).stem for name in NOTEBOOKS])
def test_a_student_copy_holds_no_solution_and_its_checks_say_not_yet(student_dir, executed_student_copy, name):
    teacher = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text())
    student = nbformat.read(student_dir / f"{name}.ipynb", as_version=4)
    assert solutions(teacher), f"{name} marks no exercise's solution for nbgrader"
    for i, kind, source in solutions(teacher):
        copied = "".join(student.cells[i].source)
        if kind == "code":
            answer = source.split("### BEGIN SOLUTION")[1].split("### END SOLUTION")[0].strip()
            assert answer not in copied and "raise NotImplementedError()" in copied, (name, i)
        else:
            assert source.strip() not in copied and "Your answer here" in copied, (name, i)
    assert not any(cell.get("outputs") for cell in student.cells if cell.cell_type == "code")  # outputs cleared

    student = executed_student_copy(name)[0]  # no traceback: every cell ran through
    for i, kind, _ in solutions(teacher):
        if kind == "code":  # its check: in the exercise's cell, or the first cell after it that calls one
            check = next(k for k in range(i, len(student.cells)) if "checks.check_" in "".join(student.cells[k].source))
            said = "".join(out.get("text", "") for out in student.cells[check].outputs)
            assert "TRY AGAIN: Not attempted yet" in said, (name, check, said)


def test_a_passage_of_the_copies_reads_as_the_teachers_there_and_as_the_students_in_theirs():
    from minilib.course import student_text

    teacher = "Intro. <!-- teacher copy -->Solutions are in.<!-- student copy: Stubs\nare in. --> Next."
    assert student_text(teacher) == "Intro. Stubs\nare in. Next."
    assert student_text("no passage here") == "no passage here"


def test_each_copy_says_what_it_is(student_dir):
    first = "notebooks/01_noisy_mnist.ipynb"
    teacher = "".join(json.loads((ROOT / first).read_text())["cells"][1]["source"])
    student = "".join(json.loads((student_dir / Path(first).name).read_text())["cells"][1]["source"])
    assert "This is the teacher's copy" in teacher.split("<!--")[1]  # the words a reader of the teacher's copy sees
    assert "This is the student's copy" in student and "teacher's copy" not in student and "<!--" not in student


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_no_assert_or_print_after_an_exercise_gives_its_answer_away_in_the_student_copy(student_dir, name):
    # a claim cell's expected verdicts are nbgrader's hidden tests: in the teacher's copy, not in the student's
    teacher = json.loads((ROOT / "notebooks" / name).read_text())["cells"]
    student = json.loads((student_dir / name).read_text())["cells"]
    for i, kind, source in solutions({"cells": teacher}):
        if kind != "code":
            continue
        answer = source.split("### BEGIN SOLUTION")[1].split("### END SOLUTION")[0]
        for literal in re.findall(r'return\s+("[^"]+")', answer):  # an answer that is a word: a verdict, a reward
            for k, cell in enumerate(student[i + 1 :], start=i + 1):
                if cell["cell_type"] != "code":
                    continue
                stated = [
                    line
                    for line in "".join(cell["source"]).split("\n")
                    if literal.strip('"') in line
                    and ("assert" in line or "print(" in line)
                    and not all(verdict in line for verdict in VERDICTS)  # a legend of every verdict states none
                ]
                assert not stated, (name, k, stated)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_every_notebook_is_a_lab_of_at_least_two_checked_exercises(name):
    cells = json.loads((ROOT / "notebooks" / name).read_text())["cells"]
    checked = [
        i
        for i, kind, source in solutions({"cells": cells})
        if kind == "code" and "checks.check_" in "".join(cells[i]["source"]) + "".join(cells[i + 1]["source"])
    ]
    assert len(checked) >= 2, (name, checked)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_each_written_why_has_an_explanation_that_a_passing_check_shows(name, capsys):
    # a student copy stubs the written "why" answers; the learner reaches the course's explanation through the check
    from minilib import checks
    from minilib.explanations import WHY

    cells = json.loads((ROOT / "notebooks" / name).read_text())["cells"]
    for i, cell in enumerate(cells):
        grade_id = cell["metadata"].get("nbgrader", {}).get("grade_id", "")
        if cell["cell_type"] != "markdown" or not grade_id.endswith("_why"):
            continue
        exercise = grade_id.removesuffix("_why")
        above = "".join(next(c for c in reversed(cells[:i]) if c["cell_type"] == "code")["source"])
        assert exercise in WHY, (name, exercise)
        assert f'why="{exercise}"' in above or f'why="{exercise}"' in Path(checks.__file__).read_text(), (name, exercise)
        assert WHY[exercise] not in "".join(cell["source"])  # not a second copy of it in the cell the student's lacks


def test_a_passing_check_shows_its_explanation_and_a_failing_one_does_not(monkeypatch):
    from minilib import checks
    from minilib.explanations import WHY

    shown = []
    monkeypatch.setattr(checks, "display", lambda markdown: shown.append(markdown.data))
    checks.check_irreducible_error(lambda n, d: 0.0)
    assert shown == []
    checks.check_irreducible_error(lambda n, d: (1 - 1 / n) / d)
    assert len(shown) == 1 and WHY["irreducible_error"] in shown[0]
