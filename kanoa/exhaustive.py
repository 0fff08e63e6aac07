"""The exact Pareto front by enumeration: every valid allocation with every valid order set.

Decomposed by cluster. An allocation's objectives combine its clusters' (success probabilities
multiply; idle and travel add), and the same cluster (its robots and instances) recurs across
allocations, so each distinct cluster's order sets are enumerated and scored once, keeping its
non-dominated (success, idle, travel) points; an allocation's front is the non-dominated
combination of its clusters' points, and the front the non-dominated union over allocations.

Scoring: under `kanoa` by the earliest schedule (spec §4: it is optimal for every objective and
is what the compact model computes), without Storm; under `kanoa-2022`, whose schedules depend
on the firing order, by checking each cluster model. Either way every point of the front is
then checked by Storm as a whole plan (`kanoa.evaluate.evaluate`).

The work is bounded before it starts: the valid allocations, and per distinct cluster the order
sets to examine (the product over its robots of the orders their own instances allow), must add
up to at most `max_candidates`; otherwise `TooManyCandidates` says how many there are.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass

from kanoa.allocate import Allocation, all_allocations, allocation_rules, count_allocations
from kanoa.cluster import Cluster, cluster_robots
from kanoa.evaluate import Cache, Evaluation, Limits, check_job, evaluate
from kanoa.instances import Mission
from kanoa.orders import Orders, check_orders, robot_sequences
from kanoa.problem import Problem
from kanoa.semantics import Job, Semantics, earliest_schedule, make_job
from kanoa.world import Distances

DEFAULT_MAX_CANDIDATES = 1_000_000
DEFAULT_LIMITS = Limits()

# A cluster's point: (success, idle, travel, orders of its robots); success is maximised.
_Point = tuple[float, float, float, tuple[tuple[str, tuple[str, ...]], ...]]


class TooManyCandidates(Exception):
    """More allocations and order sets than the limit: one line saying how many."""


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
    allocations: int  # valid allocations enumerated
    clusters: int  # distinct clusters scored
    order_sets: int  # order sets examined over the distinct clusters
    seconds: float


def exact_front(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    *,
    max_candidates: int = DEFAULT_MAX_CANDIDATES,
    limits: Limits = DEFAULT_LIMITS,
    builder: str = "explicit",
) -> ExactFront:
    start = time.perf_counter()
    rules = allocation_rules(problem, mission)
    total = count_allocations(problem, rules)
    if total > max_candidates:
        raise TooManyCandidates(
            f"{total:,} valid allocations, more than the limit of {max_candidates:,} candidates"
        )
    robot_order = tuple(r.name for r in problem.robots)
    # a distinct cluster: its instances with their robots (its part of an allocation), with the
    # orders each of its robots' own instances allow; counted as they come, so that a problem
    # over the limit stops early
    clusters: dict[Allocation, tuple[Cluster, dict[str, list[tuple[str, ...]]]]] = {}
    per_allocation: list[tuple[Allocation, list[Allocation]]] = []
    work = total
    for a in all_allocations(problem, rules):
        parts = []
        for c in cluster_robots(mission, a, robot_order):
            part = Allocation(tuple((i, a.of[i]) for i in c.instances))
            if part not in clusters:
                seqs = _sequences(mission, part, c, semantics.consecutive, max_candidates - work)
                clusters[part] = (c, seqs)
                work += math.prod(len(v) for v in seqs.values())
                if work > max_candidates:
                    raise TooManyCandidates(
                        f"{total:,} valid allocations and at least {work - total:,} order sets "
                        f"of their clusters: more than the limit of {max_candidates:,} candidates"
                    )
            parts.append(part)
        per_allocation.append((a, parts))
    order_sets = work - total
    cache = Cache()
    scored = {
        part: _cluster_points(
            problem, mission, distances, part, c, seqs, semantics, cache, limits, builder
        )
        for part, (c, seqs) in clusters.items()
    }
    best: dict[tuple[float, float, float], tuple[Allocation, Orders]] = {}
    min_success = problem.constraints.min_success
    for a, parts in per_allocation:
        combined: list[tuple[float, float, float, tuple[tuple[str, tuple[str, ...]], ...]]] = [
            (1.0, 0.0, 0.0, ())
        ]
        for part in parts:
            combined = _non_dominated(
                (s * s2, i + i2, t + t2, o + o2)
                for s, i, t, o in combined
                for s2, i2, t2, o2 in scored[part]
            )
            if not combined:
                break
        for s, i, t, o in combined:
            if min_success is not None and s < min_success - 1e-12:
                continue
            vector = (1.0 - s, i, t + semantics.travel_offset)
            if vector not in best:
                best[vector] = (a, Orders(o))
    front = _non_dominated_vectors(best)
    points = []
    for vector in front:
        a, o = best[vector]
        ev = evaluate(
            problem,
            mission,
            distances,
            a,
            o,
            semantics,
            limits=limits,
            cache=cache,
            builder=builder,
        )
        if not ev.feasible or ev.objectives is None:
            raise AssertionError(f"an enumerated front point is not feasible: {ev.reason}")
        got = (ev.objectives.failure_probability, ev.objectives.idle, ev.objectives.travel)
        if not all(
            math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-9) for x, y in zip(got, vector, strict=True)
        ):
            raise AssertionError(f"Storm's {got} differs from the enumeration's {vector}")
        points.append(ExactPoint(a, _in_robot_order(o, robot_order), ev))
    return ExactFront(tuple(points), total, len(clusters), order_sets, time.perf_counter() - start)


def _sequences(
    mission: Mission, part: Allocation, cluster: Cluster, consecutive: bool, limit: int
) -> dict[str, list[tuple[str, ...]]]:
    """Per robot of the cluster, the orders its own instances allow (the ordered, and under the
    semantics the consecutive, rules among them); their product is the cluster's order sets."""
    return {
        r: robot_sequences(mission, part, r, consecutive=consecutive, limit=limit)
        for r in cluster.robots
        if r in part.tasks
    }


