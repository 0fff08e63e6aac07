"""The Pareto local search that polishes a front (kanoa/search/local/pareto_local.py): what it
returns keeps every rule, its objectives are Storm's, it is non-dominated, it is never worse than
where it started, and no plan of it beats the exact front of the exhaustive strategy."""

from __future__ import annotations

import random

from branches import reached
from hypothesis import assume, event, given
from hypothesis import strategies as st
from random_plans import SLOW, random_plan, storm_agrees
from test_orders import larger_problems
from test_routing import lone_problems

from kanoa.exact import TooManyCandidates, exact_front
from kanoa.language import parse
from kanoa.mdp import evaluate
from kanoa.model import Problem, distances, expand_mission, needed_pairs
from kanoa.pareto import rounded
from kanoa.schedule import KANOA, Allocation, Orders, allocation_rules
from kanoa.search.local import FrontImprover, pareto_local_search


def _fractional(windows: bool) -> st.SearchStrategy[Problem]:
    return larger_problems(
        1, fractional=True, windows=windows, max_robots=4, max_mission=4, min_robots=2
    )


def _capable(alone: bool) -> st.SearchStrategy[Problem]:
    return larger_problems(
        3,
        capable=True,
        alone=alone,
        fractional=True,
        max_robots=4,
        max_mission=4,
        min_robots=3,
    )


@SLOW
@given(
    # fractional task times too (durations rounded up), and time windows half the time (with
    # them, a third of the random plans start over their limits); missions as `small_problems`
    # draws them
    st.one_of(*(_fractional(windows) for windows in (True, False))),
    st.integers(0, 1000),
    st.sampled_from([40, 1000]),
    st.booleans(),
)
def test_the_local_front_keeps_the_rules_and_never_beats_the_exact_front(
    problem, seed, time, recreate
) -> None:
    """From a random plan (with ruin and recreate, or without): plans no worse than it, none
    dominating another, each keeping the rules with Storm's objectives, and none beating the
    exact front of the exhaustive strategy where it is small enough to know."""
    problem, mission, table, allocation, orders = random_plan(problem, seed, time)
    rules = allocation_rules(problem, mission)
    improver = FrontImprover(problem, mission, table, KANOA)
    start = improver.objectives(allocation, orders)
    rng = random.Random(seed) if recreate else None
    found = pareto_local_search(improver, [(allocation, orders)], rules, budget=400, rng=rng)
    if start is None:  # over its limits: nothing to start from
        assert found.plans == ()
        reached(False, "an exact front to compare")
        return
    event(f"{min(len(found.plans), 4)}{'+' if len(found.plans) >= 4 else ''} plans")
    vectors = [v for _, _, v in found.plans]
    assert any(all(a <= b + 1e-9 for a, b in zip(v, start, strict=True)) for v in vectors)
    assert len(set(vectors)) == len(vectors)
    for v in vectors:  # none dominates another
        assert not any(w != v and all(a <= b for a, b in zip(w, v, strict=True)) for w in vectors)
    for moved, new_orders, v in found.plans:
        storm_agrees(problem, mission, table, rules, moved, new_orders, v)
    try:
        exact = exact_front(problem, mission, table, KANOA, max_candidates=3_000)
    except TooManyCandidates:
        event("no exact front (too many candidates)")
        reached(False, "an exact front to compare")
        return
    reached(True, "an exact front to compare")
    best = [p.vector for p in exact.points]
    for v in vectors:  # every plan found is weakly dominated by an exact point
        assert any(all(a <= b + 1e-9 for a, b in zip(e, v, strict=True)) for e in best)


@SLOW
@given(
    # missions of three tasks at least, robots that may do more tasks (as likely to succeed at
    # them), fractional task times, and no joint task half the time (joint work does not
    # move): with one task, few robots able to take it, a third of the plans had no neighbour
    st.one_of(*(_capable(alone) for alone in (False, True))),
    st.integers(0, 1000),
    st.sampled_from([60, 1000]),
    st.booleans(),
)
def test_neighbours_keep_the_rules_and_their_objectives_are_storms(
    problem: Problem, seed: int, time: int, every: bool
) -> None:
    """Plans one move away (Pareto local search): each keeps the allocation and order rules,
    and the objectives the earliest schedule gives it are those Storm finds (exact under
    `kanoa`), feasible as it says; drawn at random, or every one (with 2-opt* and the
    exchanges of whole routes)."""
    problem, mission, table, allocation, orders = random_plan(problem, seed, time)
    rules = allocation_rules(problem, mission)
    improver = FrontImprover(problem, mission, table, KANOA)
    rng = None if every else random.Random(seed)
    found = improver.neighbours(allocation, orders, rules, rng, tries=8)
    if every:
        swaps = improver.route_swaps(allocation, orders, rules)
        event(f"route swaps: {min(len(swaps), 2)}{'+' if len(swaps) >= 2 else ''}")
        partners = improver.partner_swaps(allocation, orders, rules)
        event(f"partner swaps: {min(len(partners), 2)}{'+' if len(partners) >= 2 else ''}")
        found += swaps + partners
    event(f"neighbours: {min(len(found), 3)}{'+' if len(found) >= 3 else ''}")
    if reached(bool(found), "some neighbours"):  # only from a plan that fits its limits
        assert evaluate(problem, mission, table, allocation, orders, KANOA).feasible
    for moved, new_orders, vector in found:
        assert (moved, new_orders) != (allocation, orders)
        storm_agrees(problem, mission, table, rules, moved, new_orders, vector)


