"""The results store's integrity, as the issue's faults meet it: files that lost their rows or were copied or edited,
committed runs read back, folders shared or of the wrong kind, manifests that cannot be parsed, line ends, read-only
media. Each fault is refused in one line naming the file (exit status 2), or, where nothing is wrong, simply works."""

import pytest
from test_command_line import RANDOM_RUN

from minilib.experiments.results import RunRefused, load_runs


def test_a_complete_manifest_whose_csv_was_deleted_is_refused_by_load_runs_not_skipped(cli, tmp_path):
    _, results, _ = cli(*RANDOM_RUN)
    results.csv.unlink()
    with pytest.raises(RunRefused, match=f"{results.csv} is missing, but {results.manifest} says its run is complete"):
        load_runs("tabletop", "quick", tmp_path / "r")
