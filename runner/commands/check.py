"""`kanoa check`: the summary of a problem as rich tables."""

from __future__ import annotations

import math

from rich.console import Console
from rich.table import Table

from kanoa.model import (
    AtomicTask,
    Distances,
    Mission,
    Problem,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.schedule import (
    allocation_rules,
    allocations,
    cluster_robots,
    count_allocations,
    unmeetable,
)
from runner.files.problem_file import read_problem

# One letter per distance source, explained under the table.
_SOURCE_MARK = {"given": "", "reverse": "r", "roadmap": "*", "euclidean": "e", "same": ""}


def check_summary(
    path: str, console: Console, *, roadmap_seed: int = 1, errors: Console | None = None
) -> None:
    problem = read_problem(path, errors or console)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites), seed=roadmap_seed)
    error = unmeetable(problem, mission, table)
    if error is not None:
        raise error
    for part in (
        _locations(problem),
        _robots(problem),
        _task_types(problem),
        _instances(mission),
        _constraints(problem),
        _distances(problem, mission, table),
        _allocation(problem, mission),
    ):
        console.print(part)
    console.print(
        f"[bold green]ok[/]: {problem.file}: {len(problem.locations)} locations, "
        f"{len(problem.robots)} robots, {len(problem.tasks)} task types, "
        f"{len(mission.instances)} instances ({len(mission.joint)} joint)"
    )


def _locations(problem: Problem) -> Table:
    t = Table(title="Locations", title_justify="left")
    for col in ("name", "x", "y", "description"):
        t.add_column(col, justify="right" if col in "xy" else "left")
    for loc in problem.locations:
        t.add_row(loc.name, f"{loc.x:g}", f"{loc.y:g}", loc.description or "")
    for o in problem.obstacles:
        t.add_row(f"[red]{o.name}[/]", f"{o.x0:g}..{o.x1:g}", f"{o.y0:g}..{o.y1:g}", "obstacle")
    return t


def _robots(problem: Problem) -> Table:
    t = Table(title="Robots", title_justify="left")
    recovers = any(c.recovery.kind != "continue" for r in problem.robots for c in r.capabilities)
    columns = ("robot", "start", "velocity", "task", "time", "success")
    for col in (*columns, "on failure") if recovers else columns:
        t.add_column(col, justify="right" if col in ("velocity", "time", "success") else "left")
    for r in problem.robots:
        for i, c in enumerate(r.capabilities):
            head = (r.name, r.start, f"{r.velocity:g}") if i == 0 else ("", "", "")
            row = [*head, c.task, f"{c.time:g}", f"{c.success:g}"]
            if recovers:
                kind, amount = c.recovery.kind, c.recovery.amount
                row.append(kind if kind == "continue" else f"{kind} {amount}")
            t.add_row(*row, end_section=i == len(r.capabilities) - 1)
    return t


def _task_types(problem: Problem) -> Table:
    t = Table(title="Task types", title_justify="left")
    for col in ("task", "kind", "robots needed / subtasks", "location", "constraints"):
        t.add_column(col)
    for task in problem.tasks:
        if isinstance(task, AtomicTask):
            t.add_row(task.name, "atomic", str(task.robots_needed), task.location or "", "")
        else:
            flags = [
                f for f, on in (("ordered", task.ordered), ("consecutive", task.consecutive)) if on
            ]
            t.add_row(
                task.name,
                "compound",
                ", ".join(task.subtasks),
                task.location or "",
                ", ".join(flags),
            )
    return t


def _instances(mission: Mission) -> Table:
    t = Table(title="Task instances", title_justify="left")
    windows = any(inst.window for inst in mission.instances)
    columns = ("instance", "type", "location", "robots", "after", "consecutive with")
    for col in (*columns, "window") if windows else columns:
        t.add_column(col, justify="right" if col == "robots" else "left")
    group = {i: g for g in mission.consecutive_groups for i in g}
    for inst in mission.instances:
        robots = f"{inst.robots_needed} joint" if inst.joint else str(inst.robots_needed)
        others = [i for i in group.get(inst.id, ()) if i != inst.id]
        row = [
            inst.id,
            inst.type,
            inst.location,
            robots,
            ", ".join(sorted(mission.predecessors[inst.id])),
            ", ".join(others),
        ]
        if windows:
            row.append(f"[{inst.window[0]}, {inst.window[1]}]" if inst.window else "")
        t.add_row(*row)
    return t