@SLOW
@given(
    # (one_of weighs strategies made apart: the same one repeated counts once)
    st.one_of(
        larger_problems(
            4, spread=True, capable=True, alone=True, max_robots=4, max_mission=5, min_robots=2
        ),
        *(lone_problems() for _ in range(4)),
    ),
    st.integers(0, 1000),
    st.sampled_from([40, 1000]),
)
def test_rerouted_plans_travel_less_and_keep_everything_else(problem, seed, time) -> None:
    """The lone robots' routes rerouted (kanoa/search/local/routing.py): the plan keeps the rules,
    Storm finds it feasible with the objectives the earliest schedule gives, the same failure
    probability and idle, and strictly less travel. Mostly robots that work alone whatever
    the allocation (`lone_problems`), else missions of four tasks at places of their own and
    no joint task: with `small_problems` most robots were linked to others, or had one unit,
    and one plan in twelve got shorter routes."""
    problem, mission, table, allocation, orders = random_plan(problem, seed, time)
    rules = allocation_rules(problem, mission)
    improver = FrontImprover(problem, mission, table, KANOA)
    start = improver.objectives(allocation, orders)
    assume(start is not None)
    got = improver.rerouted(allocation, orders, rules, random.Random(seed), iterations=200)
    event("shorter" if got is not None else "none shorter")
    if not reached(got is not None, "a shorter plan"):
        return
    vector = improver.objectives(*got)
    assert vector is not None
    storm_agrees(problem, mission, table, rules, *got, vector)
    assert abs(vector[0] - start[0]) < 1e-9 and abs(vector[1] - start[1]) < 1e-9
    assert vector[2] < start[2] - 1e-9