def _cluster_points(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    part: Allocation,
    cluster: Cluster,
    sequences: dict[str, list[tuple[str, ...]]],
    semantics: Semantics,
    cache: Cache,
    limits: Limits,
    builder: str,
) -> list[_Point]:
    """The non-dominated (success, idle, travel) points of one cluster over its valid orders."""
    robots = list(sequences)
    points = []
    for perms in itertools.product(*(sequences[r] for r in robots)):
        orders = Orders(tuple(zip(robots, perms, strict=True)))
        if not check_orders(mission, part, orders, consecutive=semantics.consecutive):
            continue
        job = make_job(problem, mission, distances, part, cluster, orders, semantics)
        value = _score(job, cache, limits, builder)
        if value is not None:
            points.append((*value, orders.sequences))
    return _non_dominated(points)


def _score(
    job: Job, cache: Cache, limits: Limits, builder: str
) -> tuple[float, float, float] | None:
    """(success, idle, travel) of a cluster job, None when infeasible."""
    if job.semantics.predecessor_clock:  # kanoa-2022: the model decides
        r = check_job(job, limits=limits, cache=cache, builder=builder).result
        if not r.is_feasible:
            return None
        return (r.success, r.idle or 0.0, r.travel or 0.0)
    schedule = earliest_schedule(job)
    if schedule is None:
        return None
    if max((t[-1].end for t in schedule.values() if t), default=0) > job.time_available:
        return None
    idles = [sum(t.start - t.arrive for t in ts) for ts in schedule.values()]
    if job.max_idle is not None and max(idles, default=0) > job.max_idle:
        return None
    success = math.prod(s.success for r in job.robots for s in r.steps)
    return (success, float(sum(idles)), job.travel_cost)


def _key(success: float, idle: float, travel: float) -> tuple[float, float, float]:
    """A point as compared: products of the same factors in another order differ in their
    last bits, and must not make a dominated point look better (spec §9's tolerances)."""
    return (round(-success, 12), round(idle, 9), round(travel, 9))


def _non_dominated(points: Iterable[_Point]) -> list[_Point]:
    """Points no other dominates (more success, less idle, less travel), one per value."""
    unique: dict[tuple[float, float, float], _Point] = {}
    for p in points:
        unique.setdefault(_key(p[0], p[1], p[2]), p)
    keys = sorted(unique)
    kept: list[tuple[float, float, float]] = []
    for k in keys:  # sorted: a point can only be dominated by one before it
        if not any(all(a <= b for a, b in zip(q, k, strict=True)) for q in kept):
            kept.append(k)
    return [unique[k] for k in kept]


def _non_dominated_vectors(
    vectors: Iterable[tuple[float, float, float]],
) -> list[tuple[float, float, float]]:
    by_key = {_key(1.0 - v[0], v[1], v[2]): v for v in sorted(vectors, reverse=True)}
    kept: list[tuple[float, float, float]] = []
    for k in sorted(by_key):
        if not any(all(a <= b for a, b in zip(q, k, strict=True)) for q in kept):
            kept.append(k)
    return [by_key[k] for k in kept]


def _in_robot_order(orders: Orders, robot_order: tuple[str, ...]) -> Orders:
    of = orders.of
    return Orders(tuple((r, of[r]) for r in robot_order if r in of))