def _constraints(problem: Problem) -> Table:
    c = problem.constraints
    t = Table(title="Constraints", title_justify="left")
    t.add_column("constraint")
    t.add_column("value")
    rows: list[tuple[str, str]] = [
        ("time available", "unbounded" if c.time_available is None else str(c.time_available)),
        ("max idle per robot", "unbounded" if c.max_idle is None else str(c.max_idle)),
        ("every robot deployed", "yes" if c.all_deployed else "no"),
    ]
    for a in c.areas:
        bounds = []
        if a.low > float("-inf"):
            bounds.append(f"{a.axis} {'>' if a.low_strict else '>='} {a.low:g}")
        if a.high < float("inf"):
            bounds.append(f"{a.axis} {'<' if a.high_strict else '<='} {a.high:g}")
        rows.append((f"work area of {a.robot or 'all robots'}", " and ".join(bounds)))
    rows += [(f"allocate {a.task}", f"to {a.robot}") for a in c.assignments]
    rows += [(f"max tasks of {lim.robot or 'each robot'}", str(lim.limit)) for lim in c.task_limits]
    if c.min_success is not None:
        rows.append(("minimum success probability", f"{c.min_success:g}"))
    for key in ("allocations", "population", "evaluations"):
        if getattr(c, key) is not None:
            rows.append((f"search {key}", str(getattr(c, key))))
    for row in rows:
        t.add_row(*row)
    return t


def _distances(problem: Problem, mission: Mission, table: Distances) -> Table:
    sites = mission.sites
    starts = [r.start for r in problem.robots if r.start not in sites]
    origins = list(dict.fromkeys([*starts, *sites]))
    t = Table(
        title="Distances (row to column)",
        title_justify="left",
        caption="given unless marked: r reverse path, * roadmap around obstacles, e euclidean",
        caption_justify="left",
    )
    t.add_column("from")
    for s in sites:
        t.add_column(s, justify="right")
    for a in origins:
        cells = []
        for b in sites:
            if a == b:
                cells.append("0")
            elif (a, b) in table.table:
                cells.append(f"{table(a, b):g}{_SOURCE_MARK[table.source[(a, b)]]}")
            else:
                cells.append("")
        t.add_row(a, *cells)
    return t


def count_text(n: int) -> str:
    """An exact count with thousands separators, or rounded when it is too long to read."""
    if n < 10**15:
        return f"{n:,}"
    exponent = int(math.log10(n))
    # log10 of a huge integer can be off by one in the last place: correct with exact arithmetic
    if 10**exponent > n:
        exponent -= 1
    elif 10 ** (exponent + 1) <= n:
        exponent += 1
    lead = n // 10 ** (exponent - 3)
    return f"{lead // 1000}.{lead % 1000:03d}e{exponent} ({exponent + 1} digits)"


def _allocation(problem: Problem, mission: Mission) -> Table:
    """The exact size of the allocation space and the clusters of one valid allocation."""
    rules = allocation_rules(problem, mission)
    total = count_allocations(problem, rules)
    example = allocations(problem, 1, seed=0, rules=rules)[0]  # raises if none exists
    t = Table(
        title=f"Allocations: {count_text(total)} valid; clusters of one of them",
        title_justify="left",
    )
    t.add_column("cluster", justify="right")
    t.add_column("robots")
    t.add_column("instances")
    robot_order = tuple(r.name for r in problem.robots)
    for k, cluster in enumerate(cluster_robots(mission, example, robot_order), 1):
        t.add_row(
            str(k),
            ", ".join(cluster.robots),
            " ".join(f"{i}:{'+'.join(example.of[i])}" for i in cluster.instances),
        )
    return t
