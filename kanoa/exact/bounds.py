"""Proven lower bounds of the three objectives (the ideal point) and the gap of a front to them.

Two kinds of bound, the larger wins:
- combinatorial, from the rules alone: failure with each instance done by its most reliable
  allowed robots (time, orders and task limits ignored); travel by spanning trees where the
  distances obey the triangle inequality (a path skipping a site is no longer): the robots
  of a group G visit between them every location whose instances only robots of G may do,
  and shortcutting their paths past other locations leaves a connected graph over those
  locations and G's starts (contracted to one node), so its minimum spanning tree is below
  their travel. Groups are
  tried as one group of every robot, the groups of robots with the same skills, and single
  robots that every plan must send somewhere (a joint instance needing all its robots), whose
  shortest path through those places is computed exactly when they are few; and, where the
  triangle inequality holds too, the routes relaxation (kanoa/exact/route_bounds.py: each location
  visited by as many allowed robots as its instances need, time left out), solved by CP-SAT;
- the constraint model's (kanoa/exact/constraint_model.py): CP-SAT's proven bound of each objective
  minimised alone, within a time limit; optimal where it finishes.
Idle is bounded by 0 and by the model.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from kanoa.exact.constraint_model import (
    OBJECTIVES,
    ConstraintModel,
    NotModelled,
    Solution,
    failure_of_cost,
)
from kanoa.exact.route_bounds import route_bound
from kanoa.model import Distances, Mission, Problem
from kanoa.schedule import Allocation, Orders, Rules, Semantics, reachable_rules

_METRIC_TOLERANCE = 1e-9


class Planned(Protocol):
    """A plan with its objectives (kanoa.search.nsga's Candidate)."""

    allocation: Allocation
    orders: Orders
    vector: tuple[float, float, float] | None


EXACT_PATH_SITES = 10  # a robot's forced sites up to this many: its shortest path exactly


@dataclass(frozen=True)
class Bound:
    """One objective's proven lower bound, where it comes from, and the best value known."""

    objective: str
    lower: float
    source: str  # "constraint model", "routes", "spanning trees", "most reliable robots", "zero"
    best: float | None = None  # least value of a plan found (the constraint model's)
    optimal: bool = False  # lower == best, proven

    def gap(self, value: float) -> float | None:
        """How far `value` is above the bound, relative to the bound (None when the bound
        is 0 and the value is not)."""
        if value <= self.lower + 1e-9:
            return 0.0
        return None if self.lower <= 0 else (value - self.lower) / self.lower

    def to_json(self) -> dict[str, object]:
        return {
            "objective": self.objective,
            "lower_bound": self.lower,
            "source": self.source,
            "best_known": self.best,
            "optimal": self.optimal,
        }


@dataclass(frozen=True)
class Gap:
    """A front's best value in one objective against that objective's proven bound."""

    best: float
    lower: float
    relative: float | None  # (best - lower) / lower; None when the bound is 0 and best is not
    optimal: bool  # the bound is the proven optimum (a plan reaches it)

    @property
    def absolute(self) -> float:
        return max(0.0, self.best - self.lower)

    @property
    def below(self) -> bool:
        """The front is better than the proven bound: not a front of this problem."""
        return self.best < self.lower - 1e-9 * max(1.0, abs(self.lower))

    def __str__(self) -> str:
        if self.below:
            return (
                f"{self.best:.9g} is below the proven bound {self.lower:.9g}: not a plan of "
                "this problem"
            )
        if self.absolute <= 1e-9:
            return "optimal (proven)"
        what = "the optimum" if self.optimal else "the proven bound"
        if self.relative is None:
            return f"{self.absolute:g} above {what} {self.lower:g}"
        return f"within {100 * self.relative:.1f}% of {what} ({self.lower:.9g})"

    def to_json(self) -> dict[str, object]:
        return {
            "best": self.best,
            "lower_bound": self.lower,
            "absolute": self.absolute,
            "relative": self.relative,
            "bound_is_optimum": self.optimal,
            "below_bound": self.below,
        }


@dataclass(frozen=True)
class IdealPoint:
    """Per objective its proven lower bound: no plan is below it in that objective."""

    bounds: Mapping[str, Bound] = field(default_factory=dict)

    @property
    def vector(self) -> tuple[float, float, float]:
        return tuple(self.bounds[o].lower for o in OBJECTIVES)  # type: ignore[return-value]

    def gaps(self, front: Sequence[Sequence[float]]) -> dict[str, Gap]:
        """Per objective, the proven gap of a front's best value in it."""
        out: dict[str, Gap] = {}
        for k, name in enumerate(OBJECTIVES):
            if front:
                b = self.bounds[name]
                best = min(p[k] for p in front)
                out[name] = Gap(best, b.lower, b.gap(best), b.optimal)
        return out

    def to_json(self) -> dict[str, object]:
        return {name: b.to_json() for name, b in self.bounds.items()}


def failure_bound(problem: Problem, mission: Mission, rules: Rules) -> float:
    """Least failure probability ignoring time: each instance done by its most reliable
    allowed robots (a forced robot counted as forced)."""
    success = 1.0
    for k, inst_id in enumerate(rules.instances):
        kind = mission.instance[inst_id].type
        p = {r: problem.robot[r].skills[kind].success for r in rules.eligible[k]}
        forced = [p[r] for r in rules.required[k] if r in p]
        free = sorted((q for r, q in p.items() if r not in rules.required[k]), reverse=True)
        success *= math.prod(forced) * math.prod(free[: max(0, rules.needed[k] - len(forced))])
    return 1.0 - success


def shortcuts(distances: Distances, starts: Iterable[str], sites: Iterable[str]) -> bool:
    """Whether a path may skip any site without getting longer: d(a, b) <= d(a, x) + d(x, b)
    for a a start or site and x, b sites (the triangle inequality where paths go)."""
    places = sorted(set(sites))
    sources = sorted(set(starts) | set(places))
    if not places:
        return True
    among = np.array([[distances(x, b) for b in places] for x in places])
    for a in sources:
        row = np.array([distances(a, x) for x in places])
        via = np.min(row[:, None] + among, axis=0)
        if np.any(row > via + _METRIC_TOLERANCE * np.maximum(1.0, row)):
            return False
    return True


def _spanning_tree(nodes: Sequence[str], root: Mapping[str, float], distances: Distances) -> float:
    """Weight of a minimum spanning tree over `nodes` plus a root whose distance to each
    node is `root[node]` (Prim's algorithm)."""
    if not nodes:
        return 0.0
    best = {v: root[v] for v in nodes}
    total = 0.0
    while best:
        v = min(best, key=best.__getitem__)
        total += best.pop(v)
        for u in best:  # a hop either way between the two: the shorter bounds it
            best[u] = min(best[u], distances(v, u), distances(u, v))
    return total


def shortest_path(source: str, sites: Sequence[str], distances: Distances) -> float:
    """The length of the shortest path from `source` through every site (Held and Karp's
    dynamic programme over subsets: exact, for a few sites)."""
    n = len(sites)
    if n == 0:
        return 0.0
    d = [[distances(a, b) for b in sites] for a in sites]
    # best[mask][j]: shortest path from source through the sites of mask, ending at j
    best = [[math.inf] * n for _ in range(1 << n)]
    for j, v in enumerate(sites):
        best[1 << j][j] = distances(source, v)
    for mask in range(1, 1 << n):
        row = best[mask]
        for j in range(n):
            here = row[j]
            if here == math.inf or not mask >> j & 1:
                continue
            for k in range(n):
                if not mask >> k & 1:
                    nxt = mask | 1 << k
                    if here + d[j][k] < best[nxt][k]:
                        best[nxt][k] = here + d[j][k]
    return min(best[(1 << n) - 1])


def travel_bound(
    problem: Problem, mission: Mission, distances: Distances, rules: Rules
) -> float | None:
    """The spanning-tree bound of the module's text; None where the distances are no metric."""
    robots = rules.robots
    start = {r: problem.robot[r].start for r in robots}
    sites = [mission.instance[i].location for i in rules.instances]
    if not shortcuts(distances, start.values(), sites):
        return None

    def group_bound(group: frozenset[str]) -> float:
        must = {
            mission.instance[i].location
            for k, i in enumerate(rules.instances)
            if rules.eligible[k] and set(rules.eligible[k]) <= group
        }
        root = {v: min(distances(start[r], v) for r in group) for v in must}
        return _spanning_tree(sorted(must), root, distances)

    def forced_bound(robot: str) -> float:
        must = {
            mission.instance[i].location
            for k, i in enumerate(rules.instances)
            if robot in rules.required[k]
            or (robot in rules.eligible[k] and len(rules.eligible[k]) == rules.needed[k])
        } - {start[robot]}
        if len(must) <= EXACT_PATH_SITES:
            return shortest_path(start[robot], sorted(must), distances)
        root = {v: distances(start[robot], v) for v in must}
        return _spanning_tree(sorted(must), root, distances)

    skills: dict[frozenset[str], set[str]] = {}
    for r in robots:
        skills.setdefault(frozenset(problem.robot[r].skills), set()).add(r)
    partitions = [
        [frozenset(robots)],
        [frozenset(g) for g in skills.values()],
    ]
    best = sum(forced_bound(r) for r in robots)
    for partition in partitions:
        total = 0.0
        for group in partition:
            total += max(group_bound(group), sum(forced_bound(r) for r in group))
        best = max(best, total)
    return best


def ideal_point(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    *,
    time_limit: float = 60.0,
    workers: int = 2,
    hints: Mapping[str, Solution] | None = None,
    model: ConstraintModel | None = None,
) -> IdealPoint:
    """Each objective's proven lower bound: the combinatorial bounds (the routes relaxation
    within a quarter of `time_limit`) and the constraint model's, each objective minimised
    alone for a third of what is left."""
    start = time.monotonic()
    model = model or ConstraintModel(problem, mission, distances, semantics)
    rules = reachable_rules(problem, mission, distances, semantics)
    travel: tuple[float | None, str] = (
        travel_bound(problem, mission, distances, rules),
        "spanning trees",
    )
    if travel[0] is not None:  # the distances obey the triangle inequality
        routes = route_bound(
            problem, mission, distances, rules, time_limit=time_limit / 4, workers=workers
        )
        if routes.travel > travel[0] + 1e-9:
            travel = (routes.travel, "routes")
    combinatorial = {
        "failure": (failure_bound(problem, mission, rules), "most reliable robots"),
        "idle": (0.0, "zero"),
        "travel": travel,
    }
    per_objective = (time_limit - (time.monotonic() - start)) / len(OBJECTIVES)
    bounds = {}
    for name in OBJECTIVES:
        while True:
            outcome = model.solve(
                name,
                time_limit=max(0.05, per_objective),
                workers=workers,
                hint=(hints or {}).get(name),
            )
            found = outcome.solution
            if found is None or not model.below_minimum_success(found.allocation):
                break
            # the model's bound on the failure cost allows for the rounding of its terms:
            # an allocation below the minimum success has no feasible plan
            model.exclude_allocation(found.allocation)
        value, source = combinatorial[name]
        lower = -math.inf if value is None else value
        best = None
        if outcome.status == "infeasible":
            raise ValueError("the problem has no plan: no bound to give")
        if found is not None:
            best = (
                model.failure_probability(found.allocation)
                if name == "failure"
                else model.travel_of(found.orders)
                if name == "travel"
                else float(found.values[OBJECTIVES.index(name)])
            )
        if outcome.bound is not None:
            proven = _in_units(model, name, outcome.bound, lower=True)
            if proven > lower + 1e-12:
                lower, source = proven, "constraint model"
        if lower == -math.inf:
            lower, source = 0.0, "zero"
        optimal = best is not None and best <= lower + 1e-9
        bounds[name] = Bound(name, lower, source, best, optimal)
    return IdealPoint(bounds)


def front_gaps(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    front: Sequence[Planned],
    seconds: float,
) -> dict[str, Gap] | None:
    """A front's proven gap per objective: the ideal point within `seconds`, the constraint
    model hinted with the front's best plan in each objective. `front`: its evaluated plans
    (a search's candidates), at least one; None where the model does not apply."""
    plans = [(c.allocation, c.orders, c.vector) for c in front if c.vector is not None]
    try:
        model = ConstraintModel(problem, mission, distances, semantics)
    except NotModelled:
        return None
    hints = {
        name: model.hint_of(best[0], best[1])
        for k, name in enumerate(OBJECTIVES)
        for best in [min(plans, key=lambda p: p[2][k])]
    }
    ideal = ideal_point(
        problem, mission, distances, semantics, time_limit=seconds, hints=hints, model=model
    )
    return ideal.gaps([p[2] for p in plans])


def _in_units(model: ConstraintModel, name: str, value: int, *, lower: bool = False) -> float:
    """A model value in the objective's units; a lower bound less the rounding of its terms
    (each assignment's cost, each hop's travel where distances are not whole in the model's
    units: by at most 1/2 each), so that it stays proven."""
    if name == "failure":
        return failure_of_cost(max(0, value - (model.assignments + 1) // 2 if lower else value))
    if name == "travel":
        slack = 0 if model.travel_exact or not lower else (model.assignments + 1) / 2
        return max(0.0, value - slack) / model.travel_scale
    return float(value)
