"""A run's rows: a CSV with a header, one row a measurement, that ends on a whole row whatever stops the writer.

A row is written in one piece and taken back if the disk fills during it; the first comes with the header, in a
file renamed into place whole, so that no file holds a header without a row. A process killed while it wrote a row
leaves it without its line end: `cut_torn_row` cuts it on resume (the checkpoint, written after the row, does not
hold it, so it is made again). Every cell reads back as the value that was logged (`typed`).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import os
from pathlib import Path

from minilib.experiments import files
from minilib.experiments.files import RunRefused


def typed(text: str):
    """A CSV cell as the value that was logged: None, a bool, an int, a float or, failing those, the text."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    # most cells are numbers as str() wrote them: these two shortcuts give what the trials below would, without the
    # exception that int() raises on every float
    if text.isascii() and text.removeprefix("-").isdigit():
        return int(text)
    if "." in text:  # never an int
        try:
            return float(text)
        except ValueError:
            return text
    for number in (int, float):
        try:
            return number(text)
        except ValueError:
            pass
    return text


def cell(value) -> str:
    """A value as the CSV holds it."""
    return "" if value is None else str(value)


class RowsFile:
    """The CSV of one run's rows, at `path`."""

    def __init__(self, path: Path):
        self.path = path

    def header(self) -> list[str]:
        if not files.present(self.path):
            return []
        with files.reading(self.path), self.path.open(newline="") as handle:
            return next(csv.reader(handle), [])

    def rows(self) -> list[dict[str, str]]:
        """The CSV's rows; a row with more or fewer cells than the header is refused."""
        if not files.present(self.path):
            return []
        with files.reading(self.path), self.path.open(newline="") as handle:
            rows = list(csv.DictReader(handle, restkey="\0extra", restval="\0missing"))
        for number, row in enumerate(rows, start=1):
            if "\0extra" in row or "\0missing" in row.values():
                raise RunRefused(
                    f"{self.path}: row {number} does not fit the header (a damaged file); "
                    "restore it from git or pass --restart to run it again"
                )
        return rows

    def checksum(self) -> str:
        """The SHA-256 of the CSV's bytes, which the manifest of a complete run records."""
        with files.reading(self.path):
            return hashlib.sha256(self.path.read_bytes()).hexdigest()

    def checksums_of_its_rows(self) -> set[str]:
        """The checksum of the CSV as it is and as it was written (CRLF, the csv module's line end): a checkout or an
        editor that converted its line ends changed no value, and a resume from a checkpoint, which compares the
        parsed values, takes it alike; so does the check of a complete run."""
        with files.reading(self.path):
            data = self.path.read_bytes()
        as_written = data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
        return {hashlib.sha256(data).hexdigest(), hashlib.sha256(as_written).hexdigest()}

    def append(self, row: dict) -> None:
        """Add one row in one write; if the disk fills during it, the file is cut back to where it was, so that it
        still ends on a whole row. The first row comes with the header, in a file that is renamed into place whole
        (`rewrite`): no file holds the header without a row, and a 0-byte CSV (a kill after an older version created
        it, before its first write) is no CSV at all, not one whose header row 1 would be taken for. A run's rows come
        through `ResultsFile.append`, which checks first that the run's lock is still held."""
        if not files.present(self.path) or self.path.stat().st_size == 0:
            self.rewrite([row], list(row))
            return
        text = io.StringIO()
        csv.DictWriter(text, fieldnames=list(row)).writerow(row)
        with files.writing(self.path), self.path.open("ab") as handle:
            whole = handle.tell()
            try:
                handle.write(text.getvalue().encode())
                handle.flush()
                os.fsync(handle.fileno())
            except OSError:
                with contextlib.suppress(OSError):  # if even this fails, the next start cuts the torn row
                    handle.truncate(whole)
                raise

    def cut_torn_row(self) -> None:
        """Cut a last row without its line end: a process killed while it wrote the row (`append` writes the line
        end last)."""
        if not files.present(self.path):
            return
        with files.reading(self.path):
            data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with files.writing(self.path), self.path.open("r+b") as handle:
                handle.truncate(data.rfind(b"\n") + 1)

    def rewrite(self, rows: list[dict], fields: list[str]) -> None:
        """Replace the file, whole, by the header `fields` and `rows`."""
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
        files.replace_whole(self.path, text.getvalue().encode())
