"""The constraint model (kanoa/exact/constraint_model.py) plan by plan: with a plan's allocation and
orders fixed, the model is feasible exactly when the plan is valid (kanoa.schedule.orders) and
feasible for Storm, and its objectives, idle minimised, are Storm's."""

from __future__ import annotations

import itertools
import math

from branches import reached
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from strategies import small_problems
from test_windows import in_time, windowed_problems

from kanoa.exact import ConstraintModel, failure_of_cost, success_cost
from kanoa.mdp import Cache, evaluate
from kanoa.model import Problem, distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA, Allocation, Orders, all_allocations, check_orders


def _fixed(model: ConstraintModel, allocation: Allocation, orders: Orders):
    """The model's least idle with the plan's assignments and arcs fixed (an Outcome), or None
    when the plan uses an assignment or an arc the model leaves out."""
    index = {i: k for k, i in enumerate(model.instances)}
    given = {(index[i], r) for i, rs in allocation.robots for r in rs}
    if not given <= set(model.x):
        return None
    base = model.model
    fixed = base.clone()
    for key, v in model.x.items():
        fixed.add(v == int(key in given))
    for r, seq in orders.sequences:
        if r not in model.arcs:
            return None
        ks = [index[i] for i in seq]
        on = set(zip([-1, *ks], [*ks, -1], strict=True))
        if not on <= set(model.arcs[r]):
            return None
    for r, lit in model.arcs.items():
        ks = [index[i] for i in orders.of.get(r, ())]
        on = set(zip([-1, *ks], [*ks, -1], strict=True)) if ks else set()
        for key, v in lit.items():
            fixed.add(v == int(key in on))
    model.model = fixed
    try:
        return model.solve("idle", workers=1)
    finally:
        model.model = base


def _plans(problem: Problem):
    """Every allocation with every permutation of each robot's instances."""
    for a in all_allocations(problem):
        robots = list(a.tasks)
        for perms in itertools.product(*(itertools.permutations(a.tasks[r]) for r in robots)):
            yield a, Orders(tuple(zip(robots, perms, strict=True)))


def _every_plan_is_a_solution(problem: Problem, max_plans: int) -> None:
    plans = sum(
        math.prod(math.factorial(len(t)) for t in a.tasks.values())
        for a in all_allocations(problem)
    )
    event(f"{'over' if plans > max_plans else 'at most'} {max_plans} plans")
    assume(plans <= max_plans)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    model = ConstraintModel(problem, mission, table, KANOA)
    cache = Cache()
    feasible = 0
    for a, orders in _plans(problem):
        valid = bool(check_orders(mission, a, orders))
        ev = evaluate(problem, mission, table, a, orders, KANOA, cache=cache) if valid else None
        storm = ev is not None and ev.feasible
        out = _fixed(model, a, orders)
        solved = out is not None and out.status == "optimal"
        assert out is None or out.status in ("optimal", "infeasible"), out
        assert solved == storm, (a, orders, out, ev)
        if not storm:
            continue
        feasible += 1
        o = ev.objectives
        failure, idle, travel = out.solution.values
        assert failure == model.failure_cost(a)
        assert abs(failure_of_cost(failure) - o.failure_probability) <= 1e-9 * len(model.x) + 1e-12
        assert idle == round(o.idle), (a, orders, out, o)
        assert travel == round(o.travel * model.travel_scale), (a, orders, out, o)
        assert {i: set(rs) for i, rs in out.solution.allocation.robots} == {
            i: set(rs) for i, rs in a.robots
        }
        assert out.solution.orders.of == orders.of
    event("no feasible plan" if not feasible else "feasible plans")
    reached(feasible > 0, "a feasible plan")  # only there are the objectives compared


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    in_time(
        small_problems(max_robots=3, max_mission=2),
        st.integers(8, 40),
        st.one_of(st.none(), st.integers(0, 4)),
    )
)
def test_every_plan_is_a_solution_and_every_solution_a_plan(problem: Problem) -> None:
    _every_plan_is_a_solution(problem, 200)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(windowed_problems())
def test_every_windowed_plan_is_a_solution_and_every_solution_a_plan(problem: Problem) -> None:
    _every_plan_is_a_solution(problem, 200)


def test_success_costs_multiply_back() -> None:
    assert success_cost(1.0) == 0
    cost = success_cost(0.9) * 4
    assert abs(failure_of_cost(cost) - 0.3439) < 1e-9


def test_then_is_the_least_second_objective_among_the_least_first() -> None:
    """floor6's least travel is 52, and its exact front's only plan of travel 52 has idle 13
    (failure 0.303352733): with idle <= 40 and failure at most 0.4531, the least travel then
    idle in one solve gives (13, 52), proven, with the bound in travel's units (the travel
    alone gave a plan of idle 25 in this box)."""
    from conftest import PROBLEMS

    from kanoa.language import parse_file

    problem = parse_file(PROBLEMS.parent / "large" / "floor6.mydsl")
    mission = expand_mission(problem)
    model = ConstraintModel(
        problem, mission, distances(problem, needed_pairs(problem, mission.sites)), KANOA
    )
    failure = model.values_of(0.4531013399555772, 0, 0)[0] + 1000  # within rounding of it
    outcome = model.solve(
        "travel", at_most={"idle": 40, "failure": failure}, then="idle", workers=1
    )
    assert outcome.status == "optimal" and outcome.solution is not None, outcome
    assert outcome.solution.values[1:] == (13, 52) and outcome.bound == 52, outcome
