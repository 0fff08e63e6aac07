"""The exact front by enumeration (kanoa/exhaustive.py) against a plain brute force: every
allocation with every order set, each evaluated by Storm as a whole plan."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from strategies import small_problems

from kanoa.allocate import all_allocations
from kanoa.evaluate import Cache, evaluate
from kanoa.exhaustive import TooManyCandidates, exact_front
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.orders import Orders, check_orders, robot_sequences
from kanoa.problem import Problem
from kanoa.semantics import KANOA, KANOA_2022
from kanoa.world import distances, needed_pairs


def brute_force(problem: Problem, semantics) -> list[tuple[float, float, float]]:
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    cache = Cache()
    vectors = []
    for a in all_allocations(problem):
        robots = list(a.tasks)
        for perms in itertools.product(*(itertools.permutations(a.tasks[r]) for r in robots)):
            orders = Orders(tuple(zip(robots, perms, strict=True)))
            if not check_orders(mission, a, orders, consecutive=semantics.consecutive):
                continue
            ev = evaluate(problem, mission, table, a, orders, semantics, cache=cache)
            if ev.feasible and ev.objectives is not None:
                o = ev.objectives
                vectors.append((o.failure_probability, o.idle, o.travel))
    return [v for v in vectors if not any(_dominates(w, v) for w in vectors)]


def _dominates(a, b) -> bool:
    le = all(x <= y + 1e-9 for x, y in zip(a, b, strict=True))
    return le and any(x < y - 1e-9 for x, y in zip(a, b, strict=True))


def _same(front_a, front_b) -> bool:
    def key(v):
        return (round(v[0], 8), round(v[1], 6), round(v[2], 6))

    return {key(v) for v in front_a} == {key(v) for v in front_b}


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    small_problems(max_robots=3, max_mission=2, areas=False),
    st.integers(8, 40),
    st.one_of(st.none(), st.integers(0, 4)),
    st.sampled_from([KANOA, KANOA_2022]),
)
def test_enumeration_equals_a_brute_force(problem, time, max_idle, semantics) -> None:
    c = dataclasses.replace(problem.constraints, time_available=time, max_idle=max_idle)
    problem = dataclasses.replace(problem, constraints=c)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        exact = exact_front(problem, mission, table, semantics, max_candidates=5_000)
    except TooManyCandidates:
        event("too many candidates")
        return
    found = [p.vector for p in exact.points]
    assert _same(found, brute_force(problem, semantics)), (found, brute_force(problem, semantics))
    event(f"{len(found)} points")


@pytest.mark.parametrize(
    ("robots", "mission", "front"),
    [
        # the paper's v1: two movers over rooms 1 and 6 (failure 1 - 0.9^4)
        (("r1", "r2"), ("m1", "m2"), [(0.3439, 1.0, 33.0), (0.3439, 2.0, 32.0)]),
    ],
)
def test_a_paper_variants_exact_front(hospital_file, robots, mission, front) -> None:
    p = parse_file(hospital_file)
    p = dataclasses.replace(
        p,
        robots=tuple(r for r in p.robots if r.name in robots),
        mission=tuple(m for m in p.mission if m.name in mission),
    )
    m = expand_mission(p)
    exact = exact_front(p, m, distances(p, needed_pairs(p, m.sites)), KANOA)
    assert _same([pt.vector for pt in exact.points], front), [pt.vector for pt in exact.points]
    assert all(pt.evaluation.feasible for pt in exact.points)


def test_the_hospital_is_refused_quickly_with_the_count(hospital_file) -> None:
    p = parse_file(hospital_file)
    m = expand_mission(p)
    with pytest.raises(TooManyCandidates, match="531,441 valid allocations, more than the limit"):
        exact_front(p, m, distances(p, needed_pairs(p, m.sites)), KANOA, max_candidates=10_000)


@settings(max_examples=80, deadline=None)
@given(small_problems(global_rules=False), st.integers(0, 1000), st.booleans())
def test_a_robots_sequences_are_its_valid_permutations(problem, seed, consecutive) -> None:
    """Every permutation of the robot's own instances that breaks no ordered or consecutive
    rule among them, each once."""
    from kanoa.allocate import allocations

    mission = expand_mission(problem)
    a = allocations(problem, 1, seed=seed)[0]
    for r, mine in a.tasks.items():
        if len(mine) > 6:
            continue
        got = robot_sequences(mission, a, r, consecutive=consecutive)
        assert len(got) == len(set(got))
        part = type(a)(tuple((i, (r,)) for i in mine))
        want = {
            p
            for p in itertools.permutations(mine)
            if check_orders(mission, part, Orders(((r, p),)), consecutive=consecutive)
        }
        assert set(got) == want
        assert math.factorial(len(mine)) >= len(got)
