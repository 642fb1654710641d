"""The finished runs of an experiment read back: each a `Run`, its config rebuilt as the experiment's config
dataclass and its rows typed (numbers as numbers, as they were logged); `results.load_runs` finds the dataclass by
the experiment's name, for the notebooks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from minilib.experiments import settings
from minilib.experiments.files import RunRefused
from minilib.experiments.rows_file import typed
from minilib.experiments.store import RESULTS_DIR, ResultsFile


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


# Each complete run this process has verified, and the typed rows of those it has read, by its files' bytes
# (`ResultsFile.fingerprint`): the notebooks and the synthesis read the same committed runs many times over, and
# verifying and typing every cell is what costs; a file that changed has other bytes, and is verified and read anew.
_VERIFIED: set[tuple[Path, str]] = set()
_TYPED_ROWS: dict[tuple[Path, str], list[dict]] = {}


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
        manifest = results.manifest_file.read()
        if manifest.get("status") != "complete":
            continue
        seen = (results.csv, results.fingerprint())
        if seen not in _VERIFIED:
            results.verify_complete()
            _VERIFIED.add(seen)
        config = settings.rebuilt(config_class, manifest.get("config", {}))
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
        run = Run(path.stem, config, [], manifest)
        if run.matches(**where):
            if seen not in _TYPED_ROWS:
                _TYPED_ROWS[seen] = [{name: typed(value) for name, value in row.items()} for row in results.rows()]
            run.rows = [dict(row) for row in _TYPED_ROWS[seen]]  # the caller's own, to change as it likes
            runs.append(run)
    return sorted(runs, key=lambda run: (run.config.seed, run.name))
