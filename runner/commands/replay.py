"""`kanoa replay`: the modes, their arguments and their exit codes."""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.console import Console

from runner.arguments import EXIT_BAD_INPUT
from runner.record import RecordError, read_recording
from runner.replay.compare import EXIT_DIFFERENCES, ReplayError, differences_table, replay
from runner.replay.show import (
    draw_plan,
    event_tables,
    extract_model,
    find_model,
    front_plan,
    plan_table,
    recorded_windows,
    replanned_plan,
)

# ---- the command


def _line(console: Console, text: str) -> None:
    """Plain text: no markup, emoji codes or highlighting read into paths and messages, and
    never wrapped (an error stays one line, a command stays pasteable)."""
    console.print(text, markup=False, highlight=False, emoji=False, soft_wrap=True)


def _argument_error(args: argparse.Namespace) -> str | None:
    if args.extract is not None and args.model is None:
        return "--extract DIR needs --model HASH (the model to write)"
    if args.model is not None and args.extract is None:
        return "--model HASH needs --extract DIR (where to write it)"
    if args.out is not None and args.plan is None:
        return "--out PATH goes with --plan N"
    if args.replanned and args.plan is None:
        return "--replanned goes with --plan N"
    modes = [
        name
        for name, given in (
            ("--list", args.list),
            ("--model", args.model is not None),
            ("--plan", args.plan is not None),
            ("--models-only", args.models_only),
        )
        if given
    ]
    if len(modes) > 1:
        return f"{' and '.join(modes)} cannot be combined: choose one"
    return None


def replay_command(args: argparse.Namespace, console: Console, errors: Console) -> int:
    """`kanoa replay FILE [--list] [--model HASH --extract DIR] [--plan N [--out PATH]]
    [--models-only]`: 0 no differences, 1 differences, 2 bad input."""
    wrong = _argument_error(args)
    if wrong is not None:
        _line(errors, f"error: {args.file}: {wrong}")
        return EXIT_BAD_INPUT
    try:
        run = read_recording(args.file)
        if args.list:
            for table in event_tables(run):
                console.print(table)
            return 0
        if args.model is not None:
            done = extract_model(find_model(run, args.model), Path(args.extract))
            prism, props = done.prism, done.props
            if not done.kept:
                _line(console, f"wrote {prism} and {props}")
            elif len(done.kept) == 2:
                _line(console, f"{prism} and {props} already there (the same content)")
            else:
                (new,) = {prism, props} - set(done.kept)
                _line(console, f"wrote {new} ({done.kept[0]} already there)")
            _line(console, f"storm --prism {prism} --prop {props}")
            return 0
        if args.plan is not None:
            which = "replanned" if args.replanned else "plan"
            plan, marks = (
                replanned_plan(run, args.plan)
                if args.replanned
                else (front_plan(run, args.plan), None)
            )
            out = (
                Path(args.out)
                if args.out
                else Path(f"{Path(args.file).stem}-{which}-{args.plan}.png")
            )
            o = plan.objectives
            point = (
                f"replanned point {args.plan} (failure of what is still to come"
                if args.replanned
                else f"front point {args.plan} (failure probability"
            )
            title = (
                f"{run.path.name}, {point} {o.failure_probability:.4f}), "
                f"idle {o.idle:g}, travel {o.travel:g}"
            )
            draw_plan(plan, out, title, recorded_windows(run, plan), marks)
            console.print(plan_table(plan))
            _line(console, f"plan {args.plan} drawn in {out}")
            return 0
        report = replay(run, models_only=args.models_only)
    except (RecordError, ReplayError) as e:
        _line(errors, f"error: {e}")
        return EXIT_BAD_INPUT
    except OSError as e:  # an output that cannot be written (a file where a folder should be)
        target = e.filename or args.extract or args.out or args.file
        _line(errors, f"error: {target}: {e.strerror or e}")
        return EXIT_BAD_INPUT
    for note in report.notes:
        _line(console, f"note: {note}")
    if report.differences:
        console.print(differences_table(report.differences))
    _line(console, report.summary)
    return EXIT_DIFFERENCES if report.differences else 0
