"""Which robots may usefully take an instance: the allocation rules less the robots that could
not finish it within the time available under any plan. The search samples only these choices
and the enumeration counts only these allocations; every choice removed is in no feasible plan.

The bound: a robot reaches a location no earlier than the least sum of its hop travel times from
its start over the distance table (a route through other instances only adds their task times
and waits), and then needs its own duration for the instance. If that ends after the time
available, no schedule gives the robot that instance (spec §4: every end <= T).

Where this would leave an instance no robot set at all, or the rules no allocation at all, the
problem has no feasible plan whichever the choices: the rules are then kept as they are, so that
a search still evaluates candidates and says which rule they miss.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, replace

from kanoa.allocate import Rules, allocation_rules, count_allocations
from kanoa.instances import Mission
from kanoa.problem import Problem
from kanoa.semantics import Semantics
from kanoa.world import Distances


def earliest_arrivals(
    problem: Problem, distances: Distances, semantics: Semantics, robot: str
) -> dict[str, int]:
    """The least travel time from the robot's start to each location the table reaches
    (Dijkstra over the table's pairs, each hop at the robot's own travel time)."""
    r = problem.robot[robot]
    hops: dict[str, list[tuple[str, int]]] = {}
    for (a, b), d in distances.table.items():
        hops.setdefault(a, []).append((b, semantics.travel_time(d, r.velocity)))
    best = {r.start: 0}
    queue = [(0, r.start)]
    while queue:
        t, here = heapq.heappop(queue)
        if t > best.get(here, t):
            continue
        for there, dt in hops.get(here, ()):
            if t + dt < best.get(there, t + dt + 1):
                best[there] = t + dt
                heapq.heappush(queue, (t + dt, there))
    return best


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
    limit = problem.constraints.time_available
    if limit is None:
        return rules
    arrivals = {r: earliest_arrivals(problem, distances, semantics, r) for r in rules.robots}
    eligible = []
    why_not = dict(rules.why_not)
    pruned = False
    for k, inst_id in enumerate(rules.instances):
        inst = mission.instance[inst_id]
        keep = []
        for r in rules.eligible[k]:
            arrive = arrivals[r].get(inst.location)
            duration = semantics.duration(problem.robot[r].skills[inst.type].time)
            if arrive is not None and arrive + duration > limit:
                why_not[inst_id, r] = (
                    f"{r} cannot finish {inst_id} by the time available {limit} "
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
    """An instance that too few robots can finish within the time available."""

    instance: str
    needed: int  # robots it needs
    in_time: int  # eligible robots that can finish it in time (< needed, or missing a forced one)
    first: str | None  # the eligible robot that could finish it first (None: none reaches it)
    end: int | None  # that robot's earliest end


def out_of_time(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    rules: Rules | None = None,
) -> list[Late]:
    """The instances that too few of their eligible robots can finish within the time
    available (the module's bound), so that no plan exists; empty when there is no time
    available or when every instance can be done in time."""
    rules = rules or allocation_rules(problem, mission)
    limit = problem.constraints.time_available
    if limit is None:
        return []
    arrivals = {r: earliest_arrivals(problem, distances, semantics, r) for r in rules.robots}
    out = []
    for k, inst_id in enumerate(rules.instances):
        inst = mission.instance[inst_id]
        ends = []
        for r in rules.eligible[k]:
            arrive = arrivals[r].get(inst.location)
            if arrive is not None:
                duration = semantics.duration(problem.robot[r].skills[inst.type].time)
                ends.append((arrive + duration, r))
        in_time = {r for end, r in ends if end <= limit}
        if rules.eligible[k] and (
            len(in_time) < rules.needed[k] or not rules.required[k] <= in_time
        ):
            end, first = min(ends) if ends else (None, None)
            out.append(Late(inst_id, rules.needed[k], len(in_time), first, end))
    return out
