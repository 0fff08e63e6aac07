"""Candidacy (kanoa/candidacy.py): robots that cannot finish an instance in time are not
offered it, and no feasible plan ever needs one of them."""

from __future__ import annotations

import dataclasses

from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from oracle import feasible_plans
from strategies import small_problems

from kanoa.allocate import allocation_rules, is_valid_allocation
from kanoa.candidacy import earliest_arrivals, reachable_rules
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.semantics import KANOA
from kanoa.world import distances, needed_pairs


def test_the_hospital_with_little_time(hospital_file) -> None:
    """With 18 time units r3 (dock3, velocity 1) reaches room3 at 15 at the earliest: it can
    still notify (1) there, not floor (5) or sanitise (4); r5 (velocity 2) reaches it at 9 and
    keeps all three. With the hospital's 100, nothing goes."""
    p = parse_file(hospital_file)
    m = expand_mission(p)
    d = distances(p, needed_pairs(p, m.sites))
    assert reachable_rules(p, m, d, KANOA) == allocation_rules(p, m)
    assert earliest_arrivals(p, d, KANOA, "r3")["room3"] == 15
    c = dataclasses.replace(p.constraints, time_available=18)
    tight = dataclasses.replace(p, constraints=c)
    rules = reachable_rules(tight, m, d, KANOA)
    eligible = dict(zip(rules.instances, rules.eligible, strict=True))
    assert "r3" in eligible["m4/0"] and "r3" not in eligible["m4/1/0"] + eligible["m4/1/1"]
    assert "r5" in eligible["m4/1/0"] and "r5" in eligible["m4/1/1"]
    assert "cannot finish m4/1/0 by the time available 18" in rules.why_not["m4/1/0", "r3"]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_problems(max_robots=3, max_mission=3, min_robots=2), st.data())
def test_no_feasible_plan_needs_a_robot_taken_out(problem, data) -> None:
    """Pruning by reachability never removes a robot that some feasible plan uses. The time
    available is drawn, mostly, between what two robots need to finish one instance going
    straight to it (less one than the slower: it, at least, is pruned while enough robots
    stay), so that most cases prune (2% did when it was drawn from 1..20)."""
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    between = set()
    for i in mission.instances:
        finish = sorted(
            KANOA.travel_time(table(r.start, i.location), r.velocity)
            + KANOA.duration(r.skills[i.type].time)
            for r in problem.robots
            if r.can_do(i.type)
        )
        n = i.robots_needed
        between |= {f - 1 for f in finish[n:] if f - 1 >= finish[n - 1]}
    assume(between)  # one robot per task, or robots as fast as each other: nothing to prune
    near = st.sampled_from(sorted(between))
    time = data.draw(st.one_of(near, near, near, st.integers(1, 20)), label="time available")
    c = dataclasses.replace(problem.constraints, time_available=time)
    problem = dataclasses.replace(problem, constraints=c)
    full = allocation_rules(problem, mission)
    narrow = reachable_rules(problem, mission, table, KANOA, full)
    event("pruned" if narrow != full else "kept")
    plans = feasible_plans(problem, 3_000)
    if plans is None:
        event("too many plans")
        return
    for a, _, _ in plans:
        assert is_valid_allocation(problem, a, narrow), (a, narrow.eligible)
