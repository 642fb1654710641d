"""A run's files meet the disk: every fault of reading or writing one is a `RunRefused`, one line naming the file
and what to do (exit status 2), never a traceback, a hang on a FIFO or half a row; and a file replaced whole or not at
all (`replace_whole`)."""

from __future__ import annotations

import contextlib
import csv
import errno
import os
import stat
from pathlib import Path


class RunRefused(Exception):
    """A run that cannot go on as asked; the message says why, names the file and what to do."""


@contextlib.contextmanager
def reading(path: Path):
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


def identity(status: os.stat_result) -> tuple[int, int]:
    """Which file it is, whatever its name: its device and inode."""
    return status.st_dev, status.st_ino


def present(path: Path) -> bool:
    """Whether a run's file is there: False where nothing is, True for a regular file (or a link to one). Anything
    else in its place is refused in one line naming it, before it is opened: a FIFO would block the open for good,
    and a folder would fail a read, a lock or --restart's delete with an error of its own."""
    try:
        mode = path.stat().st_mode
    except OSError as error:  # no file there, or none can be (a name too long: the write names it, `writing`)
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
def writing(path: Path):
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


def temporary(path: Path) -> Path:
    """The temporary file this process writes `path` through: one a process, so that two never write one file."""
    return path.with_name(f"{path.name}.{os.getpid()}.tmp")


def replace_whole(path: Path, data: bytes) -> None:
    """Put `data` in the place of `path` whole or not at all: written to a temporary file and synced to the disk,
    renamed into place and the rename synced too (a crash leaves the old file or the new, never a mix); on a
    failed write the temporary file goes and the old file stays."""
    staged = temporary(path)
    with writing(path):
        try:
            with staged.open("wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
        except OSError:
            staged.unlink(missing_ok=True)
            raise
        staged.replace(path)
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
