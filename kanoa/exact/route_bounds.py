"""Travel's lower bound from the routes alone: every plan's travel with time, idle and failure
left out, and the plan that follows the routes.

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
each robot has its own circuit through the locations it may visit, and where robots meet (a
location of one instance only, a joint one) their routes keep one order: every plan's robots
do their steps in one order (a linear extension of its schedule's precedences, a joint step
being one step of each of its robots), so ranks increasing along each route exist for it.
Without that, two movers could visit two rooms in opposite orders, which no schedule follows:
floor12's bound was 161 without it and is 166, its optimum, with it. Distances are rounded
down to `UNITS` per unit of distance, so the bound stays below. The bound needs the triangle
inequality (kanoa/exact/bounds.py `shortcuts`): a robot might otherwise gain from passing a place
twice.

`routes_plan` turns the routes into a plan (each instance to a robot that visits its place);
where it is feasible, the relaxation's least travel is the optimum (floor36: 341, which no
search had found; kanoa/search/anchors.py seeds the search with it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from graphlib import CycleError, TopologicalSorter
from itertools import pairwise
from typing import Any

from ortools.sat.python import cp_model

from kanoa.exact.constraint_model import solve_interruptibly
from kanoa.model import Distances, Mission, Problem
from kanoa.schedule import Allocation, Orders, Rules

UNITS = 1000  # distance units per 1 in the relaxation (each hop rounded down)


@dataclass(frozen=True)
class Part:
    """Instances that share robots, with what the relaxation keeps of them."""

    robots: tuple[str, ...]
    # (location, robots needed, robots allowed) per instance kept
    visits: tuple[tuple[str, int, tuple[str, ...]], ...]
    # locations of exactly one instance, a joint one: its robots are there at one time
    meetings: frozenset[str] = frozenset()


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
    count: dict[str, int] = {}
    for loc in where:
        count[loc] = count.get(loc, 0) + 1
    out = []
    for ks in parts.values():
        robots = {r for k in ks for r in rules.eligible[k]}
        out.append(
            Part(
                tuple(r for r in rules.robots if r in robots),
                tuple((where[k], rules.needed[k], rules.eligible[k]) for k in ks),
                frozenset(where[k] for k in ks if rules.needed[k] > 1 and count[where[k]] == 1),
            )
        )
    return tuple(out)


def _hop(distances: Distances, a: str, b: str) -> int:
    return math.floor(distances(a, b) * UNITS)


Routes = dict[str, list[str]]  # robot -> the locations it visits, in order


def _walk(successor: dict[int, int], first: int, name: dict[int, str]) -> list[str]:
    out, here = [], successor.get(first)
    while here is not None and here in name:
        out.append(name[here])
        here = successor.get(here)
    return out


def _single_visits(
    problem: Problem, part: Part, distances: Distances, m: cp_model.CpModel
) -> tuple[Any, Callable[[cp_model.CpSolver], Routes]]:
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
    name = {k: loc for loc, k in node.items()}

    def routes(solver: cp_model.CpSolver) -> Routes:
        successor = {a: b for a, b, lit in arcs if a and solver.boolean_value(lit)}
        return {r: _walk(successor, n, name) for n, r in enumerate(part.robots, start=1)}

    return sum(cost), routes


def _robot_circuits(
    problem: Problem, part: Part, distances: Distances, m: cp_model.CpModel
) -> tuple[Any, Callable[[cp_model.CpSolver], Routes]]:
    """Per robot a circuit through its start (node 0, its route's end too: the last hop home
    is free) and the locations it visits (the others are self-loops)."""
    visit: dict[tuple[str, str], Any] = {}
    cost = []
    circuits = {}
    horizon = sum(len(part.visits) for _ in part.robots)
    meeting = {loc: m.new_int_var(0, horizon, f"meet_{loc}") for loc in sorted(part.meetings)}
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
        circuits[r] = (arcs, dict(enumerate(places, start=1)), start)
        # where robots meet, one order for all: a plan's robots do its steps in one order
        # (that of their earliest schedule), a meeting being one step of each of them
        if part.meetings & set(places):
            rank = [
                meeting[loc] if loc in part.meetings else m.new_int_var(0, horizon, "")
                for loc in ends
            ]
            for a, b, lit in arcs:
                if a != b and a and b:
                    m.add(rank[b] >= rank[a] + 1).only_enforce_if(lit)
    for loc, needed, elig in part.visits:
        chosen = []
        for r in elig:
            x = m.new_bool_var("")
            if visit[r, loc] is not True:
                m.add_implication(x, visit[r, loc])
            chosen.append(x)
        m.add(sum(chosen) == needed)

    def routes(solver: cp_model.CpSolver) -> Routes:
        out = {}
        for r, (arcs, name, start) in circuits.items():
            successor = {a: b for a, b, lit in arcs if a != b and solver.boolean_value(lit)}
            # a visit at its own start needs no hop: first
            at_start = any(loc == start for loc, _, elig in part.visits if r in elig)
            out[r] = [start] * at_start + _walk(successor, 0, name)
        return out

    return sum(cost), routes


@dataclass(frozen=True)
class Relaxation:
    travel: float  # proven: no plan travels less
    optimal: bool  # every part solved to optimality (the relaxation's least travel)
    parts: int
    routes: Routes  # the best routes found (every robot, possibly empty), where every part has some


def solve_relaxation(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    rules: Rules,
    *,
    time_limit: float | None = 20.0,
    work_limit: float | None = None,
    workers: int = 2,
) -> Relaxation:
    """The relaxation (the module's text), part by part. `time_limit` (the clock) or
    `work_limit` (CP-SAT's deterministic time, on one worker: the same routes again on a
    replay) is shared by the parts, the larger ones getting more."""
    parts = relaxed_parts(mission, rules)
    single = [all(needed == 1 for _, needed, _ in p.visits) for p in parts]
    # the single-visit parts first (routing's relaxation solves them fast); what a part
    # leaves of its share goes to the next
    order = sorted(range(len(parts)), key=lambda n: (not single[n], len(parts[n].visits)))
    weight = {n: len(parts[n].visits) * len(parts[n].robots) for n in order}
    budget = work_limit if work_limit is not None else time_limit
    spent = 0.0
    total, optimal = 0.0, True
    routes: Routes | None = {r: [] for r in rules.robots}
    for step, n in enumerate(order):
        part = parts[n]
        m = cp_model.CpModel()
        form = _single_visits if single[n] else _robot_circuits
        cost, read = form(problem, part, distances, m)
        m.minimize(cost)
        solver = cp_model.CpSolver()
        solver.parameters.num_workers = max(1, workers)
        if budget is not None:
            rest = sum(weight[k] for k in order[step:])
            share = max(0.05, (budget - spent) * weight[n] / rest)
            if work_limit is not None:
                solver.parameters.num_workers = 1
                solver.parameters.max_deterministic_time = share
            else:
                solver.parameters.max_time_in_seconds = share
        status = solve_interruptibly(solver, m)
        spent += solver.deterministic_time if work_limit is not None else solver.wall_time
        if status in (cp_model.OPTIMAL, cp_model.FEASIBLE) and routes is not None:
            routes.update(read(solver))
        else:
            routes = None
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
        elif status != cp_model.UNKNOWN:
            raise AssertionError(f"invalid relaxation: {m.validate()}")
        else:
            optimal = False
    return Relaxation(total, optimal, len(parts), routes or {})


def route_bound(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    rules: Rules,
    *,
    time_limit: float = 20.0,
    workers: int = 2,
) -> RouteBound:
    """The relaxation's proven least travel. Needs distances that obey the triangle
    inequality (the caller checks)."""
    r = solve_relaxation(problem, mission, distances, rules, time_limit=time_limit, workers=workers)
    return RouteBound(r.travel, r.optimal, r.parts)


def routes_plan(
    problem: Problem, mission: Mission, rules: Rules, routes: Routes
) -> tuple[Allocation, Orders] | None:
    """A plan that follows the routes: each instance to the most reliable of its allowed
    robots that visit its location (then the first in the problem), each robot's instances in
    the order of its visits (at one location, in mission order, which puts a compound task's
    subtasks in their order). None where some instance has too few allowed visitors."""
    position = {(r, loc): n for r, route in routes.items() for n, loc in enumerate(route)}
    rank = {r: n for n, r in enumerate(rules.robots)}
    where = {i: mission.instance[i].location for i in rules.instances}
    chosen = []
    for k, i in enumerate(rules.instances):
        kind = mission.instance[i].type
        there = [r for r in rules.eligible[k] if (r, where[i]) in position]
        if not rules.required[k] <= set(there) or len(there) < rules.needed[k]:
            return None
        free = sorted(
            (r for r in there if r not in rules.required[k]),
            key=lambda r: (-problem.robot[r].skills[kind].success, rank[r]),
        )
        robots = set(rules.required[k]) | set(free[: rules.needed[k] - len(rules.required[k])])
        chosen.append((i, tuple(sorted(robots, key=rank.__getitem__))))
    allocation = Allocation(tuple(chosen))
    order = {i: n for n, i in enumerate(rules.instances)}
    sequences = {
        r: sorted(tasks, key=lambda i: (position[r, where[i]], order[i]))
        for r, tasks in allocation.tasks.items()
    }
    # joint instances in one order for all their robots, else they wait on each other for
    # ever (the relaxation keeps one order where they meet at a place of their own, not
    # where a place holds more): if the routes have none, by how far along its robots'
    # routes each comes on average, each robot keeping the places of its joint instances
    joint = {i: rs for i, rs in allocation.robots if len(rs) > 1}
    if not _one_order(sequences, joint):
        along = {
            i: sum(position[r, where[i]] / max(1, len(routes[r])) for r in rs) / len(rs)
            for i, rs in joint.items()
        }
        for seq in sequences.values():
            slots = [n for n, i in enumerate(seq) if i in joint]
            ranked = sorted((seq[n] for n in slots), key=lambda i: (along[i], order[i]))
            for n, i in zip(slots, ranked, strict=True):
                seq[n] = i
    return allocation, Orders.of_mapping(sequences)


def _one_order(sequences: Mapping[str, Sequence[str]], joint: Mapping[str, object]) -> bool:
    """Whether the robots' sequences put their joint instances in one order (no cycle)."""
    graph = TopologicalSorter()
    for seq in sequences.values():
        mine = [i for i in seq if i in joint]
        for a, b in pairwise(mine):
            graph.add(b, a)
    try:
        graph.prepare()
    except CycleError:
        return False
    return True
