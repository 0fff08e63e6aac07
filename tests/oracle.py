"""Independent oracle: the earliest schedule of a job under the `kanoa` semantics (spec §4-5).

Written straight from the rules of ../shared/spec/semantics.md, with no model checking:
each robot starts at its start location at time 0 and works through its steps in order;

    depart = end of the robot's previous step (0 for its first)
    arrive = depart + step.travel
    start  = max(arrive of every robot of the instance,          -- joint: one common start
                 end of every predecessor instance,              -- ordered compound tasks
                 E of the instance's window [E, L])              -- time windows (spec §7)
    end    = start + step.duration        (per robot: durations may differ)

where an instance's end is the latest end over its robots. An instance can be scheduled once
it is the next step of every one of its robots and all its predecessors have ended; repeating
that until nothing changes gives the least solution of these equations, i.e. the earliest
schedule (the order in which ready instances are taken does not matter: each start depends
only on values fixed before). If some robot still has steps left, the robots wait on each
other in a cycle: deadlock, no schedule.

Feasible iff no deadlock, every end <= job.time_available and <= L of its window, and, with
job.max_idle set, every robot's idle (sum of start - arrive) <= job.max_idle. Consecutive
groups are a rule about the orders, not about times; the oracle takes the orders as they are
(the plan validator checks them).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from kanoa.model import Problem
from kanoa.schedule import Job

# (instance, depart, arrive, start, end)
Timing = tuple[str, int, int, int, int]

DEADLOCK = "deadlock"
TIME_AVAILABLE = "time available"
MAX_IDLE = "max idle"
WINDOW = "window"


@dataclass(frozen=True)
class Schedule:
    """The earliest schedule of one job.

    `steps` holds every robot of the job (an empty tuple for a robot without steps); after a
    deadlock it holds only the steps that could be scheduled. `idle` is summed over those
    steps; `travel` and `success` are over all steps of the job's orders."""

    feasible: bool
    reason: str | None  # None, "deadlock", "time available" or "max idle"
    steps: Mapping[str, tuple[Timing, ...]]
    idle: int
    travel: float
    success: float
    detail: str | None = None  # human-readable explanation of `reason`

    def idle_of(self, robot: str) -> int:
        return sum(start - arrive for _, _, arrive, start, _ in self.steps[robot])

    @property
    def makespan(self) -> int:
        return max((t[4] for seq in self.steps.values() for t in seq), default=0)


def earliest_schedule(job: Job) -> Schedule:
    """The earliest schedule of `job` under the kanoa semantics, and whether it is feasible."""
    orders = {r.robot: r.steps for r in job.robots}
    position = {r: 0 for r in orders}  # index of each robot's next step
    clock = {r.robot: r.available for r in job.robots}  # end of each robot's previous step
    timings: dict[str, list[Timing]] = {r: [] for r in orders}
    ended: dict[str, int] = {}  # instance -> latest end over its robots

    def next_instance(robot: str) -> str | None:
        seq = orders.get(robot, ())
        k = position.get(robot, len(seq))
        return seq[k].instance if k < len(seq) else None

    progress = True
    while progress:
        progress = False
        for inst in job.instances:
            if inst in ended:
                continue
            robots = job.partners[inst]
            if not robots or any(next_instance(r) != inst for r in robots):
                continue
            preds = job.predecessors.get(inst, frozenset())
            if any(p not in ended for p in preds):
                continue
            steps = {r: orders[r][position[r]] for r in robots}
            arrive = {r: clock[r] + steps[r].travel for r in robots}
            window = job.windows.get(inst)
            start = max([*arrive.values(), *(ended[p] for p in preds), window[0] if window else 0])
            latest = start
            for r in robots:
                end = start + steps[r].duration
                timings[r].append((inst, clock[r], arrive[r], start, end))
                clock[r] = end
                position[r] += 1
                latest = max(latest, end)
            ended[inst] = latest
            progress = True

    steps_out = {r: tuple(t) for r, t in timings.items()}
    idle = sum(start - arrive for seq in timings.values() for _, _, arrive, start, _ in seq)
    travel = sum(s.distance for r in job.robots for s in r.steps)
    success = math.prod(s.success for r in job.robots for s in r.steps)

    def result(reason: str | None, detail: str | None) -> Schedule:
        return Schedule(reason is None, reason, steps_out, idle, travel, success, detail)

    stuck = [(r, next_instance(r)) for r in orders if next_instance(r) is not None]
    if stuck:
        return result(DEADLOCK, ", ".join(f"{r} waits at {i}" for r, i in stuck))
    late = [
        f"{r} ends {i} at {end} > {job.time_available}"
        for r, seq in timings.items()
        for i, _, _, _, end in seq
        if end > job.time_available
    ]
    if late:
        return result(TIME_AVAILABLE, "; ".join(late))
    missed = [
        f"{r} ends {i} at {end} > {job.windows[i][1]}"
        for r, seq in timings.items()
        for i, _, _, _, end in seq
        if i in job.windows and end > job.windows[i][1]
    ]
    if missed:
        return result(WINDOW, "; ".join(missed))
    if job.max_idle is not None:
        idle_robots = [
            f"{r} idles {total} > {job.max_idle}"
            for r, seq in timings.items()
            if (total := sum(t[3] - t[2] for t in seq)) > job.max_idle
        ]
        if idle_robots:
            return result(MAX_IDLE, "; ".join(idle_robots))
    return result(None, None)


