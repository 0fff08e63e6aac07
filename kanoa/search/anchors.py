"""The constraint model's plans inside the search (kanoa/search/nsga.py): anchors and boxes.

NSGA-II and its local steps find least failure and least travel by themselves. Plans of low
idle on a connected mission are a matter of timing (partners of a joint task arriving together
when the earlier one has something worth doing first), several moves from any plan the search
holds. So the search asks the constraint model (kanoa/exact/constraint_model.py) for:

- the **anchor**: the lexicographic minimum of idle, then failure, then travel;
- the **routes seed**, before the first generation: the plan that follows the routes of travel's
  relaxation (kanoa/exact/route_bounds.py), the least travel there is where it is feasible (floor36:
  341, found by no search before; floor12, floor24, floor48: their best-known least travel);
- **boxes**, the epsilon-constraint method's steps without its proofs: for each gap between two
  idle levels of the front (a < b), the least travel (then the least idle at it) with idle
  <= b - 1 and failure at most that of the most reliable plan there, and then at any failure.
  The first is the one that pays: floor12's box of idle <= 7 at the front's failure gave its
  missing point (5, 172), optimal, in 1.4 s, while at any failure 5 s gave nothing better.

Each solve runs on one worker within CP-SAT's deterministic time, so a replay repeats it. They
run in a thread beside the search (CP-SAT releases the GIL, so they take the second core),
started and joined at fixed points of the search, so that its course never depends on the
clock: a slower machine waits longer, it does not search differently.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from itertools import pairwise
from typing import Any, Generic, TypeVar

import numpy as np

from kanoa.exact import (
    ConstraintModel,
    Solution,
    lexicographic_minimum,
    routes_plan,
    solve_relaxation,
)
from kanoa.model import Distances, Mission, Problem
from kanoa.schedule import Allocation, Orders, Semantics
from kanoa.search.encoding import DirectEncoding
from kanoa.search.local import order_priorities

ANCHOR_ORDER = ("idle", "failure", "travel")
# CP-SAT's deterministic time (one worker, so that a replay repeats the anchors): floor6's
# three solves took 0.17, 0.18 and 0.23 of it (1.7-3.1 s of the clock, busy), the hospital's
# about 0.06 each
ANCHOR_SECONDS_PER_INSTANCE = 0.25
ANCHOR_MAX_SECONDS = 8.0
# beyond this many instances CP-SAT did not better a search's least idle within seconds
# (floor24, 64 instances: not in 30 s from idle 1), and building its model costs seconds
ANCHOR_MAX_INSTANCES = 48
# below this the search's polish reached the exact front on every problem of the tests and
# sweeps (the hospital, 14 instances, for every seed), and an anchor only cost time
ANCHOR_MIN_INSTANCES = 16
# the boxes' deterministic time, shared among them, as a multiple of the anchor's; a box
# solve gets at least BOX_LEAST_SECONDS of it (below that floor6's found nothing new), so a
# front of many idle levels has its lowest gaps boxed, where the search is blindest
BOX_LEAST_SECONDS = 0.4
# CP-SAT's parameters for these solves: without probing, floor6's anchor and boxes took 9.6 s
# against 17.3 s (the same run), and found the same plans; a proof (kanoa/exact/certified.py) keeps
# it
PARAMETERS = {"cp_model_probing_level": 0}
# the routes seed's deterministic time (one worker: a replay repeats it), per instance and at
# most: floor48's (128 instances) routes were its least travel within 3 of it (8 s busy)
ROUTES_SECONDS_PER_INSTANCE = 0.025
ROUTES_MAX_SECONDS = 3.0

Plan = tuple[Allocation, Orders]
T = TypeVar("T")


def anchor_seconds(mission: Mission) -> float:
    """The anchor's deterministic time in a search, sized from the mission; 0 (none) where no
    robot can ever wait (no joint instance, no ordered task, no window: every plan has idle
    0), and outside ANCHOR_MIN_INSTANCES..ANCHOR_MAX_INSTANCES."""
    n = len(mission.instances)
    if not ANCHOR_MIN_INSTANCES <= n <= ANCHOR_MAX_INSTANCES:
        return 0.0
    waits = any(
        i.joint or i.window is not None or mission.predecessors[i.id] for i in mission.instances
    )
    return min(ANCHOR_MAX_SECONDS, ANCHOR_SECONDS_PER_INSTANCE * n) if waits else 0.0


def routes_seed(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    encoding: DirectEncoding,
) -> list[np.ndarray]:
    """The routes relaxation's plan as genes of `encoding` (none where it has no plan, where
    its orders deadlock, or where the genes cannot say them)."""
    work = min(ROUTES_MAX_SECONDS, ROUTES_SECONDS_PER_INSTANCE * len(mission.instances))
    relaxed = solve_relaxation(problem, mission, distances, encoding.rules, work_limit=work)
    plan = routes_plan(problem, mission, encoding.rules, relaxed.routes)
    if plan is None:
        return []
    allocation, orders = plan
    rank = order_priorities(problem, mission, distances, allocation, orders, semantics)
    if rank is None:
        return []
    x = encoding.encode(allocation, rank)
    return [x] if encoding.decode(x) == plan else []


def model_plans(
    model: ConstraintModel, known: Sequence[Solution], anchor: float, boxes: float
) -> list[Plan]:
    """The anchor and then the boxes (see the module's text) around the `known` plans and the
    anchor, within `anchor` and `boxes` seconds of deterministic time. The known plans' values
    are the model's (`ConstraintModel.hint_of`: idle by the earliest schedule, which is
    Storm's), so nothing here waits for a check: the call is a function of its arguments."""
    model.parameters.update(PARAMETERS)
    least_idle = min(known, key=lambda h: h.values[1], default=None)
    found, _, _, _ = lexicographic_minimum(model, ANCHOR_ORDER, work_limit=anchor, hint=least_idle)
    plans = [] if found is None else [found]
    return [(s.allocation, s.orders) for s in plans + box_solutions(model, [*known, *plans], boxes)]


def box_solutions(
    model: ConstraintModel, known: Sequence[Solution], seconds: float
) -> list[Solution]:
    """The boxes' plans around the non-dominated `known` ones, lowest gaps first, within
    `seconds` of deterministic time in all."""
    front = non_dominated(known)
    levels = sorted({h.values[1] for h in front})
    caps = [b - 1 for _, b in pairwise(levels)]
    if not caps:
        return []
    boxes = max(1, min(len(caps), int(seconds / (2 * BOX_LEAST_SECONDS))))
    each = seconds / (2 * boxes)
    pool = list(front)
    found: list[Solution] = []
    for cap in caps[:boxes]:
        # at the failure of the most reliable plan inside, then at any failure
        for bounded in (True, False):
            inside = [h for h in pool if h.values[1] <= cap]
            if bounded:
                hint = min(inside, key=lambda h: (h.values[0], h.values[2], h.values[1]))
                bounds = {"idle": cap, "failure": hint.values[0]}
            else:
                hint = min(inside, key=lambda h: (h.values[2], h.values[0], h.values[1]))
                bounds = {"idle": cap}
            s = _shorter(model, bounds, hint, each)
            if s is not None:
                found.append(s)
                pool = non_dominated([*pool, s])
    return found


def non_dominated(plans: Sequence[Solution]) -> list[Solution]:
    """The plans no other plan weakly dominates in the model's values (one of equals), by
    value: a plan can only be dominated by one before it."""
    kept: list[Solution] = []
    for h in sorted(plans, key=lambda h: h.values):
        if not any(all(a <= b for a, b in zip(o.values, h.values, strict=True)) for o in kept):
            kept.append(h)
    return kept


def _shorter(
    model: ConstraintModel, at_most: dict[str, int], hint: Solution, seconds: float
) -> Solution | None:
    """The least travel within the bounds and then the least idle at it, if better than the
    hint (shorter, or as short with less idle)."""
    s = model.solve("travel", at_most=at_most, work_limit=seconds, hint=hint, then="idle").solution
    better = s is not None and (s.values[2], s.values[1]) < (hint.values[2], hint.values[1])
    return s if better else None


class Beside(Generic[T]):
    """A call run in a thread beside the caller's work; `result()` waits for it (and raises
    what it raised), `stop()` ends the model's solve under way and any after it."""

    def __init__(
        self, model: ConstraintModel, call: Callable[..., T], *args: Any, **kwargs: Any
    ) -> None:
        self.model = model
        self.value: list[T] = []
        self.error: list[BaseException] = []

        def run() -> None:
            try:
                self.value.append(call(*args, **kwargs))
            except BaseException as e:  # whatever it is, result() raises it in the caller
                self.error.append(e)

        self.thread = threading.Thread(target=run, daemon=True, name="kanoa-anchors")
        self.thread.start()

    def result(self) -> T:
        while self.thread.is_alive():
            self.thread.join(0.05)  # short waits: Ctrl-C reaches the main thread
        if self.error:
            raise self.error[0]
        return self.value[0]

    def stop(self) -> None:
        self.model.stop()
        self.thread.join()
