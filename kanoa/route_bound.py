"""Travel's lower bound from the routes alone: every plan's travel with time, orders, idle and
failure left out.

A plan's robots each walk an open path from their start through the locations of their
instances. Keeping only "each instance's location is visited by as many distinct robots as it
needs, from those allowed to do it" leaves a relaxation whose least travel is below every
plan's. Two steps make it smaller and no weaker:

- an instance is left out where another at the same location needs at least as many robots
  from among no more allowed ones: whoever does that one is there already;
- what is left falls into parts that share no robot, each solved on its own (the least travel
  of the whole is the sum of theirs).

Each part is solved by CP-SAT within a time limit, and its proven bound is what counts. Where
every instance of a part needs one robot, each location is visited exactly once (a path that
visits it again can skip that visit, no longer where distances obey the triangle inequality)
in one `add_multiple_circuit` (routing's strong relaxation): a node per robot start, the
robots anonymous past their first hop (a relaxation again). Where some need several robots,
each robot has its own circuit through the locations it may visit. Distances are rounded down
to `UNITS` per unit of distance, so the bound stays below. It needs the triangle inequality
(kanoa/bounds.py `shortcuts`): a robot might otherwise gain from passing a place twice.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from ortools.sat.python import cp_model

from kanoa.allocate import Rules
from kanoa.instances import Mission
from kanoa.problem import Problem
from kanoa.world import Distances

UNITS = 1000  # distance units per 1 in the relaxation (each hop rounded down)


@dataclass(frozen=True)
class Part:
    """Instances that share robots, with what the relaxation keeps of them."""

    robots: tuple[str, ...]
    # (location, robots needed, robots allowed) per instance kept
    visits: tuple[tuple[str, int, tuple[str, ...]], ...]


@dataclass(frozen=True)
class RouteBound:
    travel: float  # proven: no plan travels less
    optimal: bool  # every part solved to optimality (the relaxation's least travel)
    parts: int


def relaxed_parts(mission: Mission, rules: Rules) -> tuple[Part, ...]:
    """The instances the relaxation keeps, in parts that share no robot."""
    where = [mission.instance[i].location for i in rules.instances]
    kept = []
    for k, elig in enumerate(rules.eligible):
        if not elig:
            continue  # no robot at all: no plan, and nothing to add to a bound
        allowed = set(elig)
        covered = any(
            j != k
            and where[j] == where[k]
            and rules.eligible[j]
            and set(rules.eligible[j]) <= allowed
            and rules.needed[j] >= rules.needed[k]
            # of two alike, the first stays
            and (set(rules.eligible[j]) != allowed or rules.needed[j] != rules.needed[k] or j < k)
            for j in range(len(rules.instances))
        )
        if not covered:
            kept.append(k)
    parent: dict[str, str] = {}

    def root(r: str) -> str:
        while parent.setdefault(r, r) != r:
            r = parent[r]
        return r

    for k in kept:
        first, *rest = rules.eligible[k]
        for r in rest:
            parent[root(r)] = root(first)
    parts: dict[str, list[int]] = {}
    for k in kept:
        parts.setdefault(root(rules.eligible[k][0]), []).append(k)
    out = []
    for ks in parts.values():
        robots = {r for k in ks for r in rules.eligible[k]}
        out.append(
            Part(
                tuple(r for r in rules.robots if r in robots),
                tuple((where[k], rules.needed[k], rules.eligible[k]) for k in ks),
            )
        )
    return tuple(out)


def _hop(distances: Distances, a: str, b: str) -> int:
    return math.floor(distances(a, b) * UNITS)


def _single_visits(problem: Problem, part: Part, distances: Distances, m: cp_model.CpModel) -> Any:
    """Every location once, by one of the robots allowed there: node 0 ends every route, then
    one node per robot start, then the locations."""
    starts = {r: problem.robot[r].start for r in part.robots}
    allowed: dict[str, set[str]] = {}
    for loc, _, elig in part.visits:
        allowed.setdefault(loc, set()).update(elig)
    places = sorted(allowed)
    node = {loc: 1 + len(part.robots) + n for n, loc in enumerate(places)}
    arcs: list[tuple[int, int, Any]] = []
    cost = []
    for n, r in enumerate(part.robots, start=1):
        arcs += [(0, n, m.new_bool_var("")), (n, 0, m.new_bool_var(""))]  # a robot left home
        for loc in places:
            if r in allowed[loc]:
                lit = m.new_bool_var("")
                arcs.append((n, node[loc], lit))
                cost.append(_hop(distances, starts[r], loc) * lit)
    for a in places:
        arcs.append((node[a], 0, m.new_bool_var("")))  # the route ends here
        for b in places:
            if a != b:
                lit = m.new_bool_var("")
                arcs.append((node[a], node[b], lit))
                cost.append(_hop(distances, a, b) * lit)
    m.add_multiple_circuit(arcs)
    return sum(cost)


def _robot_circuits(problem: Problem, part: Part, distances: Distances, m: cp_model.CpModel) -> Any:
    """Per robot a circuit through its start (node 0, its route's end too: the last hop home
    is free) and the locations it visits (the others are self-loops)."""
    visit: dict[tuple[str, str], Any] = {}
    cost = []
    for r in part.robots:
        start = problem.robot[r].start
        places = sorted({loc for loc, _, elig in part.visits if r in elig} - {start})
        used = m.new_bool_var(f"used_{r}")
        arcs: list[tuple[int, int, Any]] = [(0, 0, ~used)]
        for n, loc in enumerate(places, start=1):
            skip = m.new_bool_var(f"skip_{r}_{loc}")
            arcs.append((n, n, skip))
            visit[r, loc] = ~skip
            m.add_implication(~skip, used)  # else its visits could circle without its start
        ends = [start, *places]
        for a in range(len(ends)):
            for b in range(len(ends)):
                if a != b:
                    lit = m.new_bool_var("")
                    arcs.append((a, b, lit))
                    if b:
                        cost.append(_hop(distances, ends[a], ends[b]) * lit)
        m.add_circuit(arcs)
        visit[r, start] = True
    for loc, needed, elig in part.visits:
        chosen = []
        for r in elig:
            x = m.new_bool_var("")
            if visit[r, loc] is not True:
                m.add_implication(x, visit[r, loc])
            chosen.append(x)
        m.add(sum(chosen) == needed)
    return sum(cost)


def route_bound(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    rules: Rules,
    *,
    time_limit: float = 20.0,
    workers: int = 2,
) -> RouteBound:
    """The relaxation's proven least travel (the module's text); `time_limit` is shared by
    the parts, the larger ones getting more. Needs distances that obey the triangle
    inequality (the caller checks)."""
    parts = relaxed_parts(mission, rules)
    single = [all(needed == 1 for _, needed, _ in p.visits) for p in parts]
    # the single-visit parts first (routing's relaxation solves them fast); what a part
    # leaves of its share goes to the next
    order = sorted(range(len(parts)), key=lambda n: (not single[n], len(parts[n].visits)))
    weight = {n: len(parts[n].visits) * len(parts[n].robots) for n in order}
    deadline = time.monotonic() + time_limit
    total, optimal = 0.0, True
    for step, n in enumerate(order):
        part = parts[n]
        rest = sum(weight[k] for k in order[step:])
        share = max(0.05, (deadline - time.monotonic()) * weight[n] / rest)
        m = cp_model.CpModel()
        cost = (_single_visits if single[n] else _robot_circuits)(problem, part, distances, m)
        m.minimize(cost)
        solver = cp_model.CpSolver()
        solver.parameters.num_workers = max(1, workers)
        solver.parameters.max_time_in_seconds = share
        status = solver.solve(m)
        if status == cp_model.OPTIMAL:
            total += solver.objective_value / UNITS
        elif status == cp_model.FEASIBLE or (
            status == cp_model.UNKNOWN and math.isfinite(solver.best_objective_bound)
        ):
            total += max(0.0, solver.best_objective_bound) / UNITS
            optimal = False
        elif status == cp_model.INFEASIBLE:
            # no robots can make these visits: no plan, so any bound holds; add none
            optimal = False
        else:
            raise AssertionError(f"invalid relaxation: {m.validate()}")
    return RouteBound(total, optimal, len(parts))
