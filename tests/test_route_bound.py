"""The routes relaxation's travel bound (kanoa/route_bound.py) on the floors of sweeps/large:
what it keeps, and its bound against the exact front (floor6) and the committed best-known
fronts, which it must never exceed. Its validity on random problems against the enumeration
is in tests/test_bounds.py."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from kanoa.bounds import travel_bound
from kanoa.candidacy import reachable_rules
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.route_bound import RouteBound, relaxed_parts, route_bound
from kanoa.semantics import KANOA
from kanoa.world import distances, needed_pairs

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


def test_floor6_is_tight() -> None:
    """The exact front's least travel (52) is the relaxation's."""
    routes, spanning = _bound("floor6")
    assert routes.optimal and routes.travel == pytest.approx(52.0)
    assert routes.travel == pytest.approx(_least_travel("floor6"))
    assert spanning <= routes.travel


@pytest.mark.parametrize("name", ["floor12", "floor24"])
def test_between_the_spanning_trees_and_the_best_known(name: str) -> None:
    routes, spanning = _bound(name)
    assert routes.optimal and routes.parts == 2
    assert spanning < routes.travel <= _least_travel(name) + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize(("name", "least"), [("floor36", 341.0), ("floor48", 412.0)])
def test_the_big_floors(name: str, least: float) -> None:
    """floor36's relaxation is 341 (against 225 by spanning trees); floor48's is its best-known
    front's least travel, 412: proven optimal."""
    routes, spanning = _bound(name)
    assert routes.optimal and routes.travel == pytest.approx(least)
    assert spanning < routes.travel <= _least_travel(name) + 1e-9
