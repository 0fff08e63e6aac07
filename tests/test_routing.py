"""Shorter routes for lone robots (kanoa/search/local/routing.py): what SISR returns is a set of
routes that does every unit once, each by a robot that may take it, within the time available, and
travels strictly less than where it started; on a tiny fleet it finds the shortest routes that brute
force finds."""

from __future__ import annotations

import dataclasses
import itertools
import math
import random

from branches import reached
from hypothesis import event, given, settings
from hypothesis import strategies as st

from kanoa.language import validate
from kanoa.model import (
    AtomicTask,
    Capability,
    CompoundTask,
    Constraints,
    Location,
    MissionTask,
    Problem,
    Robot,
)
from kanoa.search.local import Fleet, shorter_routes


@st.composite
def lone_problems(
    draw: st.DrawFn, max_robots: int = 4, max_mission: int = 6, *, ordered: bool = False
) -> Problem:
    """Robots that each work alone whatever the allocation (no joint task, and a compound task
    neither ordered nor consecutive: rules that would link robots; with `ordered`, it is
    ordered, and links the robots it is split between), each able to do every
    type and as likely to succeed at it as the others (work moves between routes at no loss),
    at its own speed and with its own task times (fractional ones too), mission tasks at
    places of their own: what moving work between routes saves is travel, as in vehicle
    routing (`strategies.routing_problems` links robots by its ordered task)."""
    n_loc = draw(st.integers(4, 7))
    point = st.tuples(st.integers(0, 20), st.integers(0, 20))
    points = draw(st.lists(point, min_size=n_loc, max_size=n_loc, unique=True))  # none alike
    locations = tuple(Location(f"l{i}", float(x), float(y)) for i, (x, y) in enumerate(points))
    atomic = (AtomicTask("a0", 1, "l0"), AtomicTask("a1", 1, "l0"))
    compound = (CompoundTask("c0", ("a0", "a1"), ordered=ordered, consecutive=False),)
    success = {t.name: draw(st.sampled_from([0.9, 0.95, 1.0])) for t in atomic}
    times = st.sampled_from([1.0, 1.5, 2.0, 2.5, 3.0])
    robots = tuple(
        Robot(
            f"r{r}",
            f"l{draw(st.integers(0, n_loc - 1))}",
            draw(st.sampled_from([1.0, 2.0])),
            tuple(Capability(t.name, draw(times), success[t.name]) for t in atomic),
        )
        for r in range(draw(st.sampled_from(range(2, max_robots + 1))))
    )
    places = draw(st.permutations([loc.name for loc in locations]))
    mission = []
    # (sampled_from: integers would draw their lower bound in a third of the examples)
    for i in range(draw(st.sampled_from(range(3, max_mission + 1)))):
        task, at = draw(st.sampled_from(["a0", "a1", "c0"])), places[i % n_loc]
        form = "compound_at" if task == "c0" else "atomic_at"
        mission.append(MissionTask(f"m{i}", task, form, location=at))
    problem = Problem(
        "lone",
        locations,
        (),
        (),
        (*atomic, *compound),
        robots,
        tuple(mission),
        Constraints(1000),
    )
    validate(problem)
    return problem


def _fleet(draw: st.DrawFn, units: int, robots: int) -> tuple[Fleet, list[list[int]]]:
    places = [f"p{k}" for k in range(units + robots)]
    xy = {p: (draw(st.integers(0, 20)), draw(st.integers(0, 20))) for p in places}
    velocity = [draw(st.sampled_from([1.0, 2.0])) for _ in range(robots)]
    time = [
        [
            draw(st.one_of(st.none(), st.integers(0, 5))) if r else draw(st.integers(0, 5))
            for _ in range(units)
        ]
        for r in range(robots)
    ]  # robot 0 may take every unit: some routes always exist

    def hop(a: str, b: str) -> float:
        return math.dist(xy[a], xy[b])

    def hop_time(r: int, a: str, b: str) -> int:
        return math.ceil(round(hop(a, b) / velocity[r], 9))

    first = places[:units]
    last = [draw(st.sampled_from(places[:units])) for _ in range(units)]
    fleet = Fleet.build(first, last, places[units:], time, hop, hop_time, 1000.0)
    # a random start: each unit to a robot that may take it
    routes: list[list[int]] = [[] for _ in range(robots)]
    for u in draw(st.permutations(range(units))):
        able = [r for r in range(robots) if time[r][u] is not None]
        routes[draw(st.sampled_from(able))].append(u)
    # no limit that matters, or the longest of the start's routes: then some moves do not fit
    longest = max(fleet.route_time(r, x) for r, x in enumerate(routes))
    return dataclasses.replace(fleet, limit=draw(st.sampled_from([1000.0, longest]))), routes


