"""The committed notebooks: executed top to bottom in one kernel, with no error output, each with a claim cell."""

import json
import re
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("[0-9][0-9]_*.ipynb"))


def _code_cells(path):
    return [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code" and "".join(c["source"]).strip()]


def test_there_are_notebooks():
    assert NOTEBOOKS, "notebooks/ holds no NN_topic.ipynb"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_notebook_was_executed_in_order(path):
    counts = [c["execution_count"] for c in _code_cells(path)]
    assert None not in counts, f"{path.name} has unexecuted code cells"
    assert counts == list(range(1, len(counts) + 1)), f"{path.name} was not run top to bottom in a fresh kernel: {counts}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_notebook_has_no_error_output(path):
    for cell in _code_cells(path):
        for output in cell.get("outputs", []):
            assert output["output_type"] != "error", f"{path.name}: {output.get('ename')}: {output.get('evalue')}"
            assert not (output.get("name") == "stderr" and "Traceback" in "".join(output.get("text", ""))), path.name


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_notebook_ran_at_the_course_budget_and_asserts_its_claim(path):
    cells = _code_cells(path)
    printed = "".join("".join(o.get("text", "")) for c in cells for o in c.get("outputs", []) if o["output_type"] == "stream")
    assert "budget: course" in printed, f"{path.name} was not committed executed at the course budget"
    assert any("assert " in "".join(c["source"]) for c in cells), f"{path.name} has no claim cell with an assert"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_notebook_prints_no_memory_address(path):
    # an address (`<torch._C.Generator at 0x7f...>`) differs on every run: it breaks output comparison, and says nothing
    for cell in _code_cells(path):
        for output in cell.get("outputs", []):
            shown = "".join(output.get("text", "")) + "".join(output.get("data", {}).get("text/plain", ""))
            assert not re.search(r" at 0x[0-9a-f]{6,}", shown), f"{path.name}: {shown.strip()[:80]}"


MAX_WORDS, MAX_CELL_WORDS = 2000, 300  # a lab's size: its prose read in a sitting, no cell a page long


def _markdown_words(path) -> list[int]:
    return [len("".join(c["source"]).split()) for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "markdown"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_prose_fits_a_lab(path):
    words = _markdown_words(path)
    assert sum(words) <= MAX_WORDS, f"{path.name} has {sum(words)} words of markdown (at most {MAX_WORDS})"
    assert max(words) <= MAX_CELL_WORDS, f"{path.name} has a markdown cell of {max(words)} words (at most {MAX_CELL_WORDS})"


MINUTES = {"a": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8, "nine": 9, "ten": 10}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_the_first_cell_states_the_run_time_the_committed_execution_took(path):
    # the time is the notebook's own record (benchmarks/notebook_times.py), rounded to the minute: a notebook executed
    # anew whose time moved leaves its first cell stale, and fails here
    import sys

    sys.path.insert(0, str(path.parents[1] / "benchmarks"))
    from notebook_times import execution_seconds

    first = "".join(json.loads(path.read_text())["cells"][0]["source"])
    stated = re.search(r"runs in (under a minute|about (\w+) minutes?) on a 2-core laptop CPU", first)
    assert stated, f"{path.name}'s first cell does not say how long it runs at the course budget"
    seconds = execution_seconds(path)
    if stated.group(1) == "under a minute":
        assert seconds < 60, f"{path.name} ran {seconds:.0f} s, not under a minute"
    else:
        assert MINUTES[stated.group(2)] == max(1, round(seconds / 60)), f"{path.name} ran {seconds:.0f} s"
