"""Validation of a problem model: names, structure, then values.

Checks run in three phases (names, structure, values) because later checks need the earlier ones
to hold (a cycle cannot be found through an unknown task). Within a phase the error that stands
first in the file is raised, so a user fixes the file top to bottom.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

from kanoa.model import (
    AtomicTask,
    CompoundTask,
    MissionTask,
    Path,
    Pos,
    Problem,
    ProblemError,
    first_error,
)

Check = Callable[[Problem], Iterator[ProblemError]]


def validate(problem: Problem) -> None:
    """Raise the first ProblemError of the problem, or return if it is well formed."""
    for phase in (_NAMES, _STRUCTURE, _VALUES):
        error = first_error(e for check in phase for e in check(problem))
        if error is not None:
            raise error


def _duplicates(
    problem: Problem, kind: str, items: Iterable[tuple[str, Pos | None]]
) -> Iterator[ProblemError]:
    seen: dict[str, Pos | None] = {}
    for name, pos in items:
        if name in seen:
            first = seen[name]
            where = f" (first defined at line {first.line})" if first else ""
            yield problem.error(f"duplicate {kind} {name!r}{where}", pos)
        else:
            seen[name] = pos


def _unique_names(problem: Problem) -> Iterator[ProblemError]:
    yield from _duplicates(
        problem, "location", ((x.name, x.pos.get("name")) for x in problem.locations)
    )
    yield from _duplicates(
        problem, "obstacle", ((x.name, x.pos.get("name")) for x in problem.obstacles)
    )
    yield from _duplicates(problem, "task", ((x.name, x.pos.get("name")) for x in problem.tasks))
    yield from _duplicates(problem, "robot", ((x.name, x.pos.get("name")) for x in problem.robots))
    yield from _duplicates(
        problem, "mission task", ((x.name, x.pos.get("name")) for x in problem.mission)
    )
    for m in problem.mission:
        if "/" in m.name:  # '/' joins instance ids (m3/1/0), so 'm3/0' could name two instances
            yield problem.error(
                f"mission task name {m.name!r} contains '/', which separates instance ids",
                m.pos.get("name"),
            )
    # A path given again with the same distance is harmless (one of the original tool's
    # files repeats 225 of them); with another distance it is a contradiction.
    first: dict[tuple[str, str], Path] = {}
    for p in problem.paths:
        was = first.setdefault((p.source, p.target), p)
        if was is not p and was.distance != p.distance:
            where = was.pos.get("source")
            yield problem.error(
                f"path '{p.source} to {p.target}' given again with distance {p.distance:g}"
                + (f" (line {where.line} says {was.distance:g})" if where else ""),
                p.pos.get("distance") or p.pos.get("source"),
            )
    for robot in problem.robots:
        yield from _duplicates(
            problem,
            f"capability of robot {robot.name}:",
            ((c.task, c.pos.get("task")) for c in robot.capabilities),
        )


def _known_names(problem: Problem) -> Iterator[ProblemError]:
    def location(name: str | None, pos: Pos | None) -> Iterator[ProblemError]:
        if name is not None and name not in problem.location:
            yield problem.error(f"unknown location {name!r}", pos)

    for p in problem.paths:
        yield from location(p.source, p.pos.get("source"))
        yield from location(p.target, p.pos.get("target"))
    for t in problem.tasks:
        yield from location(t.location, t.pos.get("location"))
        if isinstance(t, CompoundTask):
            for i, sub in enumerate(t.subtasks):
                if sub not in problem.task:
                    yield problem.error(f"unknown task {sub!r}", t.pos.get(f"subtasks[{i}]"))
    for r in problem.robots:
        yield from location(r.start, r.pos.get("start"))
        for c in r.capabilities:
            task = problem.task.get(c.task)
            if task is None:
                yield problem.error(f"unknown task {c.task!r}", c.pos.get("task"))
            elif not isinstance(task, AtomicTask):
                yield problem.error(
                    f"robots can only do atomic tasks, {c.task!r} is compound", c.pos.get("task")
                )
    for m in problem.mission:
        yield from _mission_task_names(problem, m, location)
    c = problem.constraints
    for a in c.areas:
        if a.robot is not None and a.robot not in problem.robot:
            yield problem.error(f"unknown robot {a.robot!r}", a.pos.get("robot"))
    mission_names = {m.name for m in problem.mission}
    for a in c.assignments:
        if a.task not in mission_names and not isinstance(problem.task.get(a.task), AtomicTask):
            yield problem.error(
                f"unknown mission task or atomic task {a.task!r}", a.pos.get("task")
            )
        if a.robot not in problem.robot:
            yield problem.error(f"unknown robot {a.robot!r}", a.pos.get("robot"))
    for limit in c.task_limits:
        if limit.robot is not None and limit.robot not in problem.robot:
            yield problem.error(f"unknown robot {limit.robot!r}", limit.pos.get("robot"))


def _mission_task_names(
    problem: Problem,
    m: MissionTask,
    location: Callable[[str | None, Pos | None], Iterator[ProblemError]],
) -> Iterator[ProblemError]:
    task = problem.task.get(m.task)
    atomic_form = m.form.startswith("atomic")
    if task is None:
        yield problem.error(f"unknown task {m.task!r}", m.pos.get("task"))
    elif atomic_form and not isinstance(task, AtomicTask):
        yield problem.error(
            f"{m.task!r} is a compound task; write '{m.name}: compound task {m.task} ...'",
            m.pos.get("task"),
        )
    elif not atomic_form and not isinstance(task, CompoundTask):
        yield problem.error(
            f"{m.task!r} is an atomic task; write '{m.name}: atomic task {m.task} at ...'",
            m.pos.get("task"),
        )
    yield from location(m.location, m.pos.get("location"))
    for i, loc in enumerate(m.locations or ()):
        yield from location(loc, m.pos.get(f"locations[{i}]"))


def _compound_shape(problem: Problem) -> Iterator[ProblemError]:
    # One subtask is allowed, as the language's grammar allows it (spec §1): the original
    # tool's files wrap single tasks so. None cannot be written.
    for t in problem.tasks:
        if isinstance(t, CompoundTask) and not t.subtasks:
            yield problem.error(f"compound task {t.name!r} has no subtasks", t.pos.get("name"))


MAX_NESTING = 64  # compound tasks deeper than this are a mistake, and recursion has limits


def _cycles(problem: Problem) -> Iterator[ProblemError]:
    """Cycles among compound tasks, and nesting too deep; iterative, so any input is safe."""
    state: dict[str, int] = {}  # 1 = on the current path, 2 = done
    depth: dict[str, int] = {}  # levels of compound tasks from here down (atomic: 0)
    reported: set[frozenset[str]] = set()
    for root in problem.tasks:
        if root.name in state:
            continue
        path = [root.name]
        state[root.name] = 1
        pending = [iter(enumerate(_subtasks(problem, root.name)))]
        while pending:
            task = problem.task[path[-1]]
            step = next(pending[-1], None)
            if step is None:
                name = path.pop()
                pending.pop()
                state[name] = 2
                subs = _subtasks(problem, name)
                depth[name] = 1 + max((depth.get(x, 0) for x in subs), default=-1)
                if depth[name] == MAX_NESTING + 1:
                    yield problem.error(
                        f"compound task {name!r} nests more than {MAX_NESTING} levels deep",
                        task.pos.get("name"),
                    )
                continue
            i, sub = step
            if state.get(sub) == 1:
                cycle = [*path[path.index(sub) :], sub]
                if frozenset(cycle) not in reported:
                    reported.add(frozenset(cycle))
                    yield problem.error(
                        f"compound task {sub!r} contains itself: {' -> '.join(cycle)}",
                        task.pos.get(f"subtasks[{i}]"),
                    )
            elif sub not in state:
                state[sub] = 1
                path.append(sub)
                pending.append(iter(enumerate(_subtasks(problem, sub))))


def _subtasks(problem: Problem, name: str) -> tuple[str, ...]:
    task = problem.task[name]
    return task.subtasks if isinstance(task, CompoundTask) else ()


def _mission_locations(problem: Problem) -> Iterator[ProblemError]:
    for m in problem.mission:
        task = problem.task[m.task]
        if isinstance(task, CompoundTask) and m.locations is not None:
            n = len(task.subtasks)
            if len(m.locations) != n:
                yield problem.error(
                    f"{m.task!r} has {n} subtasks but the location list of {m.name!r} "
                    f"has {len(m.locations)} entries",
                    m.pos.get("locations"),
                )
                continue
        yield from _leaves_have_locations(problem, m)


def _leaves_have_locations(problem: Problem, m: MissionTask) -> Iterator[ProblemError]:
    if m.form in ("atomic_at", "compound_at", "compound_at_list"):
        return
    if m.form == "compound_at_but" and m.location is not None:
        return

    def missing(name: str, inherited: str | None) -> str | None:
        task = problem.task[name]
        here = task.location or inherited
        if isinstance(task, AtomicTask):
            return None if here else name
        for sub in task.subtasks:
            found = missing(sub, here)
            if found:
                return found
        return None

    task = problem.task[m.task]
    if isinstance(task, AtomicTask):
        bad = missing(m.task, None)
    else:
        bad = None
        for i, sub in enumerate(task.subtasks):
            given = m.locations[i] if m.locations else None
            bad = bad or missing(sub, given or task.location)
    if bad:
        yield problem.error(
            f"mission task {m.name!r} has no location for {bad!r}: give one with 'at'",
            m.pos.get("task"),
        )


def _values(problem: Problem) -> Iterator[ProblemError]:
    for p in problem.paths:
        if p.distance < 0:
            yield problem.error(f"negative distance {p.distance:g}", p.pos.get("distance"))
    for o in problem.obstacles:
        if o.x0 == o.x1 or o.y0 == o.y1:
            yield problem.error(f"obstacle {o.name!r} has no area", o.pos.get("name"))
    for loc in problem.locations:
        for o in problem.obstacles:
            if o.contains(loc.x, loc.y):
                yield problem.error(
                    f"location {loc.name!r} lies inside obstacle {o.name!r}", loc.pos.get("name")
                )
    for t in problem.tasks:
        if isinstance(t, AtomicTask) and t.robots_needed < 1:
            yield problem.error(
                f"{t.name!r} needs at least 1 robot, not {t.robots_needed}",
                t.pos.get("robots_needed"),
            )
    for r in problem.robots:
        if r.velocity <= 0:
            yield problem.error(
                f"velocity of robot {r.name!r} must be positive, not {r.velocity:g}",
                r.pos.get("velocity"),
            )
        for c in r.capabilities:
            if c.time < 0:
                yield problem.error(
                    f"negative time required {c.time:g} for {r.name} doing {c.task}",
                    c.pos.get("time"),
                )
            if not 0 <= c.success <= 1:
                yield problem.error(
                    f"success probability {c.success:g} of {r.name} doing {c.task} "
                    "is outside [0, 1]",
                    c.pos.get("success"),
                )
            if c.recovery.amount < 0:
                what = "retry count" if c.recovery.kind == "retry" else "help delay"
                yield problem.error(
                    f"negative {what} {c.recovery.amount} of {r.name} doing {c.task}",
                    c.recovery.pos.get("amount"),
                )
    yield from _constraint_values(problem)


def _constraint_values(problem: Problem) -> Iterator[ProblemError]:
    c = problem.constraints
    for key in ("time_available", "max_idle"):
        value = getattr(c, key)
        if value is not None and value < 0:
            yield problem.error(f"negative {key.replace('_', ' ')} {value}", c.pos.get(key))
    if c.min_success is not None and not 0 <= c.min_success <= 1:
        yield problem.error(
            f"minimum success probability {c.min_success:g} is outside [0, 1]",
            c.pos.get("min_success"),
        )
    for key in ("allocations", "population", "evaluations"):
        value = getattr(c, key)
        if value is not None and value < 1:
            yield problem.error(
                f"system {key} must be at least 1, not {value}", c.pos.get(f"system_{key}")
            )
    for a in c.areas:
        if a.low > a.high:
            yield problem.error(
                f"empty work area: {a.axis} between {a.low:g} and {a.high:g}", a.pos.get("low")
            )
    for limit in c.task_limits:
        if limit.limit < 0:
            yield problem.error(f"negative task limit {limit.limit}", limit.pos.get("limit"))
    for m in problem.mission:
        if m.window is None:
            continue
        opens, closes = m.window
        if opens < 0:
            yield problem.error(
                f"window [{opens}, {closes}] of {m.name} opens before time 0",
                m.pos.get("window.open"),
            )
        elif closes < opens:
            yield problem.error(
                f"inverted window [{opens}, {closes}] of {m.name}: it closes before it opens",
                m.pos.get("window.close"),
            )
        elif closes == opens:
            yield problem.error(
                f"empty window [{opens}, {closes}] of {m.name}: no task fits in it",
                m.pos.get("window.close"),
            )


def _capabilities(problem: Problem) -> Iterator[ProblemError]:
    used: dict[str, MissionTask] = {}
    for m in problem.mission:
        for leaf in problem.leaf_types(m.task):
            capable = problem.capable_robots(leaf)
            if not capable:
                yield problem.error(
                    f"no robot can do {leaf!r}, needed by mission task {m.name!r}",
                    m.pos.get("task"),
                )
            used.setdefault(leaf, m)
    for leaf in used:
        task = problem.task[leaf]
        assert isinstance(task, AtomicTask)
        capable = problem.capable_robots(leaf)
        if capable and task.robots_needed > len(capable):
            yield problem.error(
                f"{leaf!r} needs {task.robots_needed} robots but only {len(capable)} can do it "
                f"({', '.join(capable)})",
                task.pos.get("robots_needed"),
            )
    mission = {m.name: m for m in problem.mission}
    for a in problem.constraints.assignments:
        leaves = set(problem.leaf_types(mission[a.task].task if a.task in mission else a.task))
        robot = problem.robot[a.robot]
        if not any(robot.can_do(leaf) for leaf in leaves):
            yield problem.error(
                f"robot {a.robot!r} cannot do any task of {a.task!r}", a.pos.get("robot")
            )


_NAMES: tuple[Check, ...] = (_unique_names, _known_names)
_STRUCTURE: tuple[Check, ...] = (_compound_shape, _cycles)
_VALUES: tuple[Check, ...] = (_mission_locations, _values, _capabilities)
