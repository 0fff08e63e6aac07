"""Which robots may usefully take an instance: the allocation rules less the robots that could
not finish it within the time available under any plan. The search samples only these choices
and the enumeration counts only these allocations; every choice removed is in no feasible plan.

The bound: a robot reaches a location no earlier than the least sum of its hop travel times from
its start over the distance table (a route through other instances only adds their task times
and waits), waits for the instance's window to open if it has one, and then needs its own
duration for the instance. If that ends after the time available, or after the window closes,
no schedule gives the robot that instance (spec §4: every end <= T; §7).

Where this would leave an instance no robot set at all, or the rules no allocation at all, the
problem has no feasible plan whichever the choices: the rules are then kept as they are, so that
a search still evaluates candidates and says which rule they miss.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, replace

from kanoa.model import Distances, Instance, Mission, Problem, ProblemError
from kanoa.schedule.allocate import Rules, allocation_rules, count_allocations
from kanoa.schedule.semantics import KANOA, KANOA_2022, Semantics


def earliest_arrivals(
    problem: Problem, distances: Distances, semantics: Semantics, robot: str
) -> dict[str, int]:
    """The least travel time from the robot's start to each location the table reaches
    (Dijkstra over the table's pairs, each hop at the robot's own travel time)."""
    r = problem.robot[robot]
    hops: dict[str, list[tuple[str, int]]] = {}
    for (a, b), d in distances.table.items():
        hops.setdefault(a, []).append((b, semantics.travel_time(d, r.velocity)))
    best = {r.start: r.available}
    queue = [(r.available, r.start)]
    while queue:
        t, here = heapq.heappop(queue)
        if t > best.get(here, t):
            continue
        for there, dt in hops.get(here, ()):
            if t + dt < best.get(there, t + dt + 1):
                best[there] = t + dt
                heapq.heappush(queue, (t + dt, there))
    return best


def deadline(problem: Problem, inst: Instance) -> int | None:
    """When the instance must have ended: the time available, or its window's close when
    that comes first (spec §7); None without either."""
    close = inst.window[1] if inst.window else None
    known = [x for x in (problem.constraints.time_available, close) if x is not None]
    return min(known) if known else None


def _earliest_end(inst: Instance, arrive: int, duration: int) -> int:
    """The robot arrives at `arrive` at the earliest; it may not start before the window."""
    return max(arrive, inst.window[0] if inst.window else 0) + duration


def _by_what(problem: Problem, inst: Instance, limit: int) -> str:
    if inst.window and inst.window[1] == limit:
        return f"the close of its window [{inst.window[0]}, {inst.window[1]}]"
    return f"the time available {limit}"


def reachable_rules(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    rules: Rules | None = None,
) -> Rules:
    """The allocation rules with the robots that cannot finish an instance in time taken out
    of its eligible robots (see the module's text for when they stay)."""
    rules = rules or allocation_rules(problem, mission)
    deadlines = [deadline(problem, mission.instance[i]) for i in rules.instances]
    if all(d is None for d in deadlines):
        return rules
    arrivals = {r: earliest_arrivals(problem, distances, semantics, r) for r in rules.robots}
    eligible = []
    why_not = dict(rules.why_not)
    pruned = False
    for k, inst_id in enumerate(rules.instances):
        inst, limit = mission.instance[inst_id], deadlines[k]
        keep = []
        for r in rules.eligible[k]:
            arrive = arrivals[r].get(inst.location)
            duration = semantics.duration(problem.robot[r].skills[inst.type].time)
            if (
                limit is not None
                and arrive is not None
                and _earliest_end(inst, arrive, duration) > limit
            ):
                why_not[inst_id, r] = (
                    f"{r} cannot finish {inst_id} by {_by_what(problem, inst, limit)} "
                    f"(arrives at {inst.location} at {arrive} at the earliest, then needs "
                    f"{duration})"
                )
            else:
                keep.append(r)
        enough = len(keep) >= rules.needed[k] and rules.required[k] <= set(keep)
        if enough and len(keep) < len(rules.eligible[k]):
            pruned = True
            eligible.append(tuple(keep))
        else:
            eligible.append(rules.eligible[k])
    if not pruned:
        return rules
    narrower = replace(rules, eligible=tuple(eligible), why_not=why_not)
    return narrower if count_allocations(problem, narrower) else rules


@dataclass(frozen=True)
class Late:
    """An instance that too few robots can finish in time (by the time available, or by its
    window's close when that comes first)."""

    instance: str
    needed: int  # robots it needs
    in_time: int  # eligible robots that can finish it in time (< needed, or missing a forced one)
    first: str | None  # the eligible robot that could finish it first (None: none reaches it)
    end: int | None  # that robot's earliest end
    deadline: int  # by when it must end
    window: bool  # the deadline is its window's close


def out_of_time(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    rules: Rules | None = None,
) -> list[Late]:
    """The instances that too few of their eligible robots can finish in time (the module's
    bound), so that no plan exists; empty when there are no time limits or when every
    instance can be done in time."""
    rules = rules or allocation_rules(problem, mission)
    deadlines = [deadline(problem, mission.instance[i]) for i in rules.instances]
    if all(d is None for d in deadlines):
        return []
    arrivals = {r: earliest_arrivals(problem, distances, semantics, r) for r in rules.robots}
    out = []
    for k, inst_id in enumerate(rules.instances):
        inst, limit = mission.instance[inst_id], deadlines[k]
        if limit is None:
            continue
        ends = []
        for r in rules.eligible[k]:
            arrive = arrivals[r].get(inst.location)
            if arrive is not None:
                duration = semantics.duration(problem.robot[r].skills[inst.type].time)
                ends.append((_earliest_end(inst, arrive, duration), r))
        in_time = {r for end, r in ends if end <= limit}
        if rules.eligible[k] and (
            len(in_time) < rules.needed[k] or not rules.required[k] <= in_time
        ):
            end, first = min(ends) if ends else (None, None)
            by_window = inst.window is not None and inst.window[1] == limit
            out.append(Late(inst_id, rules.needed[k], len(in_time), first, end, limit, by_window))
    return out


def unmeetable(
    problem: Problem, mission: Mission, distances: Distances, *, windows_only: bool = False
) -> ProblemError | None:
    """The error, at its line, of a time limit that no plan can meet (some instance too few
    robots can finish by it, by the module's bound): a window's close (spec §7: found before
    any search), or, unless `windows_only`, the time available under every semantics that
    could read the problem."""
    rules = allocation_rules(problem, mission)
    windowed = any(m.window for m in problem.mission)  # windows exist only under kanoa
    late = [
        {x.instance: x for x in out_of_time(problem, mission, distances, s, rules)}
        for s in ((KANOA,) if windowed else (KANOA, KANOA_2022))
    ]
    missed = [x for x in late[0].values() if x.window]
    if missed:
        x = missed[0]
        m = next(m for m in problem.mission if m.name == mission.instance[x.instance].mission_task)
        opens, closes = m.window or (0, 0)
        return problem.error(
            f"window [{opens}, {closes}] of {m.name}: no plan can meet it: "
            f"{_no_robot_in_time(mission, x, missed)}",
            m.pos.get("window"),
        )
    everywhere = [x for x in late[0].values() if all(x.instance in other for other in late[1:])]
    if windows_only or not everywhere:
        return None
    c = problem.constraints
    return problem.error(
        f"time available {c.time_available}: no plan can meet it: "
        f"{_no_robot_in_time(mission, everywhere[0], everywhere)}",
        c.pos.get("time_available"),
    )


def _no_robot_in_time(mission: Mission, x: Late, late: list[Late]) -> str:
    needs = f"{x.needed} robots" if x.needed > 1 else "a robot"
    why = (
        f"no robot that may do it can reach {mission.instance[x.instance].location}"
        if x.first is None
        else f"{x.in_time} can (the first to finish is {x.first}, at {x.end})"
        if x.needed > 1
        else f"the first to finish is {x.first}, at {x.end}"
    )
    n = len(late) - 1
    more = f" (and {n} more instance{'s' if n > 1 else ''})" if n else ""
    return f"{x.instance} needs {needs} finishing by then; {why}{more}"
