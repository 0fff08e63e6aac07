"""Disjoint copies of a problem: n copies of its world, task types, robots and mission side by
side, far apart. For scaling experiments whose answer is known: when no robot can reach another
copy's tasks within the time available, a plan of the copies is one plan per copy, so the exact
front of the copies follows from the front of the problem (failure probabilities combine as
1 - prod(1 - f), idle and travel add up).

Copy 1 keeps every name; copy j > 1 names everything `<name>_<j>` (locations, obstacles, task
types, robots, mission tasks) and lies `shift * (j - 1)` further along x. Constraints that name
things are copied per copy (allocations, per-robot task limits, work areas, which move along x
with their copy); the rest hold for the whole (time available, max idle, all robots deployed,
task limits of every robot, the `system:` lines).
"""

from __future__ import annotations

import dataclasses

from kanoa.model.problem import (
    Area,
    AtomicTask,
    CompoundTask,
    Problem,
    Task,
)

DEFAULT_SHIFT = 300.0


def disjoint_copies(problem: Problem, n: int, *, shift: float = DEFAULT_SHIFT) -> Problem:
    """`n` copies of `problem` (n >= 1; 1 gives the problem itself, renamed)."""
    if n < 1:
        raise ValueError(f"at least one copy, not {n}")
    if problem.constraints.min_success is not None and n > 1:
        # success multiplies over the copies: the constraint has no copy-wise meaning
        raise ValueError("copies of a problem with a minimum success probability")
    copies = [_Copy(j, shift * (j - 1)) for j in range(1, n + 1)]
    robots = tuple(r.name for r in problem.robots)
    c = problem.constraints
    constraints = dataclasses.replace(
        c,
        areas=tuple(a for k in copies for a in k.areas(c.areas, robots)),
        assignments=tuple(
            dataclasses.replace(a, task=k.name(a.task), robot=k.name(a.robot))
            for k in copies
            for a in c.assignments
        ),
        task_limits=tuple(t for t in c.task_limits if t.robot is None)
        + tuple(
            dataclasses.replace(t, robot=k.name(t.robot))
            for k in copies
            for t in c.task_limits
            if t.robot is not None
        ),
    )
    return Problem(
        problem.name if n == 1 else f"{problem.name}-x{n}",
        tuple(
            dataclasses.replace(loc, name=k.name(loc.name), x=loc.x + k.dx)
            for k in copies
            for loc in problem.locations
        ),
        tuple(
            dataclasses.replace(p, source=k.name(p.source), target=k.name(p.target))
            for k in copies
            for p in problem.paths
        ),
        tuple(
            dataclasses.replace(o, name=k.name(o.name), x0=o.x0 + k.dx, x1=o.x1 + k.dx)
            for k in copies
            for o in problem.obstacles
        ),
        tuple(k.task(t) for k in copies for t in problem.tasks),
        tuple(
            dataclasses.replace(
                r,
                name=k.name(r.name),
                start=k.name(r.start),
                capabilities=tuple(
                    dataclasses.replace(cap, task=k.name(cap.task)) for cap in r.capabilities
                ),
            )
            for k in copies
            for r in problem.robots
        ),
        tuple(
            dataclasses.replace(
                m,
                name=k.name(m.name),
                task=k.name(m.task),
                location=None if m.location is None else k.name(m.location),
                locations=(
                    None
                    if m.locations is None
                    else tuple(None if x is None else k.name(x) for x in m.locations)
                ),
            )
            for k in copies
            for m in problem.mission
        ),
        constraints,
        problem.file,
    )


@dataclasses.dataclass(frozen=True)
class _Copy:
    j: int
    dx: float

    def name(self, name: str) -> str:
        return name if self.j == 1 else f"{name}_{self.j}"

    def task(self, t: Task) -> Task:
        location = None if t.location is None else self.name(t.location)
        if isinstance(t, AtomicTask):
            return dataclasses.replace(t, name=self.name(t.name), location=location)
        assert isinstance(t, CompoundTask)
        subtasks = tuple(self.name(s) for s in t.subtasks)
        return dataclasses.replace(t, name=self.name(t.name), subtasks=subtasks, location=location)

    def areas(self, areas: tuple[Area, ...], robots: tuple[str, ...]) -> list[Area]:
        """Work areas of this copy's robots: bounds on x move with the copy, so an x bound of
        every robot becomes one per robot of the copy; y bounds of every robot hold once."""
        out = []
        for a in areas:
            if a.axis == "y" and a.robot is None:
                if self.j == 1:
                    out.append(a)
                continue
            moved = (
                a
                if a.axis == "y"
                else dataclasses.replace(a, low=a.low + self.dx, high=a.high + self.dx)
            )
            for r in (a.robot,) if a.robot is not None else robots:
                out.append(dataclasses.replace(moved, robot=self.name(r)))
        return out
