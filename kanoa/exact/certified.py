"""The exact Pareto front by constraint programming (kanoa/exact/constraint_model.py), anytime.

Lexicographic solves in the search region (kanoa/pareto/region.py): the plans that no point found so
far weakly dominates are a union of boxes (each objective below a bound). A box's lexicographic
minimum (least failure, then least idle at that failure, then least travel at both) is
non-dominated: a plan dominating it would lie in the same box and come first. So each round
asks one open box, and either adds a point of the exact front (which splits the boxes it lies
in) or proves the box empty; when every box is empty the front is complete. Each solve only
bounds the objectives: no disjunction of exclusions, which made the last proof of a front dear
(floor6's: over 10 minutes against 12 s by boxes). A round stopped by the time limit still
yields a plan (not proven optimal) or ends the run (nothing found in time).

Each point is a plan checked by Storm (kanoa/mdp/evaluation.py); its objectives are Storm's. The
excluded region uses them too: a plan's earliest schedule never idles more than the solver's
schedule of the same orders.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from kanoa.exact.constraint_model import OBJECTIVES, ConstraintModel, Solution
from kanoa.mdp import Cache, Evaluation, Limits, evaluate
from kanoa.model import Distances, Mission, Problem
from kanoa.pareto import add_point, mark_empty, whole_region
from kanoa.schedule import Allocation, Orders, Semantics

STAGES = ("failure", "idle", "travel")
UNBOUNDED = 2**62  # a box bound beyond every plan's objectives: no bound
DEFAULT_LIMITS = Limits()


@dataclass(frozen=True)
class CertifiedPoint:
    allocation: Allocation
    orders: Orders
    evaluation: Evaluation  # checked by Storm, feasible
    proven: bool  # every solve of its round was optimal: the point is Pareto-optimal
    seconds: float  # since the start of the run, when it was found

    @property
    def vector(self) -> tuple[float, float, float]:
        o = self.evaluation.objectives
        assert o is not None
        return (o.failure_probability, o.idle, o.travel)


@dataclass(frozen=True)
class CertifiedFront:
    points: tuple[CertifiedPoint, ...]  # in the order found (lexicographic)
    complete: bool  # proven: no plan outside these points is non-dominated
    solves: int
    seconds: float
    stopped: str | None = None  # why the run ended before a proof ("time limit"), if it did
    # proven lower bounds of the objectives, in the constraint model's units
    ideal: Mapping[str, int] = field(default_factory=dict)

    @property
    def proven(self) -> int:
        return sum(p.proven for p in self.points)


def lexicographic_minimum(
    model: ConstraintModel,
    order: Sequence[str],
    *,
    time_limit: float | None = None,
    work_limit: float | None = None,
    workers: int = 2,
    hint: Solution | None = None,
    at_most: Mapping[str, int] | None = None,
) -> tuple[Solution | None, bool, str, int]:
    """The plan least in the first objective, then the next at that value, and so on, among
    the plans with objectives at most `at_most`: (the plan or None, whether every solve was
    optimal, the first solve's status when it found nothing, the number of solves). Out of
    time, the best plan found so far."""
    start = time.perf_counter()
    bounds: dict[str, int] = dict(at_most or {})
    found: Solution | None = None
    solves = 0
    for stage in order:
        remaining = None if time_limit is None else time_limit - (time.perf_counter() - start)
        if remaining is not None and remaining <= 0:
            return found, False, "unknown", solves
        outcome = model.solve(
            stage,
            at_most=bounds,
            time_limit=remaining,
            work_limit=None if work_limit is None else work_limit / len(order),
            workers=workers,
            hint=found or hint,
        )
        solves += 1
        if outcome.solution is None:
            return found, False, outcome.status, solves
        found = outcome.solution
        if outcome.status != "optimal":
            return found, False, outcome.status, solves
        bounds[stage] = found.values[OBJECTIVES.index(stage)]
    return found, True, "optimal", solves


def certified_front(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    *,
    time_limit: float | None = None,
    round_limit: float | None = None,
    known: Sequence[tuple[Allocation, Orders, tuple[float, float, float]]] = (),
    ideal: bool = True,
    objective_orders: Sequence[Sequence[str]] = (STAGES,),
    workers: int = 2,
    limits: Limits = DEFAULT_LIMITS,
    cache: Cache | None = None,
    on_point: Callable[[CertifiedPoint], None] | None = None,
    model: ConstraintModel | None = None,
) -> CertifiedFront:
    """The exact front by lexicographic solves in the search region's boxes (see the module's
    text); each point goes to `on_point` as it is found. Ctrl-C ends it with the points found.

    `known` plans (allocation, orders and objectives: a search's front, say) are taken out of
    the region from the start, with what they dominate: the points found are then only plans
    that none of them weakly dominates, and `complete` says that no more exist (the known
    points and the new ones hold the exact front). A round out of its time (`round_limit`, or
    what is left of `time_limit`) gives the best plan it found, not proven, and the next round
    goes on from there. `ideal`: first each objective's least value (proven bounds close the
    boxes below them). `objective_orders`: the objectives' order in each round, taken in turn
    (any order gives a non-dominated plan)."""
    start = time.perf_counter()
    model = model or ConstraintModel(problem, mission, distances, semantics)
    cache = cache or Cache()
    points: list[CertifiedPoint] = []
    solves = 0
    complete = False
    stopped: str | None = None
    hint: Solution | None = None
    least: dict[str, int] = {}
    rounds = 0
    region = whole_region((UNBOUNDED,) * len(OBJECTIVES))
    for allocation, orders, (_, idle, _) in known:
        # failure and travel as the model counts them (each hop rounded to its units)
        known_plan = model.hint_of(allocation, orders)
        hint = hint or known_plan
        failure, _, travel = known_plan.values
        region = add_point(region, (failure, math.ceil(idle - 1e-9), travel))

    def left(cap: float | None = None) -> float | None:
        rest = None if time_limit is None else time_limit - (time.perf_counter() - start)
        if cap is None:
            return rest
        return cap if rest is None else min(rest, cap)

    try:
        for name in OBJECTIVES if ideal else ():
            remaining = left()
            if remaining is not None and remaining <= 0:
                break
            outcome = model.solve(name, time_limit=remaining, workers=workers, hint=hint)
            solves += 1
            if outcome.status == "infeasible":
                complete = True  # no plan at all
                break
            if outcome.solution is not None:
                hint = outcome.solution
            if outcome.bound is not None:
                least[name] = outcome.bound
                model.at_least(name, outcome.bound)
        while not complete:
            boxes = region.open
            if not boxes:
                complete = True  # every box proven empty: nothing left outside the points
                break
            box = boxes[0]
            bounded = zip(OBJECTIVES, box.upper, strict=True)
            at_most = {n: u - 1 for n, u in bounded if u < UNBOUNDED}
            if any(v < least.get(n, v) for n, v in at_most.items()):
                region = mark_empty(region, box)  # below a proven least value
                continue
            remaining = left(round_limit)
            if remaining is not None and remaining <= 0:
                stopped = "time limit"
                break
            order = objective_orders[rounds % len(objective_orders)]
            rounds += 1
            found, proven, status, n = lexicographic_minimum(
                model, order, time_limit=remaining, workers=workers, hint=hint, at_most=at_most
            )
            solves += n
            if found is None:
                if status != "infeasible":
                    stopped = "time limit"
                    break
                region = mark_empty(region, box)
                continue
            hint = found
            ev = evaluate(
                problem, mission, distances, found.allocation, found.orders, semantics,
                limits=limits, cache=cache,
            )  # fmt: skip
            if not ev.feasible or ev.objectives is None:
                if model.below_minimum_success(found.allocation):
                    # the model's bound on the failure cost allows for the rounding of its
                    # terms; this allocation is below the minimum: no plan of it is feasible
                    model.exclude_allocation(found.allocation)
                    continue
                raise AssertionError(
                    f"the constraint model's plan is not feasible for Storm: {ev.reason}"
                )
            o = ev.objectives
            values = (
                found.values[0],
                min(found.values[1], math.ceil(o.idle - 1e-9)),
                # the model's own count: each hop rounded to its travel units
                found.values[2],
            )
            point = CertifiedPoint(
                found.allocation, found.orders, ev, proven, time.perf_counter() - start
            )
            points.append(point)
            if on_point is not None:
                on_point(point)
            region = add_point(region, values)
    except KeyboardInterrupt:
        stopped = "interrupted"
    # a point found out of time may be dominated by a later one
    kept = [
        p for p in points if not any(_dominates(q.vector, p.vector) for q in points if q is not p)
    ]
    return CertifiedFront(
        tuple(kept), complete, solves, time.perf_counter() - start, stopped, least
    )


def _dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    return all(x <= y + 1e-9 for x, y in zip(a, b, strict=True)) and any(
        x < y - 1e-9 for x, y in zip(a, b, strict=True)
    )
