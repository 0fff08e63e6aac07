"""Independent parts of a problem, and the sub-problem of some of its robots and mission tasks.

Robots and mission tasks are linked when the robot may do one of the task's instances (its
capability and its work area: the allocation rules) or an `allocate` line forces it on one.
Every other rule stays inside these links: joint instances need robots that may each do them,
ordered and consecutive compound tasks are inside one mission task, and the global rules (task
limits, all robots deployed) are per robot, as are time available and max idle. So the
connected parts can be planned apart: a plan of the problem is one plan per part, its success
the product of theirs, its idle and travel their sums. Only a minimum success probability
spans the parts; it applies to the combination, so a part's sub-problem leaves it out.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

from kanoa.model import Mission, Problem, expand_mission
from kanoa.schedule.allocate import Rules, allocation_rules


@dataclass(frozen=True)
class Part:
    robots: tuple[str, ...]  # in problem order
    mission_tasks: tuple[str, ...]  # in mission order
    instances: tuple[str, ...]  # in mission order


def independent_parts(
    problem: Problem, mission: Mission | None = None, rules: Rules | None = None
) -> tuple[Part, ...]:
    """The connected parts, ordered by their first mission task (robots that may do nothing
    come last, one part each)."""
    mission = mission or expand_mission(problem)
    rules = rules or allocation_rules(problem, mission)
    parent: dict[str, str] = {}

    def find(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def union(a: str, b: str) -> None:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[rb] = ra

    # robots and mission tasks share one name space here, kept apart by a prefix
    for m in problem.mission:
        parent.setdefault("m:" + m.name, "m:" + m.name)
    for r in problem.robots:
        parent.setdefault("r:" + r.name, "r:" + r.name)
    # an `allocate` line links its robot even where the robot may not work: the rule stays in
    # the part, which then has no allocation, as the problem has none
    for inst, eligible, forced in zip(
        mission.instances, rules.eligible, rules.required, strict=True
    ):
        for r in (*eligible, *sorted(forced)):
            union("m:" + inst.mission_task, "r:" + r)
    groups: dict[str, tuple[list[str], list[str]]] = {}
    for m in problem.mission:
        groups.setdefault(find("m:" + m.name), ([], []))[1].append(m.name)
    for r in problem.robots:
        groups.setdefault(find("r:" + r.name), ([], []))[0].append(r.name)
    by_task: dict[str, list[str]] = {}
    for inst in mission.instances:
        by_task.setdefault(inst.mission_task, []).append(inst.id)
    return tuple(
        Part(
            tuple(robots),
            tuple(tasks),
            tuple(i for t in tasks for i in by_task.get(t, ())),
        )
        for robots, tasks in groups.values()
    )


def sub_problem(
    problem: Problem, mission_tasks: Iterable[str] | None, robots: Iterable[str] | None
) -> Problem:
    """The problem with only these mission tasks and robots (None keeps all of them), and the
    constraints that name them: `allocate` lines of kept robots (on kept mission tasks or on
    task types), work areas and task limits of kept robots or of all."""
    keep_m = set(mission_tasks) if mission_tasks is not None else {m.name for m in problem.mission}
    keep_r = set(robots) if robots is not None else set(problem.robot)
    mission_names = {m.name for m in problem.mission}
    c = problem.constraints
    constraints = replace(
        c,
        assignments=tuple(
            a
            for a in c.assignments
            if a.robot in keep_r and (a.task in keep_m or a.task not in mission_names)
        ),
        areas=tuple(a for a in c.areas if a.robot is None or a.robot in keep_r),
        task_limits=tuple(t for t in c.task_limits if t.robot is None or t.robot in keep_r),
    )
    return replace(
        problem,
        mission=tuple(m for m in problem.mission if m.name in keep_m),
        robots=tuple(r for r in problem.robots if r.name in keep_r),
        constraints=constraints,
    )


def part_problem(problem: Problem, part: Part) -> Problem:
    """A part's own problem: its robots and mission tasks, without the minimum success (which
    holds for the combination of the parts)."""
    sub = sub_problem(problem, part.mission_tasks, part.robots)
    return replace(sub, constraints=replace(sub.constraints, min_success=None))