def test_rerouting_finds_the_shortest_routes_of_two_robots_on_a_line() -> None:
    """Two robots at either end of a corridor of rooms, each sent to the rooms at the other
    end: rerouting gives each the rooms on its side, in order (travel 2 x 4 = 8, from 2 x 12
    = 24)."""
    rooms = "\n".join(f"    room{k} : (x {k}.0 y 0.0)" for k in range(1, 10))
    wipes = "\n".join(f"    w{k} : atomic task wipe at room{k}" for k in (1, 2, 3, 4, 6, 7, 8, 9))
    text = f"""ProblemSpecification {{
WorldModel:
{rooms}
    west : (x 0.0 y 0.0)
    east : (x 10.0 y 0.0)
TasksModel:
    wipe : 1 robots needed
RobotsModel:
  robots:
    a: at initial location west has velocity 1.0
        can do (wipe - time required: 1.0, success probability: 0.9)
    b: at initial location east has velocity 1.0
        can do (wipe - time required: 1.0, success probability: 0.9)
Mission:
{wipes}
    time available: 100
}}"""
    problem = parse(text, "line.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    rules = allocation_rules(problem, mission)
    far = {"a": ("w9", "w8", "w7", "w6"), "b": ("w1", "w2", "w3", "w4")}
    allocation = Allocation(
        tuple((i.id, (next(r for r, s in far.items() if i.id in s),)) for i in mission.instances)
    )
    orders = Orders.of_mapping(far)
    improver = FrontImprover(problem, mission, table, KANOA)
    assert rounded(improver.objectives(allocation, orders)) == rounded((1 - 0.9**8, 0.0, 24.0))
    got = improver.rerouted(allocation, orders, rules, random.Random(1), iterations=200)
    assert got is not None
    assert got[1].of == {"a": ("w1", "w2", "w3", "w4"), "b": ("w9", "w8", "w7", "w6")}
    assert rounded(improver.objectives(*got)) == rounded((1 - 0.9**8, 0.0, 8.0))


def test_a_route_exchange_that_changes_nothing_opens_the_way_to_a_better_plan() -> None:
    """Cleaner a notifies well and wipes badly, b the other way round; each can reach one
    room in the time available, and notifier m waits at room x. From a doing x and b doing y,
    every single move is worse or breaks the time available, and exchanging a's and b's
    routes changes no objective; after it, m can take the notification b would have done
    badly. The Pareto local search takes that tie and ends at the exact front (the exhaustive
    strategy's), where without it it stays where it started."""
    text = """ProblemSpecification {
WorldModel:
    roomx : (x 0.0 y 0.0)
    roomy : (x 100.0 y 0.0)
    dock : (x 50.0 y 0.0)
TasksModel:
    notify : 1 robots needed
    wipe : 1 robots needed
    patient : subtasks [notify, wipe] ordered: true consecutive: false
RobotsModel:
  robots:
    m: at initial location roomx has velocity 1.0
        can do (notify - time required: 1.0, success probability: 0.98)
    a: at initial location dock has velocity 1.0
        can do (notify - time required: 1.0, success probability: 0.99,
                wipe - time required: 1.0, success probability: 0.95)
    b: at initial location dock has velocity 1.0
        can do (notify - time required: 1.0, success probability: 0.95,
                wipe - time required: 1.0, success probability: 0.99)
Mission:
    x: compound task patient at roomx
    y: compound task patient at roomy
    time available: 60
}"""
    problem = parse(text, "exchange.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    rules = allocation_rules(problem, mission)
    mine = {"a": ("x/0", "x/1"), "b": ("y/0", "y/1")}
    allocation = Allocation(
        tuple((i.id, (next(r for r, s in mine.items() if i.id in s),)) for i in mission.instances)
    )
    orders = Orders.of_mapping(mine)
    improver = FrontImprover(problem, mission, table, KANOA)
    start = (1 - 0.99 * 0.95 * 0.95 * 0.99, 0.0, 100.0)
    assert rounded(improver.objectives(allocation, orders)) == rounded(start)
    swaps = improver.route_swaps(allocation, orders, rules)
    assert [(o.of, rounded(v)) for _, o, v in swaps] == [
        ({"a": ("y/0", "y/1"), "b": ("x/0", "x/1")}, rounded(start))
    ]
    found = pareto_local_search(improver, [(allocation, orders)], rules, budget=1_000)
    best = (1 - 0.98 * 0.99 * 0.99 * 0.95, 0.0, 100.0)
    assert [(o.of, v) for _, o, v in found.plans] == [
        ({"m": ("x/0",), "b": ("x/1",), "a": ("y/0", "y/1")}, rounded(best))
    ]
    exact = exact_front(problem, mission, table, KANOA)
    assert [rounded(p.vector) for p in exact.points] == [rounded(best)]


def test_an_idle_robot_stands_in_for_a_partner_from_nearer_by() -> None:
    """Two joint jobs need two robots each, one at dock a, one at dock b; r0 and r2 start at
    a, r1 at b. From r1 and r2 doing both jobs (b first), r0 standing in for r1 (a partner
    swap, the only move that hands joint work to another robot) trades r2's wait for r1 at b
    against travel; from there the Pareto local search reaches a point of the exact front
    that no other move leads to."""
    text = """ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
    b : (x 0.0 y 1.0)
TasksModel:
    lift : 2 robots needed
RobotsModel:
  robots:
    r0: at initial location a has velocity 1.0
        can do (lift - time required: 1.0, success probability: 0.9)
    r1: at initial location b has velocity 1.0
        can do (lift - time required: 1.0, success probability: 0.9)
    r2: at initial location a has velocity 1.0
        can do (lift - time required: 1.0, success probability: 0.9)
Mission:
    ja: atomic task lift at a
    jb: atomic task lift at b
    time available: 20
}"""
    problem = parse(text, "partners.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    rules = allocation_rules(problem, mission)
    allocation = Allocation((("ja", ("r1", "r2")), ("jb", ("r1", "r2"))))
    orders = Orders.of_mapping({"r1": ("jb", "ja"), "r2": ("jb", "ja")})
    improver = FrontImprover(problem, mission, table, KANOA)
    swaps = improver.partner_swaps(allocation, orders, rules)
    assert [(a.of, o.of) for a, o, _ in swaps] == [
        ({"ja": ("r0", "r2"), "jb": ("r0", "r2")}, {"r0": ("jb", "ja"), "r2": ("jb", "ja")})
    ]
    (vector,) = [v for _, _, v in swaps]
    # r0 and r2 go to b and back together: no waiting, travel 4 (r1 waited 1 for r2, 3)
    assert rounded(vector)[1:] == (0.0, 4.0)
    assert rounded(improver.objectives(allocation, orders))[1:] == (1.0, 3.0)
    for moved, new_orders, v in swaps:
        storm_agrees(problem, mission, table, rules, moved, new_orders, v)
    found = pareto_local_search(improver, [(allocation, orders)], rules, budget=1_000)
    exact = [rounded(p.vector) for p in exact_front(problem, mission, table, KANOA).points]
    # r0 and r2 do a's job first and then b's, together: idle 0, travel 2, a point of the
    # exact front (without the move the search stays at its start, (1, 3))
    assert [v[1:] for _, _, v in found.plans] == [(0.0, 2.0)]
    assert all(v in exact for _, _, v in found.plans)
