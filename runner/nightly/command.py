"""`python -m runner.nightly`: run the nightly sweep (or reuse its recordings), judge it
against the history, append it, print the findings and draw the trends (runner/nightly)."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import socket
import sys
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import pandas as pd
from rich.console import Console
from rich.table import Table
from rich.text import Text

from kanoa.model import ProblemError
from runner.arguments import EXIT_BAD_INPUT, OneLineArgumentParser
from runner.files import OutputFolder, check_output
from runner.nightly.history import append_history, read_history
from runner.nightly.trends import trend_plots
from runner.nightly.verdicts import (
    DEFAULT_HISTORY,
    DEFAULT_SWEEP,
    EXIT_REGRESSION,
    JOBS,
    MIN_RUNS,
    NIGHTLY,
    STATUS,
    TRENDS_MARKER,
    TRENDS_OUTPUT,
    WINDOW,
    Finding,
    NightlyError,
    history_rows,
    judge,
    one_per_variant,
    sweep_name,
)


def _findings_table(findings: Sequence[Finding]) -> Table:
    t = Table(title="Nightly: regressions and improvements", title_justify="left")
    for column in ("variant", "figure", "verdict"):
        t.add_column(column, overflow="fold")  # names are never cut short
    for column in ("value", "baseline", "change", "threshold"):
        t.add_column(column, justify="right")
    order = {"regression": 0, "improvement": 1}
    for f in sorted(findings, key=lambda f: (order[f.kind], f.variant, f.figure)):
        style = "red" if f.kind == "regression" else "green"
        if f.figure == STATUS:
            t.add_row(f.variant, f.figure, Text(f.kind, style=style), f.note, "ok", "", "")
            continue
        t.add_row(
            f.variant,
            f.figure,
            Text(f.kind, style=style),
            f"{f.value:.4g}",
            f"{f.baseline:.4g}",
            "-" if math.isnan(f.change) else f"{f.change:+.0%}",  # from a baseline of 0
            f"{f.threshold:.3g}",
        )
    return t


def _check_new_file(path: Path, option: str) -> None:
    """A file may be made at `path`: it is no folder, and the nearest existing folder above
    it is a folder (not a file)."""
    if path.is_dir():
        raise NightlyError(f"{path}: is a folder, not a file ({option})")
    above = Path(os.path.abspath(path)).parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise NightlyError(f"{path}: {above} is a file, so no file can be made under it ({option})")


def _latest_run(base: Path) -> Path:
    runs = sorted(p for p in base.glob("*") if p.is_dir() and re.fullmatch(r"\d{8}-\d{6}", p.name))
    if not runs:
        raise NightlyError(f"{base}: no recorded nightly run to reuse (--no-run without --results)")
    return runs[-1]


def _run_sweep(sweep_file: Path, folder: Path | None, console: Console) -> Path:
    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    sweep = load_sweep(sweep_file)  # every error of the file before any work starts
    variants = expand(sweep)
    folder = folder or NIGHTLY / time.strftime("%Y%m%d-%H%M%S")
    summary = run_sweep(
        variants, sweep.name, folder, jobs=JOBS, console=console, sweep_file=str(sweep_file)
    )
    console.print(
        f"nightly sweep: {len(summary.outcomes)} run, {len(summary.skipped)} skipped "
        f"in {summary.seconds:.1f} s; recordings in {summary.folder}",
        markup=False,
        highlight=False,
    )
    return folder


def _most_common(values: Sequence[Any], default: str) -> str:
    present = [v for v in values if isinstance(v, str) and v]
    return max(set(present), key=present.count) if present else default


def _run_info(runs: Sequence[Any]) -> tuple[str, str, str]:
    """date (the earliest start of the run's variants, UTC), commit and host of a run."""
    heads = [r["/run"][-1] for r in runs if r["/run"]]
    started = pd.to_datetime(
        pd.Series([h.get("started") for h in heads], dtype=object),
        utc=True,
        format="ISO8601",
        errors="coerce",
    ).dropna()
    when = started.min() if len(started) else pd.Timestamp(datetime.now(UTC))
    date = when.isoformat(timespec="seconds")
    commit = _most_common([h.get("git_commit") for h in heads], "")
    host = _most_common([h.get("host") for h in heads], socket.gethostname())
    return date, commit, host


def _window(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < MIN_RUNS:
        raise argparse.ArgumentTypeError(f"expected at least {MIN_RUNS} runs, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="python -m runner.nightly",
        description="Run the nightly sweep, compare its figures with the history, append it, "
        "print regressions and improvements, draw trend plots. Exit 1 on any regression.",
    )
    p.add_argument("--sweep", type=Path, default=DEFAULT_SWEEP, help="sweep file (nightly.yaml)")
    p.add_argument("--history", type=Path, default=DEFAULT_HISTORY, help="history CSV")
    p.add_argument(
        "--results",
        type=Path,
        metavar="DIR",
        help="recordings folder: run into it, or with --no-run reuse it "
        "(default results/nightly/<timestamp>; with --no-run the latest one)",
    )
    p.add_argument(
        "--window", type=_window, default=WINDOW, help=f"earlier runs per baseline ({WINDOW})"
    )
    p.add_argument("--no-run", action="store_true", help="reuse recorded files, run nothing")
    p.add_argument(
        "--trends", type=Path, default=NIGHTLY / "trends", help="folder of the trend plots"
    )
    return p


def nightly(args: argparse.Namespace, console: Console) -> int:
    from runner.report import efficiency

    history = read_history(args.history)  # a malformed history fails before the long run
    # Where it writes, checked before the long run: the history is appended to only when it is
    # a history file (read_history) or new, the plots' folder is replaced only when it is ours.
    _check_new_file(args.history, "--history")
    check_output(args.trends, TRENDS_OUTPUT, option="--trends")
    if args.no_run:
        folder = args.results or _latest_run(NIGHTLY)
        if not folder.is_dir():
            raise NightlyError(f"{folder}: no such folder (--results)")
    else:
        folder = _run_sweep(args.sweep, args.results, console)
    eff = efficiency([folder])
    if eff.skipped:
        path, reason = eff.skipped[0]
        raise NightlyError(f"{path}: {reason}")
    errors = [r["/error"][-1]["message"] if r["/error"] else "" for r in eff.runs]
    current = one_per_variant(eff.table.assign(error=errors))
    date, commit, host = _run_info(eff.runs)
    # A run judged again (--no-run on a folder already in the history) is compared with the
    # runs before it, not with itself, and is not appended a second time.
    if len(history):
        same = (history["date"].astype(str) == date) & (history["host"].astype(str) == host)
    else:
        same = pd.Series(False, index=history.index)
    earlier = history[~same]
    judged = judge(earlier, current, args.window, host=host)
    rows = history_rows(current, date=date, commit=commit, host=host)
    if same.any():
        rows = rows.iloc[0:0]
        note = f"this run is in {args.history} already: not appended again"
    else:
        append_history(args.history, rows)
        note = f"{len(rows)} rows appended to {args.history}"
    findings = [f for f in judged if f.kind in ("regression", "improvement")]
    if findings:
        console.print(_findings_table(findings))
    counts = {k: sum(f.kind == k for f in judged) for k in ("regression", "improvement")}
    steady = sum(f.kind == "steady" for f in judged)
    building = sum(f.kind == "building baseline" for f in judged)
    waiting = f" (fewer than {MIN_RUNS} earlier runs)" if building else ""
    console.print(
        f"{len(current)} variants: {counts['regression']} regressions, "
        f"{counts['improvement']} improvements, {steady} steady, {building} building "
        f"baseline{waiting}; {note}",
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    sweeps = sorted(set(current["sweep"].map(sweep_name)))
    if same.any() or not len(rows):
        everything = history
    else:
        everything = pd.concat([history, rows], ignore_index=True) if len(history) else rows
    with OutputFolder(args.trends, TRENDS_OUTPUT, option="--trends") as tmp:
        plots = trend_plots(everything, judged, tmp, sweeps, date)
        marker = {"kanoa": TRENDS_OUTPUT.signature, "date": date, "history": str(args.history)}
        (tmp / TRENDS_MARKER).write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")
    console.print(f"trend plots: {len(plots)} in {args.trends}", markup=False, highlight=False)
    return EXIT_REGRESSION if counts["regression"] else 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    console = Console()
    errors = Console(stderr=True, highlight=False, soft_wrap=True)
    try:
        return nightly(args, console)
    except (NightlyError, ProblemError) as e:
        errors.print(f"error: {e}", markup=False)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("nightly: interrupted\n")
        return 130
