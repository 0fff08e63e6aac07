"""`kanoa sweep FILE`: expand, then run (or list) the variants; print a summary table."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from runner.execute import SweepSummary, run_sweep
from runner.sweep import dry_run_table, expand, load_sweep


def sweep_command(args: argparse.Namespace, console: Console, errors: Console) -> int:
    sweep = load_sweep(args.sweep)  # every error of the file before any work starts
    variants = expand(sweep)
    if args.dry_run:
        console.print(dry_run_table(variants))
        console.print(f"{len(variants)} variants", markup=False)
        return 0
    base = Path("results") / sweep.name
    if args.out:
        folder = Path(args.out)
    elif args.resume and base.is_dir() and any(p.is_dir() for p in base.iterdir()):
        folder = max(p for p in base.iterdir() if p.is_dir())
    else:
        folder = base / time.strftime("%Y%m%d-%H%M%S")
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
    )
    console.print(_summary(summary))
    failed = [o for o in summary.outcomes if o.status != "ok"]
    console.print(
        f"{len(summary.outcomes)} run, {len(summary.skipped)} skipped, {len(failed)} failed "
        f"in {summary.seconds:.1f} s; "
        + (
            "not recorded"
            if args.no_record
            else f"recordings in {summary.folder} ({summary.recording_seconds:.1f} s CPU)"
        ),
        markup=False,
    )
    return 0


def _summary(summary: SweepSummary) -> Table:
    t = Table(title="Sweep", title_justify="left")
    for col in ("variant", "status", "seconds", "reason"):
        t.add_column(col, justify="right" if col == "seconds" else "left")
    for o in sorted(summary.outcomes, key=lambda o: o.variant):
        t.add_row(o.variant, o.status, f"{o.seconds:.1f}", o.reason or "")
    for name in summary.skipped:
        t.add_row(name, "skipped", "", "recorded before")
    return t
