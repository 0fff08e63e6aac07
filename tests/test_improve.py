"""kanoa/improve.py: the search's local step over robot orders, with the allocation fixed.

Oracles: real Storm evaluations (kanoa.evaluate) of the orders before and after, and every
valid order of a lone robot listed by kanoa.orders.robot_sequences."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from strategies import routing_problems, small_problems

from kanoa.allocate import (
    Allocation,
    Rules,
    allocation_rules,
    allocations,
    is_valid_allocation,
)
from kanoa.cluster import cluster_robots
from kanoa.evaluate import evaluate
from kanoa.improve import OrderImprover, order_priorities, score
from kanoa.instances import Mission, expand_mission
from kanoa.language import parse_file
from kanoa.orders import Orders, check_orders, orders_by_priority, random_orders, robot_sequences
from kanoa.plan import Objectives
from kanoa.problem import Problem, ProblemError
from kanoa.semantics import KANOA, KANOA_2022, make_job
from kanoa.world import Distances, distances, needed_pairs

PROBLEMS = Path(__file__).parent.parent / "sweeps" / "problems"
SLOW = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _setup(problem: Problem, seed: int, time: int | None = None):
    if time is not None:
        c = dataclasses.replace(problem.constraints, time_available=time)
        problem = dataclasses.replace(problem, constraints=c)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        allocation = allocations(problem, 1, seed)[0]
    except ProblemError:  # no allocation keeps the problem's rules
        assume(False)
    orders = random_orders(mission, allocation, 1, seed=seed)[0]
    return problem, mission, table, allocation, orders


@SLOW
@given(small_problems(max_robots=3, max_mission=4), st.integers(0, 1000), st.sampled_from([25, 60]))
def test_improved_orders_keep_the_rules_and_are_no_worse_under_storm(
    problem: Problem, seed: int, time: int
) -> None:
    problem, mission, table, allocation, orders = _setup(problem, seed, time)
    better = OrderImprover(problem, mission, table, KANOA).improve(allocation, orders)
    assert check_orders(mission, allocation, better)
    before = evaluate(problem, mission, table, allocation, orders, KANOA)
    after = evaluate(problem, mission, table, allocation, better, KANOA)
    if before.feasible:
        assert after.feasible
        a, b = after.objectives, before.objectives
        assert abs(a.failure_probability - b.failure_probability) < 1e-12
        assert a.idle <= b.idle + 1e-9 and a.travel <= b.travel + 1e-9
    if better != orders:  # some cluster got strictly better by the earliest schedule
        gains = []
        for cluster in cluster_robots(mission, allocation):
            old = score(make_job(problem, mission, table, allocation, cluster, orders, KANOA))
            new = score(make_job(problem, mission, table, allocation, cluster, better, KANOA))
            assert new is not None and old is not None
            assert not old.better_than(new)
            gains.append(new.better_than(old))
        assert any(gains)


@SLOW
@given(small_problems(max_robots=2, max_mission=3, global_rules=False), st.integers(0, 1000))
def test_a_lone_robot_gets_its_cheapest_valid_route(problem: Problem, seed: int) -> None:
    problem, mission, table, allocation, orders = _setup(problem, seed, time=10_000)
    better = OrderImprover(problem, mission, table, KANOA).improve(allocation, orders)
    for cluster in cluster_robots(mission, allocation):
        if len(cluster.robots) != 1:
            continue
        (r,) = cluster.robots
        start = problem.robot[r].start

        def cost(seq: tuple[str, ...], start: str = start) -> float:
            here, total = start, 0.0
            for x in seq:
                total += table(here, mission.instance[x].location)
                here = mission.instance[x].location
            return total

        every = robot_sequences(mission, allocation, r, limit=720)
        if len(every) > 720:  # too many orders to list here (RouteCosts has a state limit)
            continue
        cheapest = min(cost(s) for s in every)
        assert abs(cost(better.of[r]) - cheapest) < 1e-9


@SLOW
@given(small_problems(max_robots=3, max_mission=4), st.integers(0, 1000))
def test_order_priorities_decode_to_the_orders(problem: Problem, seed: int) -> None:
    problem, mission, table, allocation, orders = _setup(problem, seed)
    rank = order_priorities(problem, mission, table, allocation, orders, KANOA)
    assert rank is not None  # random_orders never deadlock
    assert orders_by_priority(mission, allocation, rank) == orders


def test_the_original_semantics_is_left_alone(hospital_file) -> None:
    problem, mission, table, allocation, orders = _setup(parse_file(hospital_file), 3)
    same = OrderImprover(problem, mission, table, KANOA_2022).improve(allocation, orders)
    assert same == orders


def test_a_long_way_round_is_shortened(hospital_file) -> None:
    """r3 crossing the floor twice (rooms 2, 5, 3, 4: travel 56): from its dock the cheapest
    way is rooms 5, 4, 2, 3 (26)."""
    problem = parse_file(hospital_file)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    seq = {
        "r3": tuple(f"m{k}{s}" for k in (3, 6, 4, 5) for s in ("/0", "/1/0", "/1/1")),
        "r1": ("m1", "m2"),
        "r2": ("m1", "m2"),
    }
    allocation = Allocation(
        tuple((i.id, tuple(r for r, s in seq.items() if i.id in s)) for i in mission.instances)
    )
    orders = Orders.of_mapping(seq)
    before = evaluate(problem, mission, table, allocation, orders, KANOA)
    better = OrderImprover(problem, mission, table, KANOA).improve(allocation, orders)
    after = evaluate(problem, mission, table, allocation, better, KANOA)
    assert before.feasible and after.feasible
    assert (before.objectives.travel, after.objectives.travel) == (89.0, 59.0)
    assert after.objectives.idle == before.objectives.idle == 1.0
    rooms = [mission.instance[x].location for x in better.of["r3"][::3]]
    assert rooms in (["room5", "room4", "room2", "room3"], ["room4", "room5", "room2", "room3"])


@SLOW
@given(small_problems(max_robots=3, max_mission=4), st.integers(0, 1000), st.sampled_from([25, 60]))
def test_relocated_plans_keep_every_rule_and_dominate_under_storm(
    problem: Problem, seed: int, time: int
) -> None:
    """Moving shares of mission tasks between robots: the new plan obeys the allocation and
    order rules, and when the old one was feasible Storm finds the new one no worse in any
    objective (it is taken only when the earliest schedule says it dominates)."""
    problem, mission, table, allocation, orders = _setup(problem, seed, time)
    rules = allocation_rules(problem, mission)
    improver = OrderImprover(problem, mission, table, KANOA)
    moved, better = improver.relocate(allocation, orders, rules)
    found = _kept_rules_and_no_worse(
        problem, mission, table, rules, (allocation, orders), (moved, better)
    )
    if found is not None and moved != allocation:
        a, b = found
        assert (a.failure_probability, a.idle, a.travel) != (
            b.failure_probability,
            b.idle,
            b.travel,
        )


def _kept_rules_and_no_worse(
    problem: Problem,
    mission: Mission,
    table: Distances,
    rules: Rules,
    old: tuple[Allocation, Orders],
    new: tuple[Allocation, Orders],
) -> tuple[Objectives, Objectives] | None:
    """The new plan keeps the allocation and order rules, and Storm finds it no worse in any
    objective when the old one was feasible; (new objectives, old objectives) then."""
    assert is_valid_allocation(problem, new[0], rules)
    assert check_orders(mission, *new)
    before = evaluate(problem, mission, table, *old, KANOA)
    after = evaluate(problem, mission, table, *new, KANOA)
    if not before.feasible:
        return None
    assert after.feasible
    a, b = after.objectives, before.objectives
    assert a.failure_probability <= b.failure_probability + 1e-12
    assert a.idle <= b.idle + 1e-9 and a.travel <= b.travel + 1e-9
    return a, b


def test_a_share_moves_to_the_robot_beside_it(hospital_file) -> None:
    """r3 cleaning rooms 2, 3 and 4 (travel 30), r4 room 5 (7): room 4 is beside room 5, so
    moving that patient to r4 after room 5 saves 13 without raising failure (the same skills;
    r5 would be as near but less reliable)."""
    problem = parse_file(hospital_file)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))

    def patients(*ks: int) -> tuple[str, ...]:
        return tuple(f"m{k}{s}" for k in ks for s in ("/0", "/1/0", "/1/1"))

    seq = {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": patients(3, 4, 5), "r4": patients(6)}
    allocation = Allocation(
        tuple((i.id, tuple(r for r, s in seq.items() if i.id in s)) for i in mission.instances)
    )
    orders = Orders.of_mapping(seq)
    rules = allocation_rules(problem, mission)
    moved, better = OrderImprover(problem, mission, table, KANOA).relocate(
        allocation, orders, rules
    )
    assert moved.tasks["r4"] == tuple(sorted(patients(5, 6)))
    assert moved.tasks["r3"] == patients(3, 4) and "r5" not in moved.tasks
    before = evaluate(problem, mission, table, allocation, orders, KANOA).objectives
    after = evaluate(problem, mission, table, moved, better, KANOA).objectives
    assert after.failure_probability == before.failure_probability
    assert (before.travel - after.travel, after.idle) == (13.0, before.idle)


def test_joint_moves_are_reordered_for_both_robots() -> None:
    """Two movers doing six joint moves in a zigzag that runs out of time: a joint instance
    moves in both robots' orders at once (one robot's order alone would make them wait on
    each other), and the local step reaches the best of all 720 shared orders."""
    problem = parse_file(PROBLEMS / "hospital-moves.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    allocation = Allocation(tuple((i.id, ("r1", "r2")) for i in mission.instances))
    zigzag = ("m1", "m5", "m2", "m6", "m3", "m4")
    orders = Orders.of_mapping({"r1": zigzag, "r2": zigzag})
    (cluster,) = cluster_robots(mission, allocation)

    def scored(seq: tuple[str, ...]) -> tuple[float, float, float]:
        job = make_job(
            problem,
            mission,
            table,
            allocation,
            cluster,
            Orders.of_mapping({"r1": seq, "r2": seq}),
            KANOA,
        )
        s = score(job)
        assert s is not None
        return (s.excess, s.travel, s.idle)

    best = min(scored(p) for p in itertools.permutations(zigzag))
    assert not evaluate(problem, mission, table, allocation, orders, KANOA).feasible
    better = OrderImprover(problem, mission, table, KANOA).improve(allocation, orders)
    assert better.of["r1"] == better.of["r2"]
    after = evaluate(problem, mission, table, allocation, better, KANOA)
    assert after.feasible
    assert (0.0, after.objectives.travel, after.objectives.idle) == best == (0.0, 71.0, 1.0)


@SLOW
@given(small_problems(max_robots=3, max_mission=4), st.integers(0, 1000))
def test_improved_plans_decode_from_their_genes(problem: Problem, seed: int) -> None:
    """What the memetic step writes back into a candidate's genes decodes to the plan it
    made, robots listed as decoding lists them (the search compares plans whole)."""
    problem, mission, table, allocation, orders = _setup(problem, seed, 60)
    rules = allocation_rules(problem, mission)
    improver = OrderImprover(problem, mission, table, KANOA)
    moved, better = improver.relocate(allocation, improver.improve(allocation, orders), rules)
    better = improver.improve(moved, better)
    rank = order_priorities(problem, mission, table, moved, better, KANOA)
    assert rank is not None
    assert orders_by_priority(mission, moved, rank) == better


@SLOW
@given(
    small_problems(max_robots=4, max_mission=4, min_robots=3),
    st.integers(0, 1000),
    st.sampled_from([60, 1000]),
)
def test_neighbours_keep_the_rules_and_their_objectives_are_storms(
    problem: Problem, seed: int, time: int
) -> None:
    """Plans one move away (Pareto local search): each keeps the allocation and order rules,
    and the objectives the earliest schedule gives it are those Storm finds (exact under
    `kanoa`), feasible as it says."""
    import random

    problem, mission, table, allocation, orders = _setup(problem, seed, time)
    rules = allocation_rules(problem, mission)
    improver = OrderImprover(problem, mission, table, KANOA)
    found = improver.neighbours(allocation, orders, rules, random.Random(seed), tries=8)
    event(f"neighbours: {min(len(found), 3)}{'+' if len(found) >= 3 else ''}")
    if found:  # only from a plan that fits its limits
        assert evaluate(problem, mission, table, allocation, orders, KANOA).feasible
    for moved, new_orders, vector in found:
        assert is_valid_allocation(problem, moved, rules)
        assert check_orders(mission, moved, new_orders)
        assert moved != allocation
        got = evaluate(problem, mission, table, moved, new_orders, KANOA)
        assert got.feasible
        o = got.objectives
        assert abs(o.failure_probability - vector[0]) < 1e-9
        assert abs(o.idle - vector[1]) < 1e-9 and abs(o.travel - vector[2]) < 1e-9


@SLOW
@given(routing_problems(), st.integers(0, 1000), st.sampled_from([25, 40, 1000]))
def test_exchanged_tails_keep_every_rule_and_dominate_under_storm(
    problem: Problem, seed: int, time: int
) -> None:
    """2-opt* between robots that work alone, on robots alike (so a swap is judged on travel
    and idle): the new plan obeys the allocation and order rules, and when the old one was
    feasible Storm finds the new one dominating it (it is taken only when the earliest
    schedule says so)."""
    problem, mission, table, allocation, orders = _setup(problem, seed, time)
    rules = allocation_rules(problem, mission)
    improver = OrderImprover(problem, mission, table, KANOA)
    moved, better = improver.exchange_tails(allocation, orders, rules)
    event("changed" if moved != allocation else "unchanged")
    found = _kept_rules_and_no_worse(
        problem, mission, table, rules, (allocation, orders), (moved, better)
    )
    if found is not None and moved != allocation:
        a, b = found
        assert a.travel < b.travel - 1e-9  # only moves that shorten the routes are tried


def test_two_routes_swap_their_ends(hospital_file) -> None:
    """r3 cleans room 5, then room 2; r4 room 4, then room 3: both climb from the lower rooms
    to the upper ones. 2-opt* (the swap that saves most travel) gives one robot both lower
    rooms and the other both upper ones: travel 79 -> 58, failure and idle unchanged (the
    same skills)."""
    problem = parse_file(hospital_file)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))

    def patients(*ks: int) -> tuple[str, ...]:
        return tuple(f"m{k}{s}" for k in ks for s in ("/0", "/1/0", "/1/1"))

    seq = {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": patients(6, 3), "r4": patients(5, 4)}
    allocation = Allocation(
        tuple((i.id, tuple(r for r, s in seq.items() if i.id in s)) for i in mission.instances)
    )
    orders = Orders.of_mapping(seq)
    rules = allocation_rules(problem, mission)
    moved, better = OrderImprover(problem, mission, table, KANOA).exchange_tails(
        allocation, orders, rules
    )
    before = evaluate(problem, mission, table, allocation, orders, KANOA).objectives
    after = evaluate(problem, mission, table, moved, better, KANOA).objectives
    assert set(moved.tasks["r3"]) == set(patients(5, 6))  # rooms 4 and 5
    assert set(moved.tasks["r4"]) == set(patients(3, 4))  # rooms 2 and 3
    assert (before.travel, after.travel) == (79.0, 58.0)
    assert after.failure_probability == before.failure_probability
    assert after.idle == before.idle == 1.0
