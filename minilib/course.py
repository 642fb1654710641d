"""The course's two copies of each notebook: the teacher's (notebooks/, every solution in) and the student's, which
`make student` writes with nbgrader (each solution replaced by a stub, every output cleared).

A passage that must differ between the copies (what the copy is, where its answers are) is written in the
teacher's copy as

    <!-- teacher copy -->the teacher's words<!-- student copy: the student's words -->

which renders as the teacher's words, the student's being an HTML comment; `student_text` keeps the student's alone,
and `python -m minilib.course <folder>` applies it to every notebook nbgrader wrote there.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat

COPY_PASSAGE = re.compile(r"<!-- teacher copy -->.*?<!-- student copy: (.*?) -->", re.DOTALL)


def student_text(markdown: str) -> str:
    """`markdown` as the student's copy says it: each passage's teacher words replaced by its student words."""
    return COPY_PASSAGE.sub(lambda passage: passage.group(1), markdown)


def make_student_copies(folder: Path) -> None:
    """Rewrite each notebook in `folder` (nbgrader's student copies) that holds a passage with `student_text`."""
    for path in sorted(Path(folder).glob("*.ipynb")):
        notebook = nbformat.read(path, as_version=4)
        passages = [cell for cell in notebook.cells if cell.cell_type == "markdown" and COPY_PASSAGE.search(cell.source)]
        for cell in passages:
            cell.source = student_text(cell.source)
        if passages:
            nbformat.write(notebook, path)


if __name__ == "__main__":
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_dir():
        sys.exit("usage: python -m minilib.course <folder of student notebooks>")
    make_student_copies(Path(sys.argv[1]))
