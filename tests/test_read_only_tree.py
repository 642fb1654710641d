"""A checkout on read-only media (a course's shared folder, a mounted image): `make site`, `make student` and
`make student-site` each say in one line that the build folder cannot be written and how to build elsewhere,
and with BUILD_DIR elsewhere the site builds from the read-only tree."""

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def on_a_read_only_copy(tmp_path: Path, command: str) -> subprocess.CompletedProcess:
    """`command` run in this checkout mounted read-only at a folder of `tmp_path`, in a mount namespace of its own
    (the mount is gone with the process)."""
    tree = tmp_path / "read-only-tree"
    tree.mkdir(parents=True)
    script = f"mount --bind {ROOT} {tree} && mount -o remount,ro,bind {tree} && cd {tree} && {command}"
    return subprocess.run(["unshare", "--map-root-user", "--mount", "sh", "-c", script], capture_output=True, text=True)


@pytest.fixture(autouse=True)
def _mounts_allowed(tmp_path):
    probe = on_a_read_only_copy(tmp_path / "probe", "! touch probe") if shutil.which("unshare") else None
    if probe is None or probe.returncode != 0:
        pytest.skip(f"no read-only bind mount here ({probe.stderr.strip() if probe else 'no unshare'})")


@pytest.mark.parametrize("target", ["site", "student", "student-site"])
def test_a_build_on_a_read_only_tree_is_one_line_naming_the_folder_and_the_way_out(tmp_path, target):
    made = on_a_read_only_copy(tmp_path, f"make --no-print-directory {target}")
    said = made.stderr.strip().splitlines()
    assert made.returncode == 2 and len(said) == 1, made.stderr
    assert "cannot write build/" in said[0] and f"make {target} BUILD_DIR=" in said[0]


def test_the_site_of_a_read_only_tree_builds_in_a_folder_elsewhere(tmp_path):
    elsewhere = tmp_path / "build"
    made = on_a_read_only_copy(tmp_path, f"make --no-print-directory site BUILD_DIR={elsewhere}")
    assert made.returncode == 0, made.stderr
    assert (elsewhere / "site" / "index.html").exists() and (elsewhere / "site" / "notebooks").is_dir()
