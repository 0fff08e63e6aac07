"""Choosing variants by name (`kanoa sweep --only`) and showing them (`--dry-run`)."""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence

from rich.table import Table

from kanoa.model import ProblemError
from runner.sweep.model import Variant


def select_variants(variants: Sequence[Variant], patterns: Sequence[str]) -> list[Variant]:
    """The variants whose name (with its seed, `floor36-s2`, or without, `floor36`) matches
    one of the glob patterns (fnmatch, as `pytest -k` selects tests by name); all of them when
    there are no patterns. A pattern that matches nothing is an error: a typo would
    otherwise run an empty sweep."""
    if not patterns:
        return list(variants)
    for pattern in patterns:
        if not any(_selected(v, pattern) for v in variants):
            names = ", ".join(sorted({_family(v) for v in variants}))
            raise ProblemError(f"matches no variant (the variants: {names})", f"--only {pattern}")
    return [v for v in variants if any(_selected(v, p) for p in patterns)]


def _family(v: Variant) -> str:
    """The variant's name without its seed."""
    return v.name.removesuffix(f"-s{v.seed}")


def _selected(v: Variant, pattern: str) -> bool:
    return fnmatch.fnmatchcase(v.name, pattern) or fnmatch.fnmatchcase(_family(v), pattern)


def dry_run_table(variants: Sequence[Variant]) -> Table:
    """The expanded variants, one row each, as `kanoa sweep FILE --dry-run` shows them."""
    table = Table(title=f"{len(variants)} variants")
    for column, justify in (
        ("variant", "left"),
        ("instances", "right"),
        ("robots", "right"),
        ("time available", "right"),
        ("max idle", "right"),
        ("strategy", "left"),
        ("population", "right"),
        ("generations", "right"),
        ("semantics", "left"),
        ("seed", "right"),
        ("time limit", "right"),
        ("memory", "right"),
    ):
        # the variant's name whole: it is what --only selects by
        table.add_column(
            column,
            justify=justify,  # type: ignore[arg-type]
            no_wrap=column == "variant",
            min_width=max((len(v.name) for v in variants), default=0)
            if column == "variant"
            else None,
        )
    for v in variants:
        c = v.problem.constraints
        s = v.settings
        table.add_row(
            v.name,
            str(v.instance_count),
            str(v.robot_count),
            _show(c.time_available),
            _show(c.max_idle),
            s.strategy,
            str(s.population),
            str(s.generations),
            v.semantics,
            str(v.seed),
            "-" if v.process_seconds is None else f"{v.process_seconds:g} s",
            "-" if v.memory_limit_mb is None else f"{v.memory_limit_mb} MiB",
        )
    return table


def _show(value: int | None) -> str:
    return "-" if value is None else str(value)
