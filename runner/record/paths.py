"""Errors of recordings, and the names a recording goes by on disk (partial, failed,
recovered) with the renames that keep a final name complete."""

from __future__ import annotations

import errno
import os
from pathlib import Path

# ---- errors and paths


class RecordError(Exception):
    """A file that cannot be read, written or recovered: one line naming the file."""

    def __init__(self, path: Path | str, message: str) -> None:
        self.path = Path(path)
        self.message = one_line(message)
        super().__init__(f"{self.path}: {self.message}")


class MessageError(ValueError):
    """A message that its topic's schema refuses (or an unknown topic): a programming mistake."""


def one_line(text: object) -> str:
    """`text` on one line: every run of whitespace (newlines too) becomes one space."""
    return " ".join(str(text).split())


def _base(path: Path) -> str:
    name = path.name
    for suffix in (".partial", ".mcap"):
        name = name.removesuffix(suffix)
    return name


def partial_path(path: Path) -> Path:
    """Where a recording of `path` is written until it is finished."""
    return path.with_name(path.name + ".partial")


def failed_path(path: Path) -> Path:
    return path.with_name(_base(path) + ".failed.mcap")


def recovered_path(path: Path) -> Path:
    """The default destination of recovering `path` (NAME.mcap or NAME.mcap.partial)."""
    return path.with_name(_base(path) + ".recovered.mcap")


def unique_path(path: Path) -> Path:
    """`path`, or NAME-2.EXT, NAME-3.EXT, ... : the first that does not exist (never clobber)."""
    if not path.exists():
        return path
    head, dot, tail = path.name.partition(".")
    k = 2
    while True:
        candidate = path.with_name(f"{head}-{k}{dot}{tail}")
        if not candidate.exists():
            return candidate
        k += 1


def rename_new(src: Path, dst: Path) -> None:
    """Rename `src` to `dst`, which must not exist: FileExistsError rather than replace it
    (a hard link fails on an existing name atomically; where links are refused, a check)."""
    try:
        os.link(src, dst)
    except FileExistsError:
        raise
    except OSError:
        if dst.exists() or dst.is_symlink():
            raise FileExistsError(errno.EEXIST, "exists", str(dst)) from None
        os.rename(src, dst)
        return
    os.unlink(src)


def fsync_dir(folder: Path) -> None:
    """Make a rename in `folder` durable (fsync the directory), where the system allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse to fsync directories; the rename is done anyway
    finally:
        os.close(fd)
