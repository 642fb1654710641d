"""The results store of long runs: a CSV of rows, a JSON manifest beside it, and a checkpoint to resume from.

Layout: data/results/<experiment>/<budget>/<run>.csv and <run>.json; data/checkpoints/<experiment>/<budget>/
<run>.pt, and <run>.lock while a process runs it. After every row the checkpoint is replaced atomically (a
temporary file per process, then a rename). On resume the CSV's rows must be those the checkpoint holds
(one more is cut: a row written just before a stop), or the run is refused, naming the file and the
mismatch; no row is deleted or overwritten except by an explicit `restart()`.

Each part keeps its own guarantee, in a module of its own: the rows end on a whole row (`rows_file`), the manifest
is a JSON object of its shape (`manifest`), the checkpoint cannot run code and is replaced whole (`checkpoints`), one
process at a time holds the run (`run_lock`), and every fault of the disk is one line naming the file (`files`). A
`ResultsFile` holds the four parts of one run and the guarantees between them: the folders are tried before the run
is built (read-only, a file where a folder belongs, a name too long), the files agree with the checkpoint on resume,
a complete run's rows are those its manifest records, a row is written only under the lock.

The store's neighbours: the settings a manifest records (`settings`) and the finished runs read back
(`finished.read_runs`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

from minilib.experiments import files, settings
from minilib.experiments.checkpoints import CheckpointFile
from minilib.experiments.files import RunRefused
from minilib.experiments.manifest import ROOT, ManifestFile
from minilib.experiments.rows_file import RowsFile, cell, typed
from minilib.experiments.run_lock import RunLock

RESULTS_DIR = ROOT / "data" / "results"
CHECKPOINTS_DIR = ROOT / "data" / "checkpoints"


class ResultsFile:
    """One run's CSV, manifest, checkpoint and lock (`csv`, `manifest`, `checkpoint`: their paths)."""

    def __init__(
        self, experiment: str, run: str, budget: str, results_dir: Path | None = None, checkpoints_dir: Path | None = None
    ):
        self.csv = Path(results_dir or RESULTS_DIR) / experiment / budget / f"{run}.csv"
        self.manifest = self.csv.with_suffix(".json")
        self.checkpoint = Path(checkpoints_dir or CHECKPOINTS_DIR) / experiment / budget / f"{run}.pt"
        self.rows_file, self.manifest_file = RowsFile(self.csv), ManifestFile(self.manifest)
        self.checkpoint_file, self.run_lock = CheckpointFile(self.checkpoint), RunLock(self.csv, self.checkpoint)

    def rows(self) -> list[dict[str, str]]:
        return self.rows_file.rows()

    def status(self) -> str | None:
        return self.manifest_file.status()

    def check_writable(self) -> None:
        """Make the run's two folders and try each file name it will write (its temporaries, the longest), refusing
        with one line (`files.writing`) a folder this process cannot write: before the run is built or a step spent."""
        for folder, paths in ((self.csv.parent, (self.csv, self.manifest)), (self.checkpoint.parent, (self.checkpoint,))):
            with files.writing(folder):
                folder.mkdir(parents=True, exist_ok=True)
            for path in paths:
                trial = files.temporary(path)
                with files.writing(trial):
                    os.close(os.open(trial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC))
                    trial.unlink()

    @contextlib.contextmanager
    def lock(self):
        """Hold the run's lock while the block runs (`run_lock`). Once it is held, the temporary files of this run
        that a killed process left behind are deleted: only the process holding the lock writes them, so none of
        them is being written."""
        self.check_writable()
        for path in (self.csv, self.manifest, self.checkpoint):  # before any is opened or deleted
            files.present(path)
        with self.run_lock.hold():
            for path in (self.csv, self.manifest, self.checkpoint):
                for left_behind in path.parent.glob(f"{path.name}.*.tmp"):
                    left_behind.unlink()
            yield

    def append(self, row: dict) -> None:
        """Add one row (`RowsFile.append`), only while this process still holds the run's lock."""
        self.run_lock.refuse_unless_still_held()
        self.rows_file.append(row)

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

    def verify_complete(self) -> None:
        """Refuse, naming the file, a complete run's CSV that is not what the run ended with: fewer or more rows than
        its manifest records, or other bytes than its checksum (recorded since the checksum was added), or none."""
        manifest, rows = self.manifest_file.read(), self.rows()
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
        if "csv_sha256" in manifest and manifest["csv_sha256"] not in self.rows_file.checksums_of_its_rows():
            raise RunRefused(
                f"{self.csv} is not the file its run ended with (its checksum differs from {self.manifest}'s): "
                "restore it from git or pass --restart"
            )

    def agree_with_settings(self, config, length_field: str) -> None:
        """Refuse a manifest whose settings are not those of the checkpoint's run `config` (its length aside, which
        a resume may extend): an edited seed must not be resumed as if it were the checkpoint's."""
        manifest = self.manifest_file.read()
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

    def agree_with(self, rows: list[dict]) -> None:
        """Check that the files hold the checkpoint's `rows` (and at most one row more, written just before a
        stop, which is cut); refuse naming the file and the mismatch otherwise."""
        written, manifest, header = self.rows(), self.manifest_file.read(), self.rows_file.header()
        if rows and written and header != list(rows[0]):
            raise RunRefused(
                f"{self.csv}: its header {header} is not this run's {list(rows[0])}; restore it from git or pass --restart"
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
            differing = [name for name, value in expected.items() if row.get(name) != cell(value)]
            if differing:
                raise RunRefused(
                    f"{self.csv}: row {number} differs from the checkpoint's in {', '.join(differing)}; "
                    "pass --restart to run it again"
                )
        if len(written) > len(rows):
            self.rows_file.rewrite(written[: len(rows)], header)

    def restart(self) -> None:
        """Delete the run's CSV, manifest and checkpoint: on an explicit --restart, or where no row would be lost
        (a manifest left by a run stopped before its first row)."""
        for path in (self.csv, self.manifest, self.checkpoint):
            path.unlink(missing_ok=True)