def oracle_objectives(jobs: Sequence[Job]) -> tuple[float, int, float, bool]:
    """(failure probability, idle, travel, feasible) of a whole allocation: its clusters' jobs
    combined (failure = 1 - product of the clusters' successes; idle and travel add up)."""
    schedules = [earliest_schedule(j) for j in jobs]
    failure = 1.0 - math.prod(s.success for s in schedules)
    idle = sum(s.idle for s in schedules)
    travel = sum(s.travel for s in schedules)
    return failure, idle, travel, all(s.feasible for s in schedules)


def plan_from_schedule(
    problem: Problem, jobs: Sequence[Job], schedules: Sequence[Schedule] | None = None
) -> dict:
    """The §6 plan dict of the jobs' schedules (the earliest ones unless `schedules` is given).
    Robots with no steps are left out; robots are listed in problem order."""
    if schedules is None:
        schedules = [earliest_schedule(j) for j in jobs]
    if len(schedules) != len(jobs):
        raise ValueError(f"{len(jobs)} jobs but {len(schedules)} schedules")
    entries: dict[str, list[dict]] = {}
    for job, schedule in zip(jobs, schedules, strict=True):
        for r in job.robots:
            entries[r.robot] = [
                {
                    "instance": inst,
                    "type": step.type,
                    "location": step.location,
                    "depart": depart,
                    "arrive": arrive,
                    "start": start,
                    "end": end,
                }
                for step, (inst, depart, arrive, start, end) in zip(
                    r.steps, schedule.steps[r.robot], strict=False
                )
            ]
    robots = {r.name: entries[r.name] for r in problem.robots if entries.get(r.name)}
    return {
        "format": "kanoa-plan/1",
        "problem": problem.name,
        "semantics": "kanoa",
        "feasible": all(s.feasible for s in schedules),
        "objectives": {
            "failure_probability": 1.0 - math.prod(s.success for s in schedules),
            "idle": sum(s.idle for s in schedules),
            "travel": sum(s.travel for s in schedules),
        },
        "robots": robots,
    }


def feasible_plans(problem: Problem, limit: int) -> list[tuple[Any, Any, tuple]] | None:
    """Every allocation with every permutation of each robot's instances that keeps the order
    rules, kept when the oracle's schedules are feasible: (allocation, orders, (failure, idle,
    travel)). None when there are more than `limit` plans to try."""
    import itertools

    from kanoa.model import distances, expand_mission, needed_pairs
    from kanoa.schedule import (
        KANOA,
        Orders,
        all_allocations,
        check_orders,
        cluster_robots,
        make_job,
    )

    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    robot_order = tuple(r.name for r in problem.robots)
    plans = 0
    out = []
    for a in all_allocations(problem):
        robots = list(a.tasks)
        plans += math.prod(math.factorial(len(a.tasks[r])) for r in robots)
        if plans > limit:
            return None
        for perms in itertools.product(*(itertools.permutations(a.tasks[r]) for r in robots)):
            orders = Orders(tuple(zip(robots, perms, strict=True)))
            if not check_orders(mission, a, orders):
                continue
            jobs = [
                make_job(problem, mission, table, a, c, orders.restrict(c.robots), KANOA)
                for c in cluster_robots(mission, a, robot_order)
            ]
            failure, idle, travel, feasible = oracle_objectives(jobs)
            if feasible:
                out.append((a, orders, (failure, float(idle), travel)))
    return out
