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

`read_runs` reads the finished runs of an experiment back: each a `Run`, its config rebuilt as the experiment's
config dataclass and its rows typed (numbers as numbers, as they were logged); `results.load_runs` finds the
dataclass by the experiment's name, for the notebooks.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import errno
import fcntl
import hashlib
import io
import json
import os
import platform
import random
import stat
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import torch

from minilib.experiments import checkpoints

ROOT = Path(__file__).resolve().parents[2]
RESULTS_DIR = ROOT / "data" / "results"
CHECKPOINTS_DIR = ROOT / "data" / "checkpoints"


class RunRefused(Exception):
    """A run that cannot go on as asked; the message says why, names the file and what to do."""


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


def plain(config) -> dict:
    """A config dataclass as the manifest stores it (tuples as lists), for comparing with a manifest's."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def same_settings(made: dict, config) -> bool:
    """Whether a manifest's config `made` is `config`: rebuilt as `config`'s dataclass, so that a field added to
    the config since the run was made, absent from its manifest, counts as what the run used (its default, or
    the dataclass's `UNRECORDED` value)."""
    return not settings_differences(made, config)


def settings_differences(made: dict, config) -> list[str]:
    """Each setting in which a manifest's config `made` differs from `config`, as "<field> <made> made, <asked>
    asked" (rebuilt as `same_settings` does); empty where they are the same."""
    rebuilt = _rebuilt(type(config), made)
    if rebuilt is None:
        return [f"settings that are not {type(config).__name__}'s"]
    was, asked = plain(rebuilt), plain(config)
    return [f"{field} {was[field]!r} made, {asked[field]!r} asked" for field in asked if was[field] != asked[field]]


def _rebuilt(config_class, made: dict):
    """`config_class(**made)`, a field absent from `made` at its `UNRECORDED` value where the class names one, or
    None where the manifest's settings are not of this dataclass (a field that it no longer has, a value that it
    refuses)."""
    try:
        return config_class(**{**getattr(config_class, "UNRECORDED", {}), **made})
    except (TypeError, ValueError):
        return None


def _typed(text: str):
    """A CSV cell as the value that was logged: None, a bool, an int, a float or, failing those, the text."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for number in (int, float):
        try:
            return number(text)
        except ValueError:
            pass
    return text


@dataclasses.dataclass
class Run:
    """One finished run of the command line: its name, its config (the experiment's dataclass), its typed rows and
    its manifest (the command, commit, versions and summary)."""

    name: str
    config: object
    rows: list[dict]
    manifest: dict

    def matches(self, **where) -> bool:
        """Whether the config has each field=value of `where` (a tuple, list or set: one of its values)."""
        return all(
            getattr(self.config, name) in value
            if isinstance(value, (tuple, list, set, frozenset))
            else getattr(self.config, name) == value
            for name, value in where.items()
        )


def read_runs(
    experiment: str, config_class: type, budget: str = "course", results_dir: Path | None = None, **where
) -> list[Run]:
    """Every complete run of `python -m minilib --budget <budget> <experiment>`, its config a `config_class`,
    whose config matches `where` (`Run.matches`: seed=(1, 2, 3), game="breakout", ...), in the order of their
    seeds, then names."""
    fields = {f.name for f in dataclasses.fields(config_class)}
    if set(where) - fields:
        raise ValueError(
            f"{experiment} configs have no field {', '.join(sorted(set(where) - fields))}: "
            f"choose of {', '.join(sorted(fields))}"
        )
    runs = []
    # by their manifests: a complete one whose CSV is gone is refused, not skipped as if the run had never been made
    for path in sorted((Path(results_dir or RESULTS_DIR) / experiment / budget).glob("*.json")):
        results = ResultsFile(experiment, path.stem, budget, results_dir)
        manifest = results.read_manifest()
        if manifest.get("status") != "complete":
            continue
        results.verify_complete()
        config = _rebuilt(config_class, manifest.get("config", {}))
        if config is None:
            raise RunRefused(f"{results.manifest}: its config is not one of {config_class.__name__}'s; restore it from git")
        if config.run_name != path.stem:  # another run's files renamed
            raise RunRefused(
                f"{results.manifest}: its settings are those of the run {config.run_name!r}, not of {path.stem!r}; "
                "restore it from git"
            )
        # what the manifest records of its run beside the settings: those its file name and folder say
        named = {"run": path.stem, "seed": config.seed, "experiment": experiment, "budget": budget}
        recorded = [f'"{key}" {manifest[key]!r}' for key, value in named.items() if manifest.get(key, value) != value]
        if recorded:
            raise RunRefused(
                f"{results.manifest}: its {', '.join(recorded)} are not those of its file name and folder "
                f"({path.stem!r} in {experiment}/{budget}); restore it from git"
            )
        run = Run(
            path.stem, config, [{name: _typed(value) for name, value in row.items()} for row in results.rows()], manifest
        )
        if run.matches(**where):
            runs.append(run)
    return sorted(runs, key=lambda run: (run.config.seed, run.name))


@contextlib.contextmanager
def _reading(path: Path):
    """Turn what can go wrong reading a run's file (no permission, bytes that are not UTF-8, a field over the csv
    module's limit) into one line naming the file."""
    try:
        yield
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise RunRefused(
            f"{path} cannot be read ({type(error).__name__}: {error}); restore it from git or pass --restart"
        ) from None


_KINDS = {
    stat.S_ISDIR: "folder",
    stat.S_ISFIFO: "FIFO",
    stat.S_ISSOCK: "socket",
    stat.S_ISCHR: "device",
    stat.S_ISBLK: "device",
}


def _identity(status: os.stat_result) -> tuple[int, int]:
    """Which file it is, whatever its name: its device and inode."""
    return status.st_dev, status.st_ino


def _present(path: Path) -> bool:
    """Whether a run's file is there: False where nothing is, True for a regular file (or a link to one). Anything
    else in its place is refused in one line naming it, before it is opened: a FIFO would block the open for good,
    and a folder would fail a read, a lock or --restart's delete with an error of its own."""
    try:
        mode = path.stat().st_mode
    except OSError as error:  # no file there, or none can be (a name too long: the write names it, `_writing`)
        if error.errno in (errno.ENOENT, errno.ENOTDIR, errno.ENAMETOOLONG):
            return False
        raise
    if stat.S_ISREG(mode):
        return True
    kind = next((name for test, name in _KINDS.items() if test(mode)), "special file")
    raise RunRefused(f"{path} is a {kind}, not a file: move it away, then run the same command again")


# what a write meets when the disk (or the process's file-size limit, or a quota) has no room for it
_NO_SPACE = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}


@contextlib.contextmanager
def _writing(path: Path):
    """Turn what can go wrong writing a run's file or folder into one line naming it and what to do: a full disk
    (free space, then the same command resumes), a read-only folder, a file where a folder belongs, a name too long
    for the file system."""
    try:
        yield
    except OSError as error:
        reason = f"{error.strerror or error}"
        if error.errno in _NO_SPACE:
            raise RunRefused(
                f"no space left writing {path} ({reason}); free space and run the same command to resume"
            ) from None
        if error.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            hint = "it is read-only to this process"
        elif error.errno in (errno.ENOTDIR, errno.EEXIST):
            hint = "a part of the path is a file where a folder belongs"
        elif error.errno == errno.ENAMETOOLONG:
            hint = "a name in it is too long for the file system"
        else:
            hint = "it cannot be written"
        raise RunRefused(
            f"cannot write {path} ({reason}): {hint}; choose another --results-dir or --checkpoints-dir"
        ) from None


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
        with one line (`_writing`) a folder this process cannot write: before the run is built or a step spent."""
        for folder, files in ((self.csv.parent, (self.csv, self.manifest)), (self.checkpoint.parent, (self.checkpoint,))):
            with _writing(folder):
                folder.mkdir(parents=True, exist_ok=True)
            for path in files:
                trial = self._temporary(path)
                with _writing(trial):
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
            _present(path)
        with contextlib.ExitStack() as held:
            for lock_file in self.lock_files:
                with _writing(lock_file):
                    handle = held.enter_context(lock_file.open("w"))
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise RunRefused(
                        f"{self.csv.stem} is being run by another process (it holds {lock_file}); "
                        "wait for it, or stop it and run this command again"
                    ) from None
                held.callback(self._held.pop, lock_file)
                self._held[lock_file] = _identity(os.fstat(handle.fileno()))
            for path in (self.csv, self.manifest, self.checkpoint):
                for left_behind in path.parent.glob(f"{path.name}.*.tmp"):
                    left_behind.unlink()
            yield

    def header(self) -> list[str]:
        if not _present(self.csv):
            return []
        with _reading(self.csv), self.csv.open(newline="") as handle:
            return next(csv.reader(handle), [])

    def rows(self) -> list[dict[str, str]]:
        """The CSV's rows; a row with more or fewer cells than the header is refused."""
        if not _present(self.csv):
            return []
        with _reading(self.csv), self.csv.open(newline="") as handle:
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
        if not _present(self.manifest):
            return {}
        with _reading(self.manifest):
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
        with _reading(self.csv):
            return hashlib.sha256(self.csv.read_bytes()).hexdigest()

    def checksums_of_its_rows(self) -> set[str]:
        """The checksum of the CSV as it is and as the store wrote it (CRLF, the csv module's line end): a checkout or
        an editor that converted its line ends changed no value, and a resume from a checkpoint, which compares the
        parsed values, takes it alike; so does the check of a complete run."""
        with _reading(self.csv):
            data = self.csv.read_bytes()
        as_written = data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
        return {hashlib.sha256(data).hexdigest(), hashlib.sha256(as_written).hexdigest()}

    def verify_complete(self) -> None:
        """Refuse, naming the file, a complete run's CSV that is not what the run ended with: fewer or more rows than
        its manifest records, or other bytes than its checksum (recorded since the checksum was added), or none."""
        manifest, rows = self.read_manifest(), self.rows()
        if not rows:
            raise RunRefused(
                f"{self.csv} {'holds no row' if _present(self.csv) else 'is missing'}, but {self.manifest} says its run "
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
        last_samples = _typed(rows[-1].get("samples", "")) if rows else None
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
        made = _rebuilt(type(config), manifest["config"])
        made_plain, config_plain = (plain(made) if made is not None else manifest["config"]), plain(config)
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
                now = _identity(lock_file.stat())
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
        if not _present(self.csv) or self.csv.stat().st_size == 0:
            self._write([row], list(row))
            return
        text = io.StringIO()
        csv.DictWriter(text, fieldnames=list(row)).writerow(row)
        with _writing(self.csv), self.csv.open("ab") as handle:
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
        if not _present(self.csv):
            return
        with _reading(self.csv):
            data = self.csv.read_bytes()
        if data and not data.endswith(b"\n"):
            with _writing(self.csv), self.csv.open("r+b") as handle:
                handle.truncate(data.rfind(b"\n") + 1)

    def _temporary(self, path: Path) -> Path:
        return path.with_name(f"{path.name}.{os.getpid()}.tmp")

    def _replace(self, path: Path, data: bytes) -> None:
        """Put `data` in the place of `path` whole or not at all: written to a temporary file and synced to the disk,
        renamed into place and the rename synced too (a crash leaves the old file or the new, never a mix); on a
        failed write the temporary file goes and the old file stays."""
        temporary = self._temporary(path)
        with _writing(path):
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
        if not _present(self.checkpoint):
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
