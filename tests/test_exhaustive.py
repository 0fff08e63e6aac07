"""The exact front by enumeration (kanoa/exhaustive.py) against a plain brute force: every
allocation with every order set, each evaluated by Storm as a whole plan."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
from branches import reached
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from oracle import feasible_plans
from strategies import small_problems, trade_off_problems

from kanoa.allocate import all_allocations, count_allocations
from kanoa.combine import combine
from kanoa.copies import disjoint_copies
from kanoa.evaluate import Cache, Limits, evaluate
from kanoa.exhaustive import TooManyCandidates, exact_front
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.orders import Orders, check_orders, robot_sequences
from kanoa.parts import independent_parts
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
    """The same points, each within spec §9's tolerances of one of the other (rounding to a
    number of decimals would split values either side of a half)."""

    def close(v, w) -> bool:
        return abs(v[0] - w[0]) <= 1e-9 and abs(v[1] - w[1]) <= 1e-6 and abs(v[2] - w[2]) <= 1e-6

    return all(any(close(v, w) for w in front_b) for v in front_a) and all(
        any(close(v, w) for w in front_a) for v in front_b
    )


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
        reached(False, "a non-empty front")
        return
    # the brute force tries every permutation of every robot's instances: a drawn problem
    # with a robot of ten instances ran for more than five minutes in a fresh clone
    orders = sum(
        math.prod(math.factorial(len(t)) for t in a.tasks.values())
        for a in all_allocations(problem)
    )
    event(f"{'over' if orders > 100_000 else 'at most'} 100,000 order sets to brute-force")
    assume(orders <= 100_000)
    found = [p.vector for p in exact.points]
    assert _same(found, brute_force(problem, semantics)), (found, brute_force(problem, semantics))
    event(f"{len(found)} points")
    reached(bool(found), "a non-empty front")  # an empty front on both sides checks little


@pytest.mark.parametrize(
    ("robots", "mission", "front"),
    [
        # the paper's v1: two movers over rooms 1 and 6 (failure 1 - 0.9^4)
        (("r1", "r2"), ("m1", "m2"), [(0.3439, 1.0, 33.0), (0.3439, 2.0, 32.0)]),
        # v4 and v5: two and three cleaners over patient rooms 2-5 (4,096 and 531,441
        # allocations; r5 is less reliable and never pays off)
        (("r3", "r4"), ("m3", "m4", "m5", "m6"), [(1 - 0.99**12, 0.0, 24.0)]),
        (("r3", "r4", "r5"), ("m3", "m4", "m5", "m6"), [(1 - 0.99**12, 0.0, 24.0)]),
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
    with pytest.raises(
        TooManyCandidates,
        match="531,442 valid allocations over 2 independent parts, more than the limit of 10,000",
    ):
        exact_front(p, m, distances(p, needed_pairs(p, m.sites)), KANOA, max_candidates=10_000)


def test_the_hospitals_exact_front(hospital_file) -> None:
    """The full mission: the movers and the cleaners are independent parts; of the cleaners'
    531,441 allocations the bound leaves one to examine."""
    p = parse_file(hospital_file)
    m = expand_mission(p)
    exact = exact_front(p, m, distances(p, needed_pairs(p, m.sites)), KANOA)
    want = [(1 - 0.581557114, 1.0, 57.0), (1 - 0.581557114, 2.0, 56.0)]
    assert _same([pt.vector for pt in exact.points], want), [pt.vector for pt in exact.points]
    assert [len(part.instances) for part in exact.parts] == [2, 12]
    assert exact.allocations == 531_442
    assert exact.expanded < 10 and exact.order_sets < 100


def oracle_front(problem: Problem, limit: int) -> list[tuple[float, float, float]] | None:
    """The non-dominated values of every feasible plan by the test oracle (no Storm); None
    when there are more than `limit` plans."""
    plans = feasible_plans(problem, limit)
    if plans is None:
        return None
    vectors = [v for _, _, v in plans]
    return [v for v in vectors if not any(_dominates(w, v) for w in vectors)]


def _against_the_oracle(problem: Problem, plans: int):
    """The exact front, checked against the oracle's; None (an event) when either has too
    much to do."""
    want = oracle_front(problem, plans)
    if want is None:
        event("too many plans for the oracle")
        return None
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        exact = exact_front(problem, mission, table, KANOA, max_candidates=50_000)
    except TooManyCandidates:
        event("too many candidates")
        return None
    found = [p.vector for p in exact.points]
    assert _same(found, want), (found, sorted(set(want)))
    return exact


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    small_problems(max_robots=3, max_mission=4).filter(lambda p: len(p.robots) >= 2),
    st.integers(20, 80),
    st.one_of(st.none(), st.integers(0, 6)),
)
def test_the_bounds_keep_every_front_point(problem, time, max_idle) -> None:
    """Larger problems than Storm's brute force can take, against the oracle's: the bounds and
    the parts prune, and must never prune a front point."""
    c = dataclasses.replace(problem.constraints, time_available=time, max_idle=max_idle)
    problem = dataclasses.replace(problem, constraints=c)
    exact = _against_the_oracle(problem, 5_000)
    if exact is not None:
        event(f"{len(exact.points)} points, {len(exact.parts)} parts")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trade_off_problems())
def test_the_bounds_keep_every_front_point_of_trade_offs(problem) -> None:
    """Robots that all may do everything, with their own successes, speeds and starts: fronts
    of several points, where the bounds prune the most."""
    exact = _against_the_oracle(problem, 10_000)
    if exact is None:
        return
    found = exact.points
    event(f"{min(len(found), 5)}{'+' if len(found) >= 5 else ''} points")
    event(
        f"{exact.expanded} of {exact.allocations} allocations expanded"
        if exact.allocations > 50
        else "few"
    )


@settings(max_examples=60, deadline=None)
@given(small_problems(max_robots=4, max_mission=4))
def test_both_ways_of_bounding_the_allocations_agree(problem) -> None:
    """The product of the choices filtered by the global rules, and the valid allocations one
    by one: the same allocations with the same bounds."""
    from kanoa.exhaustive import _Budget, _Enumeration

    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    e = _Enumeration(problem, table, KANOA, Cache(), Limits(), "explicit", _Budget(10**6, 0))
    # one by one is Python per allocation: a drawn problem with millions of them ran for
    # more than ten minutes
    allocations = count_allocations(problem, e.rules)
    event(f"{'over' if allocations > 20_000 else 'at most'} 20,000 allocations")
    assume(allocations <= 20_000)
    fast, slow = e._bounds(), e._bounds_one_by_one()

    def rows(b):
        return sorted((int(c), round(float(f), 12), float(t)) for c, f, t in zip(*b, strict=True))

    assert rows(fast) == rows(slow)
    assert {e._decode(int(c)) for c in slow[0]} <= set(all_allocations(problem))


def test_independent_parts_of_copies(hospital_file) -> None:
    """Far-apart copies are parts of their own; their front is the combination of one
    hospital's (failures combine as 1 - prod(1 - f), idle and travel add). Without r5, which
    never pays off, a copy has the hospital's front from 4,097 allocations."""
    p = parse_file(hospital_file)
    p = disjoint_copies(dataclasses.replace(p, robots=p.robots[:4]), 3)
    m = expand_mission(p)
    assert len(independent_parts(p, m)) == 6
    exact = exact_front(p, m, distances(p, needed_pairs(p, m.sites)), KANOA)
    want = [(1 - 0.581557114**3, 3.0 + j, 171.0 - j) for j in range(4)]
    assert _same([pt.vector for pt in exact.points], want), [pt.vector for pt in exact.points]
    assert exact.allocations == 3 * (4096 + 1)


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


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trade_off_problems(max_robots=2, max_mission=3), st.integers(2, 4))
def test_copies_front_is_the_combination_of_one_copys(problem, n) -> None:
    """Disjoint copies of a random problem: their exact front is the exact combination of the
    problem's own front taken n times (successes multiply, idle and travel add)."""
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        one = exact_front(problem, mission, table, KANOA, max_candidates=20_000)
        copies = disjoint_copies(problem, n)
        m = expand_mission(copies)
        many = exact_front(
            copies,
            m,
            distances(copies, needed_pairs(copies, m.sites)),
            KANOA,
            max_candidates=80_000,
        )
    except TooManyCandidates:
        event("too many candidates")
        return
    single = [(1 - v[0], v[1], v[2], ()) for v in (p.vector for p in one.points)]
    want = [(1 - s, i, t) for s, i, t, _ in combine([single] * n)]
    assert _same([p.vector for p in many.points], want), ([p.vector for p in many.points], want)
    event(f"{len(one.points)} points each, {len(want)} combined")
