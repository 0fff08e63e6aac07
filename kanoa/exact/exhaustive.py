"""The exact Pareto front by enumeration: every valid allocation with every valid order set,
less what a bound proves cannot reach the front.

Three decompositions keep it small:
- independent parts (`kanoa.schedule.parts`): a plan is one plan per part, so the front is the
  non-dominated combination of the parts' fronts (successes multiply, idle and travel add);
- clusters: for one allocation, an order set is one order set per cluster, combined the same way;
- objectives: an allocation alone fixes the success probability, and each robot's travel
  depends only on its own order, so an allocation's plans are bounded below by (its failure,
  idle 0, the sum of its robots' shortest own orders).

In one part, the allocations are taken in order of that bound and skipped when a plan already
found weakly dominates it. A cluster's order sets are taken in order of travel (a merge of its
robots' orders sorted by route), and stop when one has no idle (nothing later can be better) or
when the bound of the allocation's plans at that travel is dominated. Distinct clusters are
enumerated once and resumed when a later allocation needs more of them.

Scoring: under `kanoa` by the earliest schedule (spec §4: it is optimal for every objective and
is what the compact model computes), without Storm; under `kanoa-2022`, whose schedules depend on
the firing order, by checking each cluster model. Either way every point of the front is then
checked by Storm as a whole plan (`kanoa.mdp.evaluation.evaluate`).

Robots that cannot finish an instance within the time available under any plan are not
considered for it (`kanoa.schedule.candidacy`). The work is bounded: the valid allocations of the
parts must be at most `max_candidates` before anything is scored, and those with the order sets
scored must stay within it; otherwise `TooManyCandidates` says how many there are.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from kanoa.mdp import DEFAULT_BUILDER, Cache, Evaluation, Limits, check_job, evaluate
from kanoa.model import Distances, Mission, Problem, expand_mission
from kanoa.pareto import PartPoint, combine, key
from kanoa.schedule import (
    Allocation,
    Cluster,
    Job,
    Orders,
    Part,
    RouteCosts,
    Rules,
    Semantics,
    all_allocations,
    allocation_rules,
    cluster_robots,
    count_allocations,
    earliest_schedule,
    independent_parts,
    lateness,
    make_job,
    part_problem,
    reachable_rules,
)

DEFAULT_LIMITS = Limits()
DEFAULT_MAX_CANDIDATES = 5_000_000  # most allocations plus order sets enumerated
_CHUNK = 512  # allocations between two vectorised filters of the rest by the plans found
_BLOCK = 1 << 18  # allocations whose bounds are computed at once

# (instance, robots) or (robot, order) pairs of a plan
_Pairs = tuple[tuple[str, tuple[str, ...]], ...]


class TooManyCandidates(Exception):
    """More allocations and order sets than the limit: one line saying how many."""


class Unbounded(TooManyCandidates):
    """The enumeration's bounds do not hold for the problem: with recovery after failure
    (spec §8) an allocation no longer fixes the success probability."""


@dataclass(frozen=True)
class ExactPoint:
    allocation: Allocation
    orders: Orders
    evaluation: Evaluation  # checked by Storm, feasible

    @property
    def vector(self) -> tuple[float, float, float]:
        o = self.evaluation.objectives
        assert o is not None
        return (o.failure_probability, o.idle, o.travel)


@dataclass(frozen=True)
class ExactFront:
    points: tuple[ExactPoint, ...]  # one per distinct objective vector, sorted
    parts: tuple[Part, ...]  # the independent parts enumerated apart
    allocations: int  # valid allocations of the parts
    expanded: int  # allocations whose bound no plan found dominated: their orders were examined
    clusters: int  # distinct clusters whose order sets were examined
    order_sets: int  # order sets scored
    robot_orders: int  # robot orders made whole to join robots with joint instances
    seconds: float


@dataclass
class CandidateBudget:
    """The candidates an exact front may examine (valid allocations, order sets, robot orders
    made whole) and the counts so far: TooManyCandidates past the limit."""

    limit: int
    allocations: int
    order_sets: int = 0
    robot_orders: int = 0
    expanded: int = 0
    clusters: int = 0

    def generate(self) -> None:
        """One robot order made whole, to join the orders of robots with joint instances."""
        self.robot_orders += 1
        self._check()

    def score(self) -> None:
        self.order_sets += 1
        self._check()

    def _check(self) -> None:
        if self.allocations + self.order_sets + self.robot_orders > self.limit:
            raise TooManyCandidates(
                f"{self.allocations:,} valid allocations, and more order sets and robot orders "
                f"to examine than the rest of the limit of {self.limit:,} candidates"
            )


def exact_front(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    *,
    max_candidates: int = DEFAULT_MAX_CANDIDATES,
    limits: Limits = DEFAULT_LIMITS,
    builder: str = DEFAULT_BUILDER,
) -> ExactFront:
    start = time.perf_counter()
    if any(
        c.recovery.kind == "help" or (c.recovery.kind == "retry" and c.recovery.amount > 0)
        for r in problem.robots
        for c in r.capabilities
    ):
        raise Unbounded(
            "the exhaustive strategy's bounds take an allocation's success probability as "
            "fixed, and recovery after failure (on failure: retry or help) makes it depend on "
            "the orders; use another strategy"
        )
    # only robots that can finish an instance in time: the rest are in no feasible plan
    rules = reachable_rules(problem, mission, distances, semantics)
    parts = independent_parts(problem, mission, rules)
    subs = [part_problem(problem, p) for p in parts]
    part_rules = [
        reachable_rules(s, m, distances, semantics)
        for s, m in ((s, expand_mission(s)) for s in subs)
    ]
    counts = [count_allocations(s, r) for s, r in zip(subs, part_rules, strict=True)]
    total = sum(counts)
    split = f" over {len(parts)} independent parts" if len(parts) > 1 else ""
    if total > max_candidates:
        raise TooManyCandidates(
            f"{total:,} valid allocations{split}, more than the limit of "
            f"{max_candidates:,} candidates"
        )
    budget = CandidateBudget(max_candidates, total)
    cache = Cache()
    fronts: list[list[PartPoint]] = []
    for sub, sub_rules in zip(subs, part_rules, strict=True):
        if 0 in counts or (fronts and not fronts[-1]):
            break  # a part without a plan: the problem has none
        fronts.append(
            PartEnumeration(
                sub, distances, semantics, cache, limits, builder, budget, sub_rules
            ).front()
        )
    combined = combine(fronts) if len(fronts) == len(subs) else []
    min_success = problem.constraints.min_success
    if min_success is not None:  # only success decides: it commutes with dominance
        combined = [p for p in combined if p[0] >= min_success - 1e-12]
    robot_order = tuple(r.name for r in problem.robots)
    instance_order = {i.id: k for k, i in enumerate(mission.instances)}
    points = []
    for s, i, t, pieces in sorted(combined, key=lambda p: key(p[0], p[1], p[2])):
        alloc = [pair for part_alloc, _ in pieces for pair in part_alloc]
        a = Allocation(tuple(sorted(alloc, key=lambda x: instance_order[x[0]])))
        o = _in_robot_order(Orders(tuple(p for _, orders in pieces for p in orders)), robot_order)
        ev = evaluate(
            problem, mission, distances, a, o, semantics, limits=limits, cache=cache,
            builder=builder,
        )  # fmt: skip
        if not ev.feasible or ev.objectives is None:
            raise AssertionError(f"an enumerated front point is not feasible: {ev.reason}")
        vector = (1.0 - s, i, t + semantics.travel_offset)
        got = (ev.objectives.failure_probability, ev.objectives.idle, ev.objectives.travel)
        if not all(
            math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-9) for x, y in zip(got, vector, strict=True)
        ):
            raise AssertionError(f"Storm's {got} differs from the enumeration's {vector}")
        points.append(ExactPoint(a, o, ev))
    return ExactFront(
        tuple(points),
        parts,
        total,
        budget.expanded,
        budget.clusters,
        budget.order_sets,
        budget.robot_orders,
        time.perf_counter() - start,
    )


class PartEnumeration:
    """The front of one part (a problem of its own), by the bounds above."""

    def __init__(
        self,
        problem: Problem,
        distances: Distances,
        semantics: Semantics,
        cache: Cache,
        limits: Limits,
        builder: str,
        budget: CandidateBudget,
        rules: Rules | None = None,
    ) -> None:
        self.problem = problem
        self.mission = expand_mission(problem)
        self.distances = distances
        self.semantics = semantics
        self.cache = cache
        self.limits = limits
        self.builder = builder
        self.budget = budget
        self.rules = rules or allocation_rules(problem, self.mission)
        self.robot_order = tuple(r.name for r in problem.robots)
        self.archive = _Archive()
        self.clusters: dict[Allocation, _ClusterOrders] = {}

        def hop(a: str, b: str) -> float:
            return semantics.hop_cost(distances(a, b))

        self.hop = hop
        self.routes = lru_cache(maxsize=None)(self._routes)
        self.shortest = lru_cache(maxsize=None)(self._shortest)
        self.sequences = lru_cache(maxsize=256)(self._sequences)

    # ---- robots' own orders

    def _own(self, robot: str, instances: tuple[str, ...]) -> Allocation:
        return Allocation(tuple((i, (robot,)) for i in instances))

    def _routes(self, robot: str) -> RouteCosts:
        """The robot's orders of any set of the instances it may take."""
        universe = [
            i for i, e in zip(self.rules.instances, self.rules.eligible, strict=True) if robot in e
        ]
        return RouteCosts(
            self.mission,
            robot,
            universe,
            self.problem.robot[robot].start,
            self.hop,
            consecutive=self.semantics.consecutive,
            max_states=self.budget.limit,
        )

    def _shortest(self, robot: str, instances: tuple[str, ...]) -> float:
        try:
            cost = self.routes(robot).shortest(instances)
        except OverflowError as e:
            raise TooManyCandidates(f"{robot}'s own orders: {e}") from None
        return math.inf if cost is None else cost

    def _sequences(self, robot: str, instances: tuple[str, ...]) -> _Sorted:
        """The robot's own orders, cheapest route first, generated as asked."""
        return _Sorted(
            (cost, ((robot, seq),)) for cost, seq in self.routes(robot).sequences(instances)
        )

    def _joint_orders(self, robots: Sequence[str], part: Allocation) -> _Sorted:
        """Robots that share joint instances: the order sets of theirs in which every two
        meet their shared instances in the same order (else they deadlock), cheapest first.
        Built whole, robot by robot, joining on those projections."""
        rows: list[tuple[float, _Pairs]] = [(0.0, ())]
        for r in robots:
            mine = set(part.tasks[r])
            shared = [
                (k, mine & set(part.tasks[q])) for k, q in enumerate(robots[: len(rows[0][1])])
            ]
            shared = [(k, j) for k, j in shared if j]
            by_key: dict[tuple[tuple[str, ...], ...], list[tuple[float, tuple[str, ...]]]] = {}
            for cost, seq in self._own_orders(r, part.tasks[r]):
                key = tuple(tuple(x for x in seq if x in j) for _, j in shared)
                by_key.setdefault(key, []).append((cost, seq))
            joined = []
            for cost, pairs in rows:
                key = tuple(tuple(x for x in pairs[k][1] if x in j) for k, j in shared)
                for c2, seq in by_key.get(key, ()):
                    joined.append((cost + c2, (*pairs, (r, seq))))
            rows = joined
        rows.sort(key=lambda row: row[0])
        return _Sorted(iter(rows))

    def _own_orders(
        self, robot: str, instances: tuple[str, ...]
    ) -> list[tuple[float, tuple[str, ...]]]:
        """All of the robot's own orders with their costs (within the budget)."""
        out = []
        for cost, pairs in self.sequences(robot, instances).all():
            self.budget.generate()
            out.append((cost, pairs[0][1]))
        return out

    # ---- the part's allocations

    def front(self) -> list[PartPoint]:
        """The part's front: each point carries ((its allocation pairs, its orders pairs),)."""
        codes, f, t = self.allocation_bounds()
        if not len(codes):
            return []
        # good plans first, so that the bound bites early: scaled failure plus scaled travel
        spread = [max(float(v.max() - v.min()), 1e-12) for v in (f, t)]
        order = np.argsort((f - f.min()) / spread[0] + (t - t.min()) / spread[1], kind="stable")
        bounds = np.stack([f, np.zeros_like(f), t], axis=1)
        seen = -1
        for begin in range(0, len(order), _CHUNK):
            chunk = order[begin : begin + _CHUNK]
            if self.archive.version != seen:  # drop the bounds that new plans dominate
                seen = self.archive.version
                chunk = chunk[~self.archive.dominates_all(bounds[chunk])]
            for k in chunk.tolist():
                failure, travel = float(f[k]), float(t[k])
                if not self.archive.dominates(failure, 0.0, travel):
                    self._expand(self._decode(int(codes[k])), failure, travel)
        return [(1.0 - fv, i, tv, ((a, o),)) for fv, i, tv, a, o in self.archive.plans]

    # ---- allocations as codes: the digits of the instances with a choice

    @cached_property
    def _choices(self) -> list[int]:
        """The instances with more than one robot set to choose from."""
        return [k for k, o in enumerate(self.rules.options) if len(o) > 1]

    def _decode(self, code: int) -> Allocation:
        options = self.rules.options
        choice = [o[0] for o in options]
        for k in reversed(self._choices):
            code, j = divmod(code, len(options[k]))
            choice[k] = options[k][j]
        return Allocation(tuple(zip(self.rules.instances, choice, strict=True)))

    def allocation_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every valid allocation's code, failure and travel bound (the sum of its robots'
        shortest own orders), computed over the whole product of the choices at once: the
        global rules are per-robot counts, checked on the robots' instance sets."""
        rules, options, choices = self.rules, self.rules.options, self._choices
        instances = self.mission.instance
        robot = self.problem.robot
        sizes = [len(options[k]) for k in choices]
        product = math.prod(sizes) if all(options) else 0
        if product == 0:  # some instance no robot set may take
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
        if product > 4 * self.budget.limit:  # the global rules leave a small part of it
            return self.allocation_bounds_one_by_one()
        fixed_success = math.prod(
            robot[r].skills[instances[rules.instances[k]].type].success
            for k, o in enumerate(options)
            if len(o) == 1
            for r in o[0]
        )
        fixed = {
            r: tuple(
                i
                for i, o in zip(rules.instances, options, strict=True)
                if len(o) == 1 and r in o[0]
            )
            for r in rules.robots
        }
        factors = [
            np.array(
                [
                    math.prod(
                        robot[r].skills[instances[rules.instances[k]].type].success for r in o
                    )
                    for o in options[k]
                ]
            )
            for k in choices
        ]
        takes = {r: [np.array([r in o for o in options[k]]) for k in choices] for r in rules.robots}
        out = []
        for begin in range(0, product, _BLOCK):
            codes = np.arange(begin, min(begin + _BLOCK, product), dtype=np.int64)
            rest = codes.copy()
            digits = [np.zeros(0, dtype=np.int64)] * len(choices)
            for b in reversed(range(len(choices))):
                rest, digits[b] = np.divmod(rest, sizes[b])
            success = np.full(len(codes), float(fixed_success))
            for b in range(len(choices)):
                success *= factors[b][digits[b]]
            valid = np.ones(len(codes), dtype=bool)
            travel = np.zeros(len(codes))
            for r in rules.robots:
                mask = np.zeros(len(codes), dtype=np.int64)
                for b in range(len(choices)):
                    if takes[r][b].any():
                        mask |= takes[r][b][digits[b]].astype(np.int64) << b
                count = _popcount(mask) + len(fixed[r])
                if r in rules.limits:
                    valid &= count <= rules.limits[r]
                if rules.all_deployed:
                    valid &= count >= 1
                unique, inverse = np.unique(mask, return_inverse=True)
                cost = np.array(
                    [self.shortest(r, self._instances(fixed[r], int(u))) for u in unique]
                )
                travel += cost[inverse]
            valid &= np.isfinite(travel)  # some robot has no valid order of its own
            out.append((codes[valid], 1.0 - success[valid], travel[valid]))
        return (
            np.concatenate([c for c, _, _ in out]),
            np.concatenate([f for _, f, _ in out]),
            np.concatenate([t for _, _, t in out]),
        )

    def _instances(self, fixed: tuple[str, ...], mask: int) -> tuple[str, ...]:
        """A robot's instances in mission order: its fixed ones and those of its mask's bits."""
        chosen = {self.rules.instances[k] for b, k in enumerate(self._choices) if mask >> b & 1}
        return tuple(i for i in self.rules.instances if i in chosen or i in fixed)

    def allocation_bounds_one_by_one(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As `allocation_bounds`, enumerating only the valid allocations (the global rules
        prune)."""
        options = self.rules.options
        index = [{o: j for j, o in enumerate(opts)} for opts in options]
        robot = self.problem.robot
        instances = self.mission.instance
        codes, failures, travels = [], [], []
        for a in all_allocations(self.problem, self.rules):
            code, success = 0, 1.0
            for k, (inst, robots) in enumerate(a.robots):
                if len(options[k]) > 1:
                    code = code * len(options[k]) + index[k][robots]
                for r in robots:
                    success *= robot[r].skills[instances[inst].type].success
            travel = sum(self.shortest(r, mine) for r, mine in a.tasks.items())
            if travel < math.inf:
                codes.append(code)
                failures.append(1.0 - success)
                travels.append(travel)
        return np.array(codes, dtype=np.int64), np.array(failures), np.array(travels)

    def _expand(self, a: Allocation, failure: float, travel_bound: float) -> None:
        """Score the allocation's order sets that may still reach the front."""
        self.budget.expanded += 1
        combined: list[tuple[float, float, _Pairs]] = [(0.0, 0.0, ())]  # idle, travel, orders
        for c in cluster_robots(self.mission, a, self.robot_order):
            part = Allocation(tuple((i, a.of[i]) for i in c.instances))
            orders = self.clusters.get(part)
            if orders is None:
                orders = self.clusters[part] = self._cluster_orders(part, c)
                self.budget.clusters += 1
            own = sum(self.shortest(r, part.tasks[r]) for r in c.robots)
            rest = travel_bound - own
            # at travel t of this cluster, the allocation's plans are at least (failure, 0,
            # t + rest): beyond the least such t that a found plan dominates, nothing is needed
            cut = self.archive.least_travel(failure, 0.0)
            points = orders.until(None if cut is None else cut - rest)
            if not points:
                return
            combined = _non_dominated_2d(
                (i + i2, t + t2, o + o2) for i, t, o in combined for i2, t2, o2 in points
            )
        pairs = a.robots
        for idle, travel, orders_pairs in combined:
            self.archive.add(failure, idle, travel, pairs, orders_pairs)

    def _cluster_orders(self, part: Allocation, cluster: Cluster) -> _ClusterOrders:
        robots = [r for r in cluster.robots if r in part.tasks]
        # robots linked by joint instances are enumerated together, the others apart
        parent = {r: r for r in robots}

        def find(r: str) -> str:
            while parent[r] != r:
                r = parent[r]
            return r

        for _, together in part.robots:
            for q in together[1:]:
                parent[find(q)] = find(together[0])
        groups: dict[str, list[str]] = {}
        for r in robots:
            groups.setdefault(find(r), []).append(r)
        sources = [
            self.sequences(g[0], part.tasks[g[0]]) if len(g) == 1 else self._joint_orders(g, part)
            for g in groups.values()
        ]

        def score(orders: _Pairs) -> tuple[float, float] | None:
            self.budget.score()
            job = make_job(
                self.problem,
                self.mission,
                self.distances,
                part,
                cluster,
                Orders(orders),
                self.semantics,
            )
            return _score(job, self.cache, self.limits, self.builder)

        return _ClusterOrders(sources, score)


class _Sorted:
    """A list of (cost, orders) made as far as asked, cheapest first."""

    def __init__(self, items: Iterator[tuple[float, _Pairs]]) -> None:
        self.items = items
        self.made: list[tuple[float, _Pairs]] = []
        self.ended = False

    def get(self, k: int) -> tuple[float, _Pairs] | None:
        while len(self.made) <= k and not self.ended:
            item = next(self.items, None)
            if item is None:
                self.ended = True
            else:
                self.made.append(item)
        return self.made[k] if k < len(self.made) else None

    def all(self) -> list[tuple[float, _Pairs]]:
        k = len(self.made)
        while self.get(k) is not None:
            k += 1
        return self.made


@dataclass
class _ClusterOrders:
    """A cluster's order sets in order of travel (a merge of its sources: robots apart, or
    robots with joint instances together), scored as far as asked, with the non-dominated
    (idle, travel) points so far."""

    sources: Sequence[_Sorted]
    score: Callable[[_Pairs], tuple[float, float] | None]
    points: list[tuple[float, float, _Pairs]] = field(default_factory=list)
    done: bool = False
    heap: list[tuple[float, tuple[int, ...], int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        first = (0,) * len(self.sources)
        travel = self._travel(first)
        if travel is None:
            self.done = True
        else:
            self.heap = [(travel, first, 0)]

    def _travel(self, idx: tuple[int, ...]) -> float | None:
        total = 0.0
        for source, k in zip(self.sources, idx, strict=True):
            item = source.get(k)
            if item is None:
                return None
            total += item[0]
        return total

    def until(self, cut: float | None) -> list[tuple[float, float, _Pairs]]:
        """The points of every order set with travel below `cut` (None: of every one)."""
        while self.heap and not self.done:
            travel, idx, low = self.heap[0]
            if cut is not None and travel >= cut - 1e-9:
                break
            heapq.heappop(self.heap)
            # each index tuple once: raise only positions at or after the last one raised
            for j in range(low, len(idx)):
                nxt = (*idx[:j], idx[j] + 1, *idx[j + 1 :])
                t = self._travel(nxt)
                if t is not None:
                    heapq.heappush(self.heap, (t, nxt, j))
            orders = tuple(
                pair
                for source, k in zip(self.sources, idx, strict=True)
                for pair in source.made[k][1]
            )
            value = self.score(orders)
            if value is None:
                continue
            idle, travel = value
            self.points = _non_dominated_2d([*self.points, (idle, travel, orders)])
            if idle <= 1e-9:  # every later order set travels as far or further
                self.done = True
        if not self.heap:
            self.done = True
        return self.points


class _Archive:
    """The non-dominated plans found so far in a part: (failure, idle, travel) with their pairs."""

    def __init__(self) -> None:
        self.plans: list[tuple[float, float, float, _Pairs, _Pairs]] = []
        self.keys: list[tuple[float, float, float]] = []
        self.version = 0

    def dominates(self, failure: float, idle: float, travel: float) -> bool:
        """Whether a plan found weakly dominates the point (within spec §9's tolerances)."""
        k = key(1.0 - failure, idle, travel)
        return any(q[0] <= k[0] and q[1] <= k[1] and q[2] <= k[2] for q in self.keys)

    def dominates_all(self, points: np.ndarray) -> np.ndarray:
        if not self.keys:
            return np.zeros(len(points), dtype=bool)
        q = np.array(self.keys)
        k = np.stack(
            [
                np.round(points[:, 0] - 1.0, 12),
                np.round(points[:, 1], 9),
                np.round(points[:, 2], 9),
            ],
            axis=1,
        )
        return (q[None, :, :] <= k[:, None, :]).all(axis=2).any(axis=1)

    def least_travel(self, failure: float, idle: float) -> float | None:
        """The least travel of the plans found with at most this failure and idle."""
        k = key(1.0 - failure, idle, 0.0)
        t = [q[2] for q in self.keys if q[0] <= k[0] and q[1] <= k[1]]
        return min(t) if t else None

    def add(
        self, failure: float, idle: float, travel: float, alloc: _Pairs, orders: _Pairs
    ) -> None:
        if self.dominates(failure, idle, travel):
            return
        k = key(1.0 - failure, idle, travel)
        kept = [
            (p, q)
            for p, q in zip(self.plans, self.keys, strict=True)
            if not (k[0] <= q[0] and k[1] <= q[1] and k[2] <= q[2])
        ]
        self.plans = [p for p, _ in kept] + [(failure, idle, travel, alloc, orders)]
        self.keys = [q for _, q in kept] + [k]
        self.version += 1


def _score(job: Job, cache: Cache, limits: Limits, builder: str) -> tuple[float, float] | None:
    """(idle, travel) of a cluster job, None when infeasible (its success is the allocation's)."""
    if job.semantics.predecessor_clock:  # kanoa-2022: the model decides
        r = check_job(job, limits=limits, cache=cache, builder=builder).result
        if not r.is_feasible:
            return None
        return (r.idle or 0.0, r.travel or 0.0)
    schedule = earliest_schedule(job)
    if schedule is None:
        return None
    if lateness(job, schedule):
        return None
    idles = [sum(t.start - t.arrive for t in ts) for ts in schedule.values()]
    if job.max_idle is not None and max(idles, default=0) > job.max_idle:
        return None
    return (float(sum(idles)), job.travel_cost)


def _popcount(m: np.ndarray) -> np.ndarray:
    count = np.zeros(len(m), dtype=np.int64)
    while m.any():
        count += m & 1
        m = m >> 1
    return count


def _non_dominated_2d(
    points: Iterable[tuple[float, float, _Pairs]],
) -> list[tuple[float, float, _Pairs]]:
    """(idle, travel) points no other dominates, one per value: a staircase."""
    unique: dict[tuple[float, float], tuple[float, float, _Pairs]] = {}
    for p in points:
        unique.setdefault((round(p[0], 9), round(p[1], 9)), p)
    kept = []
    least = math.inf
    for k in sorted(unique):  # by idle, then travel: kept while travel falls
        if k[1] < least:
            kept.append(unique[k])
            least = k[1]
    return kept


def _in_robot_order(orders: Orders, robot_order: tuple[str, ...]) -> Orders:
    of = orders.of
    return Orders(tuple((r, of[r]) for r in robot_order if r in of))
