"""Output files and folders that appear whole or not at all: written beside the target, then
renamed into place. An output folder replaces only an earlier result of the same command."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from kanoa.language import read_source
from kanoa.model import ProblemError


def umask() -> int:
    """The process's umask (a temporary file or folder from mkstemp or mkdtemp is 0600 or
    0700 until given what open() or mkdir() would have made)."""
    # The only portable way to read the umask is to set it and put it back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def replacing(target: Path) -> Iterator[Path]:
    """A temporary path beside `target` to write; renamed onto `target` when the block ends
    normally, removed when it raises. A reader never sees half a file."""
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    tmp = Path(name)
    os.chmod(tmp, 0o666 & ~umask())  # mkstemp makes it 0600; a written file follows the umask
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def read_input(path: str | Path, what: str) -> str:
    """The text of an input file (a BOM dropped); one-line ProblemError naming the file and
    its kind (`what`: "sweep file") when it cannot be read, is no regular file or is too large
    (kanoa.language.read_source)."""
    return read_source(path, what)


def write_text(target: Path, text: str) -> None:
    with replacing(target) as tmp:
        tmp.write_text(text)


@dataclass(frozen=True)
class OutputKind:
    """What one command writes into its output folder."""

    command: str  # "kanoa solve", for messages
    marker: str  # the file every result of the command holds (how an earlier one is known)
    entries: str  # regex every path of a result matches (relative, '/'-separated)
    # When set, the marker is a JSON object whose "kanoa" key holds this: a user's own file of
    # the marker's name does not make a folder ours.
    signature: str | None = None

    def is_result(self, folder: Path) -> bool:
        """Whether `folder` holds an earlier result of this command and nothing else."""
        names = _entries(folder)
        pattern = re.compile(self.entries)
        return (
            self.marker in names
            and all(pattern.fullmatch(n) for n in names)
            and self._signed(folder / self.marker)
        )

    def _signed(self, marker: Path) -> bool:
        if self.signature is None:
            return True
        try:
            data = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        return isinstance(data, dict) and data.get("kanoa") == self.signature


def _entries(folder: Path) -> list[str]:
    """Every path under `folder`, relative; a symbolic link counts as foreign (never followed)."""
    out = []
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder).as_posix()
        out.append(rel + "@" if path.is_symlink() else rel)
    return out


def _error(target: Path, message: str, option: str = "--out") -> ProblemError:
    return ProblemError(message, f"{option} {target}")


def check_output(target: Path, kind: OutputKind, *, option: str = "--out") -> Path:
    """The absolute folder `target` names, once it may be replaced: absent, empty, or an earlier
    result of `kind`'s command; the nearest existing folder above it must be a folder. Raises
    a one-line ProblemError otherwise (bad input: nothing was written); `option` names the
    argument that gave `target`."""

    def refuse(message: str) -> ProblemError:
        return _error(target, message, option)

    folder = Path(os.path.abspath(target))
    here = Path.cwd()
    if folder == here or folder in here.parents:
        raise refuse("is the current folder or holds it; give a folder inside it")
    if folder.is_symlink():
        raise refuse("is a symbolic link; give the folder itself")
    if folder.exists():
        if not folder.is_dir():
            raise refuse("is a file, not a folder")
        try:
            names = _entries(folder)
        except OSError as e:
            raise refuse(f"cannot be read: {e.strerror or e}") from None
        if names and not kind.is_result(folder):
            foreign = [n for n in names if not re.fullmatch(kind.entries, n)] or names
            listed = ", ".join(n.rstrip("@") for n in foreign[:3])
            more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
            raise refuse(
                f"holds files that are not an earlier {kind.command} result ({listed}{more}); "
                "give an empty or new folder"
            )
    above = folder.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise refuse(f"{above} is a file, so no folder can be made under it")
    if not os.access(above, os.W_OK | os.X_OK):
        raise refuse(f"cannot write in {above}")
    return folder


class OutputFolder:
    """`with OutputFolder(target, kind) as tmp:` checks `target` at once (see check_output),
    makes a temporary folder beside it (proving the place writable) and, when the block ends
    normally, swaps it in for `target`: an earlier result is replaced whole, a later run
    leaves no stale file, and a failed or interrupted block leaves nothing behind."""

    def __init__(self, target: Path, kind: OutputKind, *, option: str = "--out") -> None:
        self.target = target
        self.kind = kind
        self.option = option
        self.folder = check_output(target, kind, option=option)
        self.created: list[Path] = []  # parent folders made here, removed again on failure
        missing = [p for p in (self.folder.parent, *self.folder.parent.parents) if not p.exists()]
        try:
            for p in reversed(missing):
                p.mkdir()
                self.created.append(p)
            self.tmp = Path(
                tempfile.mkdtemp(prefix=f".{self.folder.name}.", dir=self.folder.parent)
            )
        except OSError as e:
            self._remove_created()
            where = self.folder.parent
            raise _error(target, f"cannot write in {where}: {e.strerror or e}", option) from None
        os.chmod(self.tmp, 0o777 & ~umask())  # mkdtemp makes it 0700

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        if kind is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self._remove_created()
            return
        try:
            check_output(self.target, self.kind, option=self.option)
        except ProblemError as e:
            # Someone put files there during the run: keep both, tell where the result is.
            kept = Path(tempfile.mkdtemp(prefix=f"{self.folder.name}.new-", dir=self.folder.parent))
            os.rename(self.tmp, kept)
            message = f"{e.message} (it changed during the run); the result is in {kept}"
            raise _error(self.target, message, self.option) from None
        if self.folder.exists():
            # rename() may replace an empty folder: this one reserves a unique name.
            old = Path(tempfile.mkdtemp(prefix=f".{self.folder.name}.old.", dir=self.folder.parent))
            os.rename(self.folder, old)
            os.rename(self.tmp, self.folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(self.tmp, self.folder)

    def _remove_created(self) -> None:
        for p in reversed(self.created):
            with contextlib.suppress(OSError):
                p.rmdir()  # only if still empty
        self.created = []
