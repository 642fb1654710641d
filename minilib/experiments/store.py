"""The results store of long runs: a CSV of rows, a JSON manifest beside it, and a checkpoint to resume from.

Layout: data/results/<experiment>/<budget>/<run>.csv and <run>.json; data/checkpoints/<experiment>/<budget>/
<run>.pt, and <run>.lock while a process runs it. After every row the checkpoint is replaced atomically (a
temporary file per process, then a rename). On resume the CSV's rows must be those the checkpoint holds
(one more is cut: a row written just before a stop), or the run is refused, naming the file and the
mismatch; no row is deleted or overwritten except by an explicit `restart()`.

Faults of the disk end a run with one line naming the file (`RunRefused`, exit status 2), never half a row: the
folders are tried before the run is built (read-only, a file where a folder belongs, a name too long), a row
is written in one piece and taken back if the disk fills during it (the first, with the header, renamed into
place whole), a torn last row that a killed process left is cut on resume and made again, and a full disk
during a checkpoint leaves the last one in place.

Checkpoints pickle whole runs (trainer, reward module, envs) and are loaded by torch's weights-only unpickler
(`checkpoints`): one naming a class or function that no run holds is refused unread, so it cannot run code.

The store's neighbours: the disk's faults as one line each (`files`), the settings a manifest records
(`settings`), the checkpoint's format (`checkpoints`), and the finished runs read back (`finished.read_runs`).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import hashlib
import io
import json
import os
import platform
import random
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import torch

from minilib.experiments import checkpoints, files, settings
from minilib.experiments.files import RunRefused

ROOT = Path(__file__).resolve().parents[2]
RESULTS_DIR = ROOT / "data" / "results"
CHECKPOINTS_DIR = ROOT / "data" / "checkpoints"


def git_commit() -> str:
    """HEAD's hash, with "-dirty" when minilib/ differs from it (the code that runs is not exactly HEAD's)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "status", "--porcelain", "--", "minilib"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if changed.strip() else "")


def versions() -> dict[str, str]:
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
    }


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


_JSON_KINDS = {dict: "an object", list: "an array", str: "a string", bool: "true or false", type(None): "null"}


def _format(value) -> str:
    """A value as the CSV holds it."""
    return "" if value is None else str(value)


