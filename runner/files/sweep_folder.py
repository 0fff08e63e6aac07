"""A sweep's output folder: which folders a sweep may record into, and what a re-run keeps.

A sweep records into a folder of its own, known by its marker ``sweep.json``: a folder may be
recorded into only when it is absent, empty, or such an earlier output (of the same sweep), so
a sweep never writes among files it did not write. Within it, nothing recorded is ever deleted
or overwritten. Per variant the top level holds its *current* recordings:

- ``NAME.mcap``: the latest finished recording;
- ``NAME.failed.mcap``: the latest attempt, when it failed after (or without) a finished one.

Every earlier recording of the variant (a finished one that a new finished run replaced, an
earlier failed attempt, what an interrupted run left and salvage recovered) is moved, byte for
byte, into ``superseded/`` (``superseded/NAME.mcap``, ``superseded/NAME-2.mcap``, ...) when the
variant's new attempt ends, never before: a re-run that fails or is interrupted leaves the
finished recording in place.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

from kanoa.model import ProblemError
from runner.files import OutputKind, check_output, write_text
from runner.record import unique_path

MARKER = "sweep.json"
SUPERSEDED = "superseded"
REPORT = "report"  # `kanoa report FOLDER` writes its own folder here

SWEEP_OUTPUT = OutputKind(
    command="kanoa sweep",
    marker=MARKER,
    # The marker, recordings in every state (finished, failed, recovered, being written, kept
    # after an interruption), temporary files of atomic writes, and the two folders of our own.
    entries=r"sweep\.json|[^/]+\.mcap(\.partial(\.interrupted)?)?|\.[^/]+"
    rf"|{SUPERSEDED}(/[^/]+)?|{REPORT}(/.*)?",
    signature="sweep",
)


def _marker(folder: Path) -> dict[str, object]:
    try:
        data = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def check_sweep_folder(target: Path, sweep: str, *, option: str = "--out") -> Path:
    """The absolute folder `target` names, once a sweep named `sweep` may record into it:
    absent, empty, or an earlier output of that sweep. A one-line ProblemError otherwise
    (nothing written)."""
    folder = check_output(target, SWEEP_OUTPUT, option=option)
    if folder.is_dir():
        recorded = _marker(folder).get("sweep")
        if recorded not in (None, sweep):
            raise ProblemError(
                f"is an output of sweep {recorded!r}, not {sweep!r}; give another folder",
                f"{option} {target}",
            )
    return folder


def latest_sweep_folder(base: Path, sweep: str) -> Path:
    """The latest earlier output of `sweep` under `base` (for --resume)."""
    found = (
        sorted(p for p in base.iterdir() if p.is_dir() and SWEEP_OUTPUT.is_result(p))
        if base.is_dir()
        else []
    )
    if not found:
        raise ProblemError(
            f"no earlier run of sweep {sweep!r} under {base} to resume; run it without --resume",
            "--resume",
        )
    return found[-1]


def open_sweep_folder(folder: Path, sweep: str, sweep_file: str | None = None) -> None:
    """Create `folder` (checked by check_sweep_folder) with its marker, if it has none yet."""
    if (folder / MARKER).exists():
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        marker = {
            "kanoa": SWEEP_OUTPUT.signature,
            "sweep": sweep,
            "file": sweep_file,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        write_text(folder / MARKER, json.dumps(marker, indent=2) + "\n")
    except OSError as e:
        raise ProblemError(f"cannot write in {folder}: {e.strerror or e}", "--out") from None


def earlier_recordings(folder: Path, variant: str, *, keep_finished: bool) -> list[Path]:
    """The variant's recordings at the top of `folder` that an attempt ending now supersedes:
    failed, recovered and interrupted ones, and the finished one unless `keep_finished`.
    Names numbered by `unique_path` (NAME-2.failed.mcap) count too; variant names end in
    -s<seed>, so NAME-2 is never another variant."""
    name = re.escape(variant)
    pattern = rf"{name}(-\d+)?\.(failed|recovered)\.mcap|{name}(-\d+)?\.mcap\.partial\.interrupted"
    if not keep_finished:
        pattern += rf"|{name}\.mcap"
    found = [p for p in folder.iterdir() if re.fullmatch(pattern, p.name) and p.is_file()]
    return sorted(found, key=lambda p: (p.stat().st_mtime_ns, p.name))


def supersede(folder: Path, variant: str, *, keep_finished: bool) -> list[Path]:
    """Move the variant's earlier recordings (see earlier_recordings) into superseded/, oldest
    first, under their own names numbered when taken; returns where they went."""
    moved = []
    earlier = earlier_recordings(folder, variant, keep_finished=keep_finished)
    if earlier:
        (folder / SUPERSEDED).mkdir(exist_ok=True)
    for path in earlier:
        target = unique_path(folder / SUPERSEDED / path.name)
        os.rename(path, target)
        moved.append(target)
    return moved
