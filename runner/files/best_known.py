"""Best-known fronts: for a problem with no exact front, the non-dominated union of every front
recorded for it, kept under `results/best-known/` and updated after each run.

A problem is known by its content (the problem as recorded, so names and numbers, not the file
it came from) and its semantics; search settings and seeds do not matter. One CSV per problem,
`<problem>-<semantics>-<hash>.csv`, readable as a reference front (runner/files/fronts.py): a first
comment line names the problem and how many runs it merges, then `failure_probability, idle,
travel`. A file there that lacks that comment line is not ours and is never written over.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from pathlib import Path

from kanoa.model import Problem, ProblemError
from kanoa.pareto import Point, non_dominated
from runner.files import write_text
from runner.files.fronts import read_front
from runner.record import problem_to_json

FOLDER = Path("results") / "best-known"
SIGNATURE = "# kanoa best-known front"
_RUNS = re.compile(r"merged from (\d+) runs?")


def front_path(problem: Problem, semantics: str, folder: Path = FOLDER) -> Path:
    text = json.dumps(problem_to_json(problem), sort_keys=True, separators=(",", ":"))
    digest = hashlib.sha256(f"{semantics}\n{text}".encode()).hexdigest()[:16]
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", problem.name)
    return folder / f"{safe}-{semantics}-{digest}.csv"


def _first_line(path: Path) -> str:
    with open(path, encoding="utf-8") as f:
        return f.readline()


def read_best_known(path: Path) -> tuple[list[Point], int] | None:
    """The points of a best-known front and how many runs it merges; None when there is none
    yet. ProblemError for a file that is not ours."""
    if not path.exists():
        return None
    head = _first_line(path)
    if not head.startswith(SIGNATURE):
        raise ProblemError("is not a kanoa best-known front (no first comment line)", str(path))
    found = _RUNS.search(head)
    return read_front(path), int(found.group(1)) if found else 0


def merge_front(path: Path, points: Sequence[Point], problem: str, semantics: str) -> int:
    """Merge one run's front into the best-known front at `path` (written whole); returns how
    many runs it now merges."""
    known = read_best_known(path)
    before, runs = known if known is not None else ([], 0)
    union = non_dominated([*before, *points])
    runs += 1
    lines = [
        f"{SIGNATURE} of problem {problem} ({semantics}), merged from {runs} "
        f"run{'s' if runs != 1 else ''}",
        "failure_probability,idle,travel",
        *(f"{f!r},{i!r},{t!r}" for f, i, t in union),
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, "\n".join(lines) + "\n")
    return runs