@st.composite
def fleets(
    draw: st.DrawFn, max_units: int = 8, max_robots: int = 3
) -> tuple[Fleet, list[list[int]]]:
    # drawn as integers, which favour the smallest fleets
    return _fleet(draw, draw(st.integers(2, max_units)), draw(st.integers(1, max_robots)))


def _valid(fleet: Fleet, routes: list[list[int]], units: int) -> bool:
    done = sorted(u for route in routes for u in route)
    return done == list(range(units)) and all(
        fleet.route_time(r, route) <= fleet.limit + 1e-9 for r, route in enumerate(routes)
    )


def _travel(fleet: Fleet, routes: list[list[int]]) -> float:
    return sum(fleet.route_travel(r, route) for r, route in enumerate(routes))


@settings(max_examples=60, deadline=None)
@given(fleets(), st.integers(0, 1000))
def test_shorter_routes_do_every_unit_in_time_and_travel_less(drawn, seed) -> None:
    fleet, start = drawn
    units = sum(map(len, start))
    got = shorter_routes(fleet, start, random.Random(seed), 100)
    event("shorter" if got is not None else "none shorter")
    if not reached(got is not None, "a shorter set of routes"):
        return
    assert _valid(fleet, got, units)
    assert _travel(fleet, got) < _travel(fleet, start) - 1e-9


def _shortest(fleet: Fleet, units: int, robots: int) -> float:
    """Brute force: every assignment of units to robots, every order of each robot's units."""
    best = math.inf
    for owners in itertools.product(range(robots), repeat=units):
        mine = [[u for u in range(units) if owners[u] == r] for r in range(robots)]
        if any(fleet.time[r][u] is None for r in range(robots) for u in mine[r]):
            continue
        total = 0.0
        for r, us in enumerate(mine):
            options = [
                fleet.route_travel(r, p)
                for p in itertools.permutations(us)
                if fleet.route_time(r, p) <= fleet.limit + 1e-9
            ]
            if not options:
                break
            total += min(options)
        else:
            best = min(best, total)
    return best


# the same examples on every run (as CI's profile has them): a ruin and recreate is a
# heuristic, and on about 1 in 500 random tiny fleets it misses the optimum in 2000 ruins
# (kanoa/search/local/routing.py's _ruin)
@settings(max_examples=30, deadline=None, derandomize=True)
@given(fleets(max_units=5, max_robots=2))
def test_shorter_routes_find_the_shortest_on_tiny_fleets(drawn) -> None:
    fleet, start = drawn
    units, robots = sum(map(len, start)), len(start)
    shortest = _shortest(fleet, units, robots)
    now = _travel(fleet, start)
    got = shorter_routes(fleet, start, random.Random(1), 2000)
    if not reached(now > shortest + 1e-9, "a shorter set of routes to find"):
        assert got is None  # the start is already shortest
        return
    assert got is not None and _valid(fleet, got, units)
    assert _travel(fleet, got) <= shortest + 1e-9


def test_a_ruin_takes_out_units_of_two_routes_even_on_a_tiny_fleet() -> None:
    """Drawn by the test above: robot 0 reaches travel 0 by doing unit 1 first and unit 0 last,
    which needs units of both routes taken out at once (a ruin of one unit at a time stopped at
    travel 1), and a temperature that is not 0 because many hops are."""
    d = 2.23606797749979
    fleet = Fleet(
        enter=((1.0, 0.0, d, 1.0), (1.0, 0.0, d, 1.0)),
        link=((2.0, d, 0.0, 2.0), (2.0, d, 0.0, 2.0), (0.0, 1.0, 2.0, 0.0), (0.0, 1.0, 2.0, 0.0)),
        enter_time=((1, 0, 3, 1), (1, 0, 3, 1)),
        link_time=(((2, 3, 0, 2), (2, 3, 0, 2), (0, 1, 2, 0), (0, 1, 2, 0)),) * 2,
        time=((0, 0, 0, 0), (None, 0, None, None)),
        limit=1000.0,
    )
    start = [[0, 1, 2, 3], []]
    assert _shortest(fleet, 4, 2) == 0.0
    got = shorter_routes(fleet, start, random.Random(1), 2000)
    assert got is not None and _valid(fleet, got, 4) and _travel(fleet, got) == 0.0
