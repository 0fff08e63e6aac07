"""A random plan of a random problem, for the local-search tests (test_improve, test_reassign),
and Storm's word on a plan they propose."""

from __future__ import annotations

import dataclasses

from hypothesis import HealthCheck, assume, settings

from kanoa.mdp import evaluate
from kanoa.model import (
    Distances,
    Mission,
    Problem,
    ProblemError,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.schedule import (
    KANOA,
    Allocation,
    Orders,
    Rules,
    allocations,
    check_orders,
    is_valid_allocation,
    random_orders,
)

SLOW = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def random_plan(
    problem: Problem, seed: int, time: int | None = None
) -> tuple[Problem, Mission, Distances, Allocation, Orders]:
    """The problem (with `time` available, if given), its mission and distances, and one
    random allocation with random orders; the example is skipped when no allocation keeps
    the problem's rules."""
    if time is not None:
        c = dataclasses.replace(problem.constraints, time_available=time)
        problem = dataclasses.replace(problem, constraints=c)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        allocation = allocations(problem, 1, seed)[0]
    except ProblemError:
        assume(False)
    orders = random_orders(mission, allocation, 1, seed=seed)[0]
    return problem, mission, table, allocation, orders


def storm_agrees(
    problem: Problem,
    mission: Mission,
    table: Distances,
    rules: Rules,
    allocation: Allocation,
    orders: Orders,
    vector: tuple[float, float, float],
) -> None:
    """The plan keeps the allocation and order rules, and Storm finds it feasible with these
    objectives (failure probability, idle, travel)."""
    assert is_valid_allocation(problem, allocation, rules)
    assert check_orders(mission, allocation, orders)
    got = evaluate(problem, mission, table, allocation, orders, KANOA)
    assert got.feasible
    o = got.objectives
    assert abs(o.failure_probability - vector[0]) < 1e-9
    assert abs(o.idle - vector[1]) < 1e-9 and abs(o.travel - vector[2]) < 1e-9
