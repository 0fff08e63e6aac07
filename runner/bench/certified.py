"""The bench's table of certified fronts: the exact strategy (kanoa/exact/certified.py) on the
hospital and floor6, against the exhaustive strategy's and the committed exact front, and the
search's anchor and boxes (kanoa/search/anchors.py) on floor6, with and without them in the same
run; travel's routes relaxation on the larger floors."""

from __future__ import annotations

import time

from rich.table import Table

from kanoa.exact import certified_front, exact_front, routes_plan, solve_relaxation, travel_bound
from kanoa.language import parse_file
from kanoa.mdp import evaluate
from kanoa.model import distances, expand_mission, needed_pairs
from kanoa.pareto import quality, same_point
from kanoa.schedule import KANOA, reachable_rules
from kanoa.search import Settings, search
from runner.bench.targets import PROBLEMS, Targets
from runner.files.fronts import read_front

FLOOR6 = PROBLEMS.parent / "large" / "floor6.mydsl"
FLOOR6_FRONT = PROBLEMS.parent / "large" / "floor6-front.csv"
EXACT_TARGET_SECONDS = 600.0  # issue 31: floor6's exact front proven within 10 minutes
# issue 31: the default solve finds floor6's exact front within 15 s of wall time; the search
# alone is measured here (imports and writing took 3-4 s more)
SEARCH_TARGET_SECONDS = 11.0
# travel's routes relaxation: the floors' least travel proven (and reached by its plan) within
ROUTES_TARGET_SECONDS = 30.0
ROUTE_FLOORS = ("floor12", "floor24", "floor36", "floor48")


def certified_fronts(targets: Targets) -> Table:
    t = Table(
        title="Certified fronts (--strategy exact) and the search's anchors and boxes; targets: "
        "the known fronts, floor6 proven within 600 s, found by the search (hv/ref >= 0.999) "
        f"within {SEARCH_TARGET_SECONDS:.0f} s; the least travel proven within "
        f"{ROUTES_TARGET_SECONDS:.0f} s",
        title_justify="left",
    )
    for col in ("case", "result", "time", ""):
        t.add_column(col, justify="right")
    for name, path, known in (
        ("hospital", PROBLEMS / "hospital.mydsl", None),
        ("floor6", FLOOR6, read_front(FLOOR6_FRONT)),
    ):
        problem = parse_file(path)
        mission = expand_mission(problem)
        table = distances(problem, needed_pairs(problem, mission.sites))
        start = time.perf_counter()
        # within the target's time: past it the proof is a miss, not a wait
        front = certified_front(problem, mission, table, KANOA, time_limit=EXACT_TARGET_SECONDS)
        seconds = time.perf_counter() - start
        if known is None:
            known = [p.vector for p in exact_front(problem, mission, table, KANOA).points]
        found = [p.vector for p in front.points]
        same = len(found) == len(known) and all(any(same_point(a, b) for b in known) for a in found)
        met = front.complete and same and seconds <= EXACT_TARGET_SECONDS
        t.add_row(
            f"{name} exact",
            f"{len(found)} points, complete {front.complete}, {front.solves} solves",
            f"{seconds:.1f} s",
            targets.mark(f"certified front of {name}", met),
        )
    problem = parse_file(FLOOR6)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    reference = read_front(FLOOR6_FRONT)
    for seed in (1, 2, 3):
        cells = []
        for anchors in (None, 0):
            start = time.perf_counter()
            result = search(problem, mission, table, KANOA, Settings(seed=seed, anchors=anchors))
            seconds = time.perf_counter() - start
            q = quality([c.vector for c in result.front if c.vector is not None], reference)
            cells.append((q, seconds))
        (q1, s1), (q0, s0) = cells
        t.add_row(
            f"floor6 search s{seed}",
            f"hv/ref {q1.hypervolume_ratio:.3f} ({q1.exact_points}/{len(reference)}) with "
            f"anchors, {q0.hypervolume_ratio:.3f} ({q0.exact_points}) without",
            f"{s1:.1f} s / {s0:.1f} s ({s1 / s0:.1f}x)",
            targets.mark(
                f"floor6 search s{seed}",
                q1.hypervolume_ratio >= 0.999 and s1 <= SEARCH_TARGET_SECONDS,
            ),
        )
    for name in ROUTE_FLOORS:
        t.add_row(*_routes_row(name, targets))
    return t


def _routes_row(name: str, targets: Targets) -> tuple[str, str, str, str]:
    """Travel's routes relaxation (kanoa/exact/route_bounds.py) against the spanning trees, and its
    plan checked by Storm: the least travel proven where the plan travels the bound."""
    path = PROBLEMS.parent / "large" / f"{name}.mydsl"
    problem = parse_file(path)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    rules = reachable_rules(problem, mission, table, KANOA)
    spanning = travel_bound(problem, mission, table, rules)
    start = time.perf_counter()
    relaxed = solve_relaxation(problem, mission, table, rules, time_limit=ROUTES_TARGET_SECONDS)
    seconds = time.perf_counter() - start
    plan = routes_plan(problem, mission, rules, relaxed.routes)
    travel = None
    if plan is not None:
        ev = evaluate(problem, mission, table, *plan, KANOA)
        travel = ev.objectives.travel if ev.feasible and ev.objectives is not None else None
    proven = relaxed.optimal and travel is not None and travel <= relaxed.travel + 1e-9
    best = min(p[2] for p in read_front(path.with_name(f"{name}-front.csv")))
    return (
        f"{name} routes",
        f"travel bound {relaxed.travel:g} (spanning trees {spanning:g}), plan "
        f"{'none' if travel is None else f'{travel:g}'}, best known {best:g}",
        f"{seconds:.1f} s",
        targets.mark(f"{name} least travel proven", proven and seconds <= ROUTES_TARGET_SECONDS),
    )
