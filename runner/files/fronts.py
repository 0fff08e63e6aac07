"""Reference front files: a CSV with `failure_probability`, `idle` and `travel` columns (other
columns are ignored, so a `pareto.csv` of `kanoa solve` is one). Defects are one-line
ProblemErrors naming the file, line and column."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from kanoa.model import Pos, ProblemError
from kanoa.pareto import Point
from runner.files import read_input

COLUMNS = ("failure_probability", "idle", "travel")


def read_front(path: str | Path) -> list[Point]:
    """Every point of the file, in file order (at least one)."""
    file = str(path)
    text = read_input(path, "the reference front")
    # comment lines (a best-known front's first line) are skipped, keeping line numbers
    lines = ["" if line.startswith("#") else line for line in text.splitlines()]
    while lines and not lines[0].strip():
        lines.pop(0)
    skipped = len(text.splitlines()) - len(lines)
    rows = csv.reader(lines)
    try:
        header = next(rows, None)
        if header is None:
            raise ProblemError("empty file: expected a header with " + ", ".join(COLUMNS), file)
        names = [h.strip() for h in header]
        missing = [c for c in COLUMNS if c not in names]
        if missing:
            raise ProblemError(
                f"missing column {', '.join(missing)} (the header needs {', '.join(COLUMNS)})",
                file,
                Pos(1 + skipped, 1, ""),
            )
        where = [names.index(c) for c in COLUMNS]
        points: list[Point] = []
        for fields in rows:
            if not any(f.strip() for f in fields):
                continue
            line = rows.line_num + skipped
            values = []
            for column, k in zip(COLUMNS, where, strict=True):
                raw = fields[k].strip() if k < len(fields) else ""
                try:
                    value = float(raw)
                except ValueError:
                    value = math.nan
                low, high = (0.0, 1.0) if column == "failure_probability" else (0.0, math.inf)
                if not (math.isfinite(value) and low <= value <= high):
                    bound = "in [0, 1]" if high == 1.0 else "a number >= 0"
                    raise ProblemError(
                        f"{column} {raw!r} is not {bound}", file, Pos(line, k + 1, raw)
                    )
                values.append(value)
            points.append((values[0], values[1], values[2]))
    except csv.Error as e:
        raise ProblemError(f"malformed CSV ({e})", file, Pos(rows.line_num, 1, "")) from None
    if not points:
        raise ProblemError("no points: the reference front needs at least one row", file)
    return points
