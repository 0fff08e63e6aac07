"""`kanoa bound PROBLEM [--front FRONT.csv]`: the proven ideal point (each objective's lower
bound, kanoa/exact/bounds.py) and, for a front, the proven gap of its best value in each
objective."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from kanoa.exact import (
    OBJECTIVES,
    ConstraintModel,
    Gap,
    IdealPoint,
    NotModelled,
    Solution,
    ideal_point,
)
from kanoa.model import ProblemError, distances, expand_mission, needed_pairs
from kanoa.schedule import Allocation, Orders, check_supported, semantics_named
from runner.files import read_input, write_text
from runner.files.fronts import read_front
from runner.files.problem_file import read_problem

NAMES = {"failure": "failure probability", "idle": "idle", "travel": "travel"}


def bound_command(
    problem_path: str,
    *,
    front: str | None,
    time_limit: float,
    semantics: str,
    out: str | None,
    roadmap_seed: int = 1,
    console: Console,
    errors: Console,
) -> int:
    problem = read_problem(problem_path, errors)
    points = read_front(front) if front else None
    sem = semantics_named(semantics)
    check_supported(problem, sem)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites), seed=roadmap_seed)
    try:
        model = ConstraintModel(problem, mission, table, sem)
    except NotModelled as e:
        raise ProblemError(str(e), problem.file) from None
    hints = _hints(front, model) if front else {}
    try:
        ideal = ideal_point(
            problem, mission, table, sem, time_limit=time_limit, hints=hints, model=model
        )
    except ValueError as e:
        errors.print(f"{problem.file}: {e}", markup=False)
        return 3
    gaps = ideal.gaps(points) if points else {}
    below = next((name for name, gap in gaps.items() if gap.below), None)
    if below is not None:  # better than proven possible: the front is not this problem's
        errors.print(f"error: {front}: {NAMES[below]} {gaps[below]}", markup=False)
        return 2
    console.print(_table(ideal, points, gaps))
    for name, gap in gaps.items():
        console.print(f"{NAMES[name]}: {gap}", markup=False, soft_wrap=True)
    target = Path(out) if out else Path("results") / "bound" / f"{problem.name}.json"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ProblemError(f"cannot create the output folder: {e.strerror}", str(target)) from None
    content = {
        "problem": problem.name,
        "semantics": sem.name,
        "time_limit": time_limit,
        "ideal": ideal.to_json(),
        **(
            {"front": str(front), "gaps": {k: g.to_json() for k, g in gaps.items()}}
            if points
            else {}
        ),
    }
    write_text(target, json.dumps(content, indent=2) + "\n")
    console.print(f"written to {target}", markup=False, soft_wrap=True)
    return 0


def _table(ideal: IdealPoint, points: object, gaps: dict[str, Gap]) -> Table:
    t = Table(title="Proven lower bounds (the ideal point)", title_justify="left")
    for col in (
        "objective",
        "lower bound",
        "from",
        "best plan found",
        *(["front's best", "gap"] if points else []),
    ):
        t.add_column(col, justify="left" if col in ("objective", "from") else "right")
    for k, name in enumerate(OBJECTIVES):
        b = ideal.bounds[name]
        row = [NAMES[name], f"{b.lower:.9g}", b.source, "" if b.best is None else f"{b.best:.9g}"]
        if points:
            best = min(p[k] for p in points)  # type: ignore[attr-defined]
            gap = gaps[name]
            row += [
                f"{best:.9g}",
                f"+{gap.absolute:g}" if gap.relative is None else f"{100 * gap.relative:.1f}%",
            ]
        t.add_row(*row)
    return t


def _hints(front: str, model: ConstraintModel) -> dict[str, Solution]:
    """Per objective, the front's plan best in it as a hint, where the file gives plans (a
    pareto.csv of kanoa solve names each point's allocation and orders)."""
    rows = list(
        csv.DictReader(
            line for line in read_input(front, "the front").splitlines() if not line.startswith("#")
        )
    )
    plans = []
    for row in rows:
        alloc, orders = row.get("allocation"), row.get("orders")
        if not alloc or not orders:
            return {}
        try:
            allocation = Allocation(
                tuple(
                    (i, tuple(rs.split("+")))
                    for i, rs in (pair.split("=", 1) for pair in alloc.split())
                )
            )
            sequences = tuple(
                (r.strip(), tuple(seq.split()))
                for r, seq in (part.split(":", 1) for part in orders.split("|"))
            )
            vector = tuple(float(row[c]) for c in ("failure_probability", "idle", "travel"))
        except (ValueError, KeyError):
            return {}
        plans.append((vector, allocation, Orders(sequences)))
    hints = {}
    for k, name in enumerate(OBJECTIVES):
        if plans:
            _, allocation, orders = min(plans, key=lambda p: p[0][k])
            try:
                hints[name] = model.hint_of(allocation, orders)
            except (KeyError, ValueError):
                return {}
    return hints
