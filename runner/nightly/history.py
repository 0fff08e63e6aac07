"""The nightly history file: a tidy CSV read with one-line errors and appended to, never
rewritten (runner/nightly)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import numpy as np
import pandas as pd

from runner.nightly.verdicts import HISTORY_COLUMNS, NightlyError


def empty_history() -> pd.DataFrame:
    frame = pd.DataFrame({c: pd.Series(dtype=str) for c in HISTORY_COLUMNS})
    return frame.astype({"value": float})


def read_history(path: Path) -> pd.DataFrame:
    """The history file as a DataFrame (empty when the file does not exist yet); NightlyError
    naming the file and line for anything malformed."""
    if not path.exists():
        return empty_history()
    rows: list[list[str]] = []
    lines: list[int] = []
    reader = None
    try:
        with open(path, encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                return empty_history()
            if header != list(HISTORY_COLUMNS):
                raise NightlyError(
                    f"{path}:1: not a history file: expected the header "
                    f"{','.join(HISTORY_COLUMNS)}, found {','.join(header)[:80]!r}"
                )
            for fields in reader:
                if not fields:
                    continue  # a blank line
                if len(fields) != len(HISTORY_COLUMNS):
                    raise NightlyError(
                        f"{path}:{reader.line_num}: expected {len(HISTORY_COLUMNS)} fields, "
                        f"found {len(fields)}"
                    )
                rows.append(fields)
                lines.append(reader.line_num)
    except IsADirectoryError:
        raise NightlyError(f"{path}: is a folder, not a history file") from None
    except OSError as e:
        raise NightlyError(f"{path}: cannot read the history ({e.strerror or e})") from None
    except UnicodeDecodeError:
        line = f":{reader.line_num + 1}" if reader is not None else ""
        raise NightlyError(f"{path}{line}: not a text file (not UTF-8)") from None
    except csv.Error as e:
        line = f":{reader.line_num}" if reader is not None else ""
        raise NightlyError(f"{path}{line}: malformed CSV ({e})") from None
    frame = pd.DataFrame(rows, columns=list(HISTORY_COLUMNS))
    value = pd.to_numeric(frame["value"], errors="coerce")
    when = pd.to_datetime(frame["date"], utc=True, format="ISO8601", errors="coerce")
    problems = (
        ("date", when.isna(), "not an ISO 8601 date"),
        ("variant", frame["variant"] == "", "empty"),
        ("figure", frame["figure"] == "", "empty"),
        ("value", ~np.isfinite(value.fillna(np.inf)), "not a finite number"),
    )
    for column, bad, what in problems:
        if bad.any():
            k = int(np.flatnonzero(bad.to_numpy())[0])
            raise NightlyError(f"{path}:{lines[k]}: {column} {frame[column].iloc[k]!r}: {what}")
    return frame.assign(value=value.astype(float))


def append_history(path: Path, rows: pd.DataFrame) -> None:
    """Append `rows` to the history in one write (the header only when the file is new)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.exists() or path.stat().st_size == 0
    text = rows.to_csv(index=False, header=new, lineterminator="\n")
    if not new:
        with open(path, "rb") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":  # a file edited by hand: never glue onto its last row
                text = "\n" + text
    with open(path, "a", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