class ResultsFile:
    """One run's CSV, manifest, checkpoint and lock."""

    def __init__(
        self, experiment: str, run: str, budget: str, results_dir: Path | None = None, checkpoints_dir: Path | None = None
    ):
        self.csv = Path(results_dir or RESULTS_DIR) / experiment / budget / f"{run}.csv"
        self.manifest = self.csv.with_suffix(".json")
        self.checkpoint = Path(checkpoints_dir or CHECKPOINTS_DIR) / experiment / budget / f"{run}.pt"
        # one beside the results, one beside the checkpoint: two processes on one run are refused whichever they share;
        # one lock where both are in one folder, however it is spelled (a second flock of the same file, through another
        # descriptor, would refuse this very process)
        beside_results, beside_checkpoint = self.csv.with_suffix(".lock"), self.checkpoint.with_suffix(".lock")
        one_folder = beside_results.resolve() == beside_checkpoint.resolve()
        self.lock_files = (beside_results,) if one_folder else (beside_results, beside_checkpoint)
        self._held: dict[Path, tuple[int, int]] = {}  # each lock file this process holds: the file it locked

    def check_writable(self) -> None:
        """Make the run's two folders and try each file name it will write (its temporaries, the longest), refusing
        with one line (`files.writing`) a folder this process cannot write: before the run is built or a step spent."""
        for folder, paths in ((self.csv.parent, (self.csv, self.manifest)), (self.checkpoint.parent, (self.checkpoint,))):
            with files.writing(folder):
                folder.mkdir(parents=True, exist_ok=True)
            for path in paths:
                trial = self._temporary(path)
                with files.writing(trial):
                    os.close(os.open(trial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC))
                    trial.unlink()

    @contextlib.contextmanager
    def lock(self):
        """Hold the run's exclusive locks while the block runs: a second process on the same results or the same
        checkpoint is refused (with other --checkpoints-dir it would append the same rows again). Once they are
        held, the temporary files of this run that a killed process left behind are deleted: only the process
        holding the locks writes them, so none of them is being written."""
        self.check_writable()
        for path in (self.csv, self.manifest, self.checkpoint, *self.lock_files):  # before any is opened or deleted
            files.present(path)
        with contextlib.ExitStack() as held:
            for lock_file in self.lock_files:
                with files.writing(lock_file):
                    handle = held.enter_context(lock_file.open("w"))
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise RunRefused(
                        f"{self.csv.stem} is being run by another process (it holds {lock_file}); "
                        "wait for it, or stop it and run this command again"
                    ) from None
                held.callback(self._held.pop, lock_file)
                self._held[lock_file] = files.identity(os.fstat(handle.fileno()))
            for path in (self.csv, self.manifest, self.checkpoint):
                for left_behind in path.parent.glob(f"{path.name}.*.tmp"):
                    left_behind.unlink()
            yield

    def header(self) -> list[str]:
        if not files.present(self.csv):
            return []
        with files.reading(self.csv), self.csv.open(newline="") as handle:
            return next(csv.reader(handle), [])

    def rows(self) -> list[dict[str, str]]:
        """The CSV's rows; a row with more or fewer cells than the header is refused."""
        if not files.present(self.csv):
            return []
        with files.reading(self.csv), self.csv.open(newline="") as handle:
            rows = list(csv.DictReader(handle, restkey="\0extra", restval="\0missing"))
        for number, row in enumerate(rows, start=1):
            if "\0extra" in row or "\0missing" in row.values():
                raise RunRefused(
                    f"{self.csv}: row {number} does not fit the header (a damaged file); "
                    "restore it from git or pass --restart to run it again"
                )
        return rows

    def read_manifest(self) -> dict:
        """The manifest: a JSON object whose `config` (where present) is an object and `sessions` a list."""
        if not files.present(self.manifest):
            return {}
        with files.reading(self.manifest):
            text = self.manifest.read_text()
        try:
            manifest = json.loads(text)
        except json.JSONDecodeError as error:
            raise RunRefused(f"{self.manifest} is not valid JSON ({error}); restore it from git or pass --restart") from None
        except RecursionError:  # valid JSON, nested deeper than the parser's recursion goes: no manifest the store wrote
            raise RunRefused(
                f"{self.manifest} is nested too deeply to be read (RecursionError); restore it from git or pass --restart"
            ) from None
        expected = {"the manifest": (manifest, dict)}
        if isinstance(manifest, dict):
            expected |= {
                f'its "{name}"': (manifest[name], kind)
                for name, kind in (("config", dict), ("sessions", list))
                if name in manifest
            }
        for what, (value, kind) in expected.items():
            if not isinstance(value, kind):
                raise RunRefused(
                    f"{self.manifest}: {what} is {_JSON_KINDS.get(type(value), 'a number')} where {_JSON_KINDS[kind]} "
                    "belongs; restore it from git or pass --restart"
                )
        return manifest

    def checksum(self) -> str:
        """The SHA-256 of the CSV's bytes, which the manifest of a complete run records."""
        with files.reading(self.csv):
            return hashlib.sha256(self.csv.read_bytes()).hexdigest()

    def fingerprint(self) -> str:
        """The SHA-256 of the manifest's and the CSV's bytes together (of a file not there, a mark of its own): the
        same while neither file changes."""
        digest = hashlib.sha256()
        for path in (self.manifest, self.csv):
            if not files.present(path):
                digest.update(b"absent")
                continue
            with files.reading(path):
                data = path.read_bytes()
            digest.update(len(data).to_bytes(8, "little") + data)
        return digest.hexdigest()

    def checksums_of_its_rows(self) -> set[str]:
        """The checksum of the CSV as it is and as the store wrote it (CRLF, the csv module's line end): a checkout or
        an editor that converted its line ends changed no value, and a resume from a checkpoint, which compares the
        parsed values, takes it alike; so does the check of a complete run."""
        with files.reading(self.csv):
            data = self.csv.read_bytes()
        as_written = data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
        return {hashlib.sha256(data).hexdigest(), hashlib.sha256(as_written).hexdigest()}

    def verify_complete(self) -> None:
        """Refuse, naming the file, a complete run's CSV that is not what the run ended with: fewer or more rows than
        its manifest records, or other bytes than its checksum (recorded since the checksum was added), or none."""
        manifest, rows = self.read_manifest(), self.rows()
        if not rows:
            raise RunRefused(
                f"{self.csv} {'holds no row' if files.present(self.csv) else 'is missing'}, but {self.manifest} says its run "
                f"is complete: restore it from git (git checkout -- {self.csv}), or pass --restart to make the run anew"
            )
        # the rows the run ended with: recorded since `rows` was added; a PPO run's before it, one row an update
        ended_with = manifest.get("rows", manifest.get("updates"))
        if ended_with is not None and len(rows) != ended_with:
            raise RunRefused(
                f"{self.csv} holds {len(rows)} rows, but its run ended with {ended_with} ({self.manifest}): "
                "restore it from git or pass --restart"
            )
        # a tabletop run made before `rows` was recorded: its last row counts the samples its manifest records
        last_samples = typed(rows[-1].get("samples", "")) if rows else None
        if ended_with is None and "samples" in manifest and last_samples != manifest["samples"]:
            raise RunRefused(
                f"{self.csv} ends at {last_samples} samples, but its run ended at {manifest['samples']} "
                f"({self.manifest}): restore it from git or pass --restart"
            )
        if "csv_sha256" in manifest and manifest["csv_sha256"] not in self.checksums_of_its_rows():
            raise RunRefused(
                f"{self.csv} is not the file its run ended with (its checksum differs from {self.manifest}'s): "
                "restore it from git or pass --restart"
            )

    def agree_with_settings(self, config, length_field: str) -> None:
        """Refuse a manifest whose settings are not those of the checkpoint's run `config` (its length aside, which
        a resume may extend): an edited seed must not be resumed as if it were the checkpoint's."""
        manifest = self.read_manifest()
        if "config" not in manifest:
            return
        made = settings.rebuilt(type(config), manifest["config"])
        made_plain, config_plain = (settings.plain(made) if made is not None else manifest["config"]), settings.plain(config)
        differing = sorted(
            name
            for name in set(made_plain) | set(config_plain)
            if name != length_field and made_plain.get(name) != config_plain.get(name)
        )
        if manifest.get("seed", config.seed) != config.seed:
            differing = sorted({*differing, "seed"})
        if differing:
            raise RunRefused(
                f"{self.manifest}: its {', '.join(differing)} differ from the checkpoint {self.checkpoint}'s; "
                "restore the manifest from git, or pass --restart to run it again"
            )

    def status(self) -> str | None:
        """The manifest's status ("running" or "complete"), or None before the first write."""
        return self.read_manifest().get("status")

    def agree_with(self, rows: list[dict]) -> None:
        """Check that the files hold the checkpoint's `rows` (and at most one row more, written just before a
        stop, which is cut); refuse naming the file and the mismatch otherwise."""
        written, manifest = self.rows(), self.read_manifest()
        if rows and written and self.header() != list(rows[0]):
            raise RunRefused(
                f"{self.csv}: its header {self.header()} is not this run's {list(rows[0])}; "
                "restore it from git or pass --restart"
            )
        if len(written) < len(rows):
            raise RunRefused(
                f"{self.csv} has {len(written)} rows but the checkpoint {self.checkpoint} holds {len(rows)}: "
                "the CSV was cut short; restore it from git or pass --restart"
            )
        if len(written) > len(rows) + 1 or (manifest.get("status") == "complete" and len(written) != len(rows)):
            raise RunRefused(
                f"{self.csv} has {len(written)} rows, the checkpoint {self.checkpoint} {len(rows)}: "
                "they are not of one run; pass --restart to run it again"
            )
        for number, (row, expected) in enumerate(zip(written, rows), start=1):
            differing = [name for name, value in expected.items() if row.get(name) != _format(value)]
            if differing:
                raise RunRefused(
                    f"{self.csv}: row {number} differs from the checkpoint's in {', '.join(differing)}; "
                    "pass --restart to run it again"
                )
        if len(written) > len(rows):
            self._write(written[: len(rows)], self.header())

    def refuse_unless_still_locked(self) -> None:
        """Stop before a write if a lock this process holds was deleted or replaced since it was taken: a lock is a file
        anyone can delete, and a second process would then take a new one and run the same run beside this one."""
        for lock_file, identity in self._held.items():
            try:
                now = files.identity(lock_file.stat())
            except FileNotFoundError:
                now = None
            if now != identity:
                raise RunRefused(
                    f"{lock_file} was {'deleted' if now is None else 'replaced'} while {self.csv.stem} ran, so another "
                    f"process may be running it: this one stops before its next row (rows so far kept in {self.csv}); "
                    "run the same command again once no other process runs it"
                )

    def append(self, row: dict) -> None:
        """Add one row in one write; if the disk fills during it, the file is cut back to where it was, so that it
        still ends on a whole row. The first row comes with the header, in a file that is renamed into place whole
        (`_write`): no file holds the header without a row, and a 0-byte CSV (a kill after an older version created
        it, before its first write) is no CSV at all, not one whose header row 1 would be taken for."""
        self.refuse_unless_still_locked()
        if not files.present(self.csv) or self.csv.stat().st_size == 0:
            self._write([row], list(row))
            return
        text = io.StringIO()
        csv.DictWriter(text, fieldnames=list(row)).writerow(row)
        with files.writing(self.csv), self.csv.open("ab") as handle:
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
        end last, and the checkpoint only after it, so the checkpoint does not hold that row and it is made again)."""
        if not files.present(self.csv):
            return
        with files.reading(self.csv):
            data = self.csv.read_bytes()
        if data and not data.endswith(b"\n"):
            with files.writing(self.csv), self.csv.open("r+b") as handle:
                handle.truncate(data.rfind(b"\n") + 1)

    def _temporary(self, path: Path) -> Path:
        return path.with_name(f"{path.name}.{os.getpid()}.tmp")

    def _replace(self, path: Path, data: bytes) -> None:
        """Put `data` in the place of `path` whole or not at all: written to a temporary file and synced to the disk,
        renamed into place and the rename synced too (a crash leaves the old file or the new, never a mix); on a
        failed write the temporary file goes and the old file stays."""
        temporary = self._temporary(path)
        with files.writing(path):
            try:
                with temporary.open("wb") as handle:
                    handle.write(data)
                    handle.flush()
                    os.fsync(handle.fileno())
            except OSError:
                temporary.unlink(missing_ok=True)
                raise
            temporary.replace(path)
            folder = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(folder)
            finally:
                os.close(folder)

    def _write(self, rows: list[dict], fields: list[str]) -> None:
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
        self._replace(self.csv, text.getvalue().encode())

    def restart(self) -> None:
        """Delete the run's CSV, manifest and checkpoint: on an explicit --restart, or where no row would be lost
        (a manifest left by a run stopped before its first row)."""
        for path in (self.csv, self.manifest, self.checkpoint):
            path.unlink(missing_ok=True)

    def save_checkpoint(self, state: object) -> None:
        """Pickle `state` with the Python, NumPy and torch generators, replacing the last checkpoint atomically."""
        rngs = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
        # pickled in memory, so that a full disk is Python's OSError, not torch's own error
        self._replace(self.checkpoint, checkpoints.save({"state": state, "rngs": rngs}))

    def load_checkpoint(self, run_modules: tuple[str, ...] = ()) -> object | None:
        """The saved state with the generators restored, or None when there is no checkpoint. Loaded weights-only
        (`checkpoints.load`, with `run_modules` beside minilib's): a checkpoint naming what no run holds is
        refused before it is unpickled."""
        if not files.present(self.checkpoint):
            return None
        try:
            saved = checkpoints.load(self.checkpoint, run_modules)
            random.setstate(saved["rngs"]["python"])
            np.random.set_state(saved["rngs"]["numpy"])
            torch.set_rng_state(saved["rngs"]["torch"])
        except checkpoints.EarlierCheckpoint:
            raise RunRefused(
                f"the checkpoint {self.checkpoint} was written by an earlier minilib, in a form that only an unpickler "
                "that could run code reads: delete it to keep the run as it is (its rows stay; a run without its "
                "checkpoint is not extended), or pass --restart to run it again from its start"
            ) from None
        except checkpoints.ForeignCheckpoint as foreign:
            raise RunRefused(
                f"the checkpoint {self.checkpoint} names {foreign}, which no run of minilib holds: it is not loaded, "
                "since unpickling it could run code; restore the run's own, or delete it and run again (its rows stay; a run "
                "without its checkpoint is not extended)"
            ) from None
        except Exception as error:  # a damaged file can fail in many ways inside the unpickler
            raise RunRefused(
                f"cannot read the checkpoint {self.checkpoint} ({type(error).__name__}); "
                "pass --restart to run the run again from its start"
            ) from None
        return saved["state"]

    def write_manifest(
        self, start_row: int | None = None, resumed: str | None = None, arithmetic: dict | None = None, **fields
    ) -> None:
        """Merge `fields` into the manifest. With `start_row` (a run starting or resuming at that CSV row),
        also record the session: its command, the commit of the code that makes the rows from there on, the CPU's
        vector capability and the run's `arithmetic` (its layout and precision) and, for a resume, how it differs
        from an unbroken run (`resumed`); `git_commit` stays the first session's."""
        previous = self.read_manifest()
        manifest = {**previous, **fields, "versions": versions()}
        if start_row is not None:
            session = {
                "command": " ".join(["python -m minilib", *sys.argv[1:]]),
                "git_commit": git_commit(),
                "from_row": start_row,
                # a run resumed under another thread count goes on with other rounding: not bit for bit
                "torch_threads": torch.get_num_threads(),
                "arithmetic": {"cpu_capability": torch.backends.cpu.get_cpu_capability(), **(arithmetic or {})},
            }
            if start_row and resumed:
                session["resumed"] = resumed
            manifest["sessions"] = previous.get("sessions", []) + [session]
            manifest.setdefault("git_commit", session["git_commit"])
            manifest["command"] = session["command"]
        self._replace(self.manifest, (json.dumps(manifest, indent=2, default=str) + "\n").encode())
