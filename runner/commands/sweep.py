"""`kanoa sweep FILE`: expand, then run (or list) the variants; print a summary table.

Exit codes: 0 every variant finished, 1 some variant failed or hit a limit (the table shows
all), 2 bad input (the sweep file, the arguments, the output folder), 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from kanoa.model import ProblemError
from runner.execute import Outcome, SweepSummary, run_sweep
from runner.files.sweep_folder import check_sweep_folder, latest_sweep_folder
from runner.sweep import (
    dry_run_table,
    expand,
    load_sweep,
    process_address_space_mb,
    select_variants,
)

EXIT_FAILED = 1


def sweep_command(args: argparse.Namespace, console: Console, errors: Console) -> int:
    if args.scheduler and args.backend != "dask":
        raise ProblemError(
            f"applies to --backend dask only (the backend is {args.backend})",
            f"--scheduler {args.scheduler}",
        )
    # Every error of the file before any work starts. A memory limit that a variant's process
    # (forked from a worker holding the runner's modules, as this process does) already
    # exceeds could never be met.
    sweep = load_sweep(args.sweep, memory_floor_mb=process_address_space_mb())
    variants = select_variants(expand(sweep), args.only or ())
    base = Path("results") / sweep.name
    # the folder first: a --resume with nothing to resume is an error of a dry run too
    if args.out:
        folder = Path(args.out)
        if args.resume and not (folder.is_dir() and any(folder.iterdir())):
            raise ProblemError("is no earlier output to resume", f"--out {folder}")
    elif args.resume:
        folder = latest_sweep_folder(base, sweep.name)
    else:
        folder = base / time.strftime("%Y%m%d-%H%M%S")
    if args.dry_run:
        console.print(dry_run_table(variants))
        console.print(f"{len(variants)} variants", markup=False)
        return 0
    if not args.no_record:
        folder = check_sweep_folder(folder, sweep.name)
    summary = run_sweep(
        variants,
        sweep.name,
        folder,
        jobs=args.jobs,
        force=args.force,
        backend=args.backend,
        scheduler=args.scheduler,
        console=console,
        record=not args.no_record,
        sweep_file=str(args.sweep),
    )
    console.print(_summary(summary))
    failed = [o for o in summary.outcomes if o.status != "ok"]
    no_plan = [o for o in summary.outcomes if _status(o) == "no plan"]
    console.print(
        f"{len(summary.outcomes)} run, {len(summary.skipped)} skipped, {len(failed)} failed"
        + (f", {len(no_plan)} found no plan" if no_plan else "")
        + f" in {summary.seconds:.1f} s; "
        + (
            "not recorded"
            if args.no_record
            else f"recordings in {summary.folder} ({summary.recording_seconds:.1f} s CPU)"
        ),
        markup=False,
    )
    if not args.no_record:
        # one line whatever the width: it is to be copied
        console.print(f"report: {_report_command(summary.folder)}", markup=False, soft_wrap=True)
    return EXIT_FAILED if failed else 0


def _report_command(folder: Path) -> str:
    """How to report this run: through make when the sweep was run by make."""
    if os.environ.get("MAKELEVEL"):
        return f"make report RESULTS={folder}"
    return f"kanoa report {folder}"


def _status(o: Outcome) -> str:
    """As the report says it: a variant that finished with an empty front found no plan."""
    return "no plan" if o.status == "ok" and o.front_points == 0 else o.status


def _summary(summary: SweepSummary) -> Table:
    t = Table(title="Sweep", title_justify="left")
    for col in ("variant", "status", "front", "seconds", "reason"):
        t.add_column(col, justify="right" if col in ("front", "seconds") else "left")
    for o in sorted(summary.outcomes, key=lambda o: o.variant):
        front = "" if o.front_points is None else str(o.front_points)
        t.add_row(o.variant, _status(o), front, f"{o.seconds:.1f}", o.reason or "")
    for name in summary.skipped:
        t.add_row(name, "skipped", "", "", "recorded before")
    return t
