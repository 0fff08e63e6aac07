"""Meetings aligned (kanoa/search/local/meetings.py): robots of a joint task that wait for a partner
take work on their way there. Each plan it proposes keeps the rules and has Storm's objectives; on
a mission built for it, it finds the plan without idle that the exact front holds, and the
Pareto local search reaches it."""

from __future__ import annotations

from branches import reached
from hypothesis import event, given, settings
from hypothesis import strategies as st
from random_plans import random_plan, storm_agrees

from kanoa.exact import exact_front
from kanoa.language import parse
from kanoa.model import Problem, distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA, Allocation, Orders, allocation_rules
from kanoa.search.local import FrontImprover, pareto_local_search

# r0 is 2 from the lift, r1 is 6 from it: r0 waits 4 for r1 unless it notes at c on its way
# (2 there, 1 to note, 3 on to the lift: ceil(sqrt 8)); r2 starts at c.
MEETING = """ProblemSpecification {
WorldModel:
    m : (x 0.0 y 0.0)
    a : (x 2.0 y 0.0)
    b : (x -6.0 y 0.0)
    c : (x 2.0 y 2.0)
TasksModel:
    lift : 2 robots needed
    note : 1 robots needed
RobotsModel:
  robots:
    r0: at initial location a has velocity 1.0
        can do (lift - time required: 1.0, success probability: 0.9,
                note - time required: 1.0, success probability: 0.9)
    r1: at initial location b has velocity 1.0
        can do (lift - time required: 1.0, success probability: 0.9)
    r2: at initial location c has velocity 1.0
        can do (note - time required: 1.0, success probability: 0.9)
Mission:
    t1: atomic task lift at m
    t2: atomic task note at c
}
"""


def test_the_early_partner_notes_on_its_way_and_waits_no_more() -> None:
    problem = parse(MEETING)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    rules = allocation_rules(problem, mission)
    allocation = Allocation((("t1", ("r0", "r1")), ("t2", ("r2",))))
    orders = Orders((("r0", ("t1",)), ("r1", ("t1",)), ("r2", ("t2",))))
    improver = FrontImprover(problem, mission, table, KANOA)
    assert improver.objectives(allocation, orders)[1] == 4  # r0 waits for r1
    aligned = improver.aligned_meetings(allocation, orders, rules)
    assert aligned, "no plan aligns the meeting"
    for moved, new_orders, vector in aligned:
        storm_agrees(problem, mission, table, rules, moved, new_orders, vector)
    best = min(aligned, key=lambda p: p[2][1])
    assert best[2][1] == 0
    assert best[1].of["r0"] == ("t2", "t1")
    # the exact front has the point, and the Pareto local search reaches it from the start
    exact = {p.vector for p in exact_front(problem, mission, table, KANOA).points}
    assert any(abs(v[1]) < 1e-9 and abs(v[2] - best[2][2]) < 1e-9 for v in exact)
    found = pareto_local_search(improver, [(allocation, orders)], rules, budget=200)
    assert any(v[1] == 0 for _, _, v in found.plans)


@st.composite
def meeting_problems(draw: st.DrawFn) -> Problem:
    """Joint lifts and single notes on a small grid; three or four robots, each able to lift,
    most able to note, each starting at a place of its own: partners seldom arrive
    together."""
    n_robots = draw(st.integers(3, 4))
    n_places = draw(st.integers(n_robots, 5))
    points = draw(
        st.lists(
            st.tuples(st.integers(0, 6), st.integers(0, 6)),
            min_size=n_places,
            max_size=n_places,
            unique=True,
        )
    )
    places = [f"p{k}" for k in range(n_places)]
    world = "\n".join(
        f"    {p} : (x {x}.0 y {y}.0)" for p, (x, y) in zip(places, points, strict=True)
    )
    robots = []
    starts = draw(st.permutations(places))  # each robot at a place of its own
    for k in range(n_robots):
        start = starts[k]
        lift = draw(st.sampled_from([1.0, 2.0, 3.0]))
        can = [f"lift - time required: {lift}, success probability: 0.9"]
        if k < 2 or draw(st.integers(0, 3)):
            note = draw(st.sampled_from([1.0, 2.0]))
            p = draw(st.sampled_from([0.8, 0.9, 0.95]))
            can.append(f"note - time required: {note}, success probability: {p}")
        robots.append(
            f"    r{k}: at initial location {start} has velocity 1.0\n"
            f"        can do ({', '.join(can)})"
        )
    lifts = draw(st.integers(1, 2))
    notes = draw(st.integers(3, 4))
    mission = [
        f"    l{k}: atomic task lift at {draw(st.sampled_from(places))}" for k in range(lifts)
    ]
    mission += [
        f"    n{k}: atomic task note at {draw(st.sampled_from(places))}" for k in range(notes)
    ]
    text = (
        "ProblemSpecification {\nWorldModel:\n"
        + world
        + "\nTasksModel:\n    lift : 2 robots needed\n    note : 1 robots needed\n"
        + "RobotsModel:\n  robots:\n"
        + "\n".join(robots)
        + "\nMission:\n"
        + "\n".join(mission)
        + "\n}\n"
    )
    return parse(text)


@settings(max_examples=60, deadline=None)
@given(meeting_problems(), st.integers(0, 1000))
def test_aligned_plans_keep_the_rules_and_their_objectives_are_storms(problem, seed) -> None:
    """From a random plan: every plan with a meeting aligned keeps the allocation and order
    rules, and Storm finds it feasible with the objectives the earliest schedule gives it."""
    problem, mission, table, allocation, orders = random_plan(problem, seed, 1000)
    rules = allocation_rules(problem, mission)
    improver = FrontImprover(problem, mission, table, KANOA)
    aligned = improver.aligned_meetings(allocation, orders, rules)
    event(f"aligned plans: {min(len(aligned), 3)}{'+' if len(aligned) >= 3 else ''}")
    if not reached(bool(aligned), "some aligned plans"):
        return
    start = improver.objectives(allocation, orders)
    assert start is not None
    for moved, new_orders, vector in aligned:
        assert (moved, new_orders) != (allocation, orders)
        storm_agrees(problem, mission, table, rules, moved, new_orders, vector)
    event("less idle" if min(v[1] for _, _, v in aligned) < start[1] else "no less idle")
