"""Each committed notebook's execution time, read from its own record (the cells' execution timestamps, from the
first cell's start to the last cell's end): the times that the engineering page quotes, made by the execution, not typed.

.venv/bin/python benchmarks/notebook_times.py (writes benchmarks/results/notebook_times.json)
"""

import json
from datetime import datetime
from pathlib import Path

from _lib.record import write_results

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def execution_seconds(notebook: Path) -> float:
    """Seconds from the first executed cell's start to the last one's reply, by the notebook's own timestamps."""
    stamps = [
        cell["metadata"]["execution"]
        for cell in json.loads(notebook.read_text())["cells"]
        if cell["cell_type"] == "code" and "execution" in cell["metadata"]
    ]
    if not stamps:
        raise ValueError(f"{notebook} holds no execution record: execute it (make run) first")
    first, last = (
        datetime.fromisoformat(stamps[0]["iopub.execute_input"]),
        datetime.fromisoformat(stamps[-1]["shell.execute_reply"]),
    )
    return (last - first).total_seconds()


def main() -> None:
    times = {notebook.stem: execution_seconds(notebook) for notebook in sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))}
    for name, seconds in times.items():
        minutes, rest = divmod(round(seconds, 1), 60)
        print(f"{name:36s} {int(minutes)} min {rest:4.1f} s")
    write_results(__file__, {"execution_seconds": times}, {"budget": "as committed (course)"})


if __name__ == "__main__":
    main()
