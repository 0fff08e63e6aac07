"""The routes relaxation's travel bound (kanoa/exact/route_bounds.py) on the floors of sweeps/large:
what it keeps, and its bound against the exact front (floor6) and the committed best-known
fronts, which it must never exceed. Its validity on random problems against the enumeration
is in tests/test_bounds.py."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from plan_rules import plan_violations

from kanoa.exact import (
    RouteBound,
    relaxed_parts,
    route_bound,
    routes_plan,
    solve_relaxation,
    travel_bound,
)
from kanoa.language import parse_file
from kanoa.mdp import evaluate
from kanoa.model import distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA, reachable_rules

LARGE = Path(__file__).resolve().parent.parent / "sweeps" / "large"


def _floor(name: str):
    problem = parse_file(LARGE / f"{name}.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    return problem, mission, table, reachable_rules(problem, mission, table, KANOA)


def _least_travel(name: str) -> float:
    rows = csv.DictReader(
        line for line in (LARGE / f"{name}-front.csv").open() if not line.startswith("#")
    )
    return min(float(r["travel"]) for r in rows)


def _bound(name: str) -> tuple[RouteBound, float]:
    problem, mission, table, rules = _floor(name)
    spanning = travel_bound(problem, mission, table, rules)
    assert spanning is not None  # straight lines: the triangle inequality holds
    return route_bound(problem, mission, table, rules, time_limit=120), spanning


def test_what_the_relaxation_keeps() -> None:
    """floor12: a patient's notify goes with its clean (any cleaner there may notify), and its
    floor and sanitise are one visit; the movers' joint moves share no robot with them."""
    _, mission, _, rules = _floor("floor12")
    parts = sorted(relaxed_parts(mission, rules), key=lambda p: len(p.visits))
    assert [len(p.visits) for p in parts] == [4, 8]
    movers, cleaners = parts
    assert {needed for _, needed, _ in movers.visits} == {2}
    assert {needed for _, needed, _ in cleaners.visits} == {1}
    assert len(movers.robots) == 2 and len(cleaners.robots) == 4
    assert not set(movers.robots) & set(cleaners.robots)
    assert len({loc for loc, _, _ in cleaners.visits}) == 8


def _plan_travel(name: str, relaxed) -> float:
    """The travel of the routes' plan, as Storm checks it (it must be feasible)."""
    problem, mission, table, rules = _floor(name)
    plan = routes_plan(problem, mission, rules, relaxed.routes)
    assert plan is not None
    ev = evaluate(problem, mission, table, *plan, KANOA, plan=True)
    assert ev.feasible and ev.objectives is not None and ev.plan is not None, ev.reason
    assert plan_violations(problem, ev.plan.to_json(), mission=mission, distances=table) == []
    return ev.objectives.travel


@pytest.mark.parametrize(
    ("name", "least"), [("floor6", 52.0), ("floor12", 166.0), ("floor24", 273.0)]
)
def test_the_relaxation_is_the_optimum(name: str, least: float) -> None:
    """The routes' plan is feasible and travels what the relaxation proves: the least travel
    there is, and the committed fronts' least (floor6's exact front, floor12's proven
    optimum by the constraint model, floor24's best-known)."""
    problem, mission, table, rules = _floor(name)
    relaxed = solve_relaxation(problem, mission, table, rules, time_limit=120)
    assert relaxed.optimal and relaxed.travel == pytest.approx(least)
    assert relaxed.travel == pytest.approx(_least_travel(name))
    assert _plan_travel(name, relaxed) == pytest.approx(least)
    spanning = travel_bound(problem, mission, table, rules)
    assert spanning is not None and spanning <= relaxed.travel


def test_meetings_keep_one_order() -> None:
    """Without one order where the movers meet, floor12's routes send its two movers round
    the four storage rooms in opposite orders (161, no schedule): the meetings are its part of
    the movers."""
    _, mission, _, rules = _floor("floor12")
    movers = min(relaxed_parts(mission, rules), key=lambda p: len(p.visits))
    assert len(movers.meetings) == 4 == len(movers.visits)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "least"), [("floor36", 341.0), ("floor48", 412.0)])
def test_the_big_floors(name: str, least: float) -> None:
    """floor36's least travel is 341 (225 by spanning trees, 357 in the front of 26 searches
    before), floor48's 412, its best-known front's: both proven, and reached by the routes'
    plan."""
    problem, mission, table, rules = _floor(name)
    relaxed = solve_relaxation(problem, mission, table, rules, time_limit=120)
    assert relaxed.optimal and relaxed.travel == pytest.approx(least)
    assert relaxed.travel <= _least_travel(name) + 1e-9
    assert _plan_travel(name, relaxed) == pytest.approx(least)
