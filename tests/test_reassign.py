"""kanoa/search/local/reassign.py: moves of work between robots (relocation, 2-opt*, the Pareto
local search's neighbours).

Oracles: real Storm evaluations (kanoa.mdp.evaluation) of the plans before and after."""

from __future__ import annotations

from branches import reached
from hypothesis import event, given
from hypothesis import strategies as st
from random_plans import SLOW, random_plan
from test_orders import larger_problems
from test_routing import lone_problems

from kanoa.language import parse_file
from kanoa.mdp import evaluate
from kanoa.model import (
    AtomicTask,
    Capability,
    Constraints,
    Distances,
    Location,
    Mission,
    MissionTask,
    Problem,
    Robot,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.schedule import (
    KANOA,
    Allocation,
    Objectives,
    Orders,
    Rules,
    allocation_rules,
    check_orders,
    cluster_robots,
    earliest_schedule,
    is_valid_allocation,
    make_job,
)
from kanoa.search.local import PlanImprover


def _tight_plan(
    problem: Problem, seed: int, slack: int | None
) -> tuple[Problem, Mission, Distances, Allocation, Orders]:
    """`random_plan` with the time available `slack` after the plan's earliest schedule ends
    (None: 1000, no limit that matters): the plan fits, just or with room to spare, and moves
    are judged against that limit (times drawn on their own left most plans over them)."""
    problem, mission, table, allocation, orders = random_plan(problem, seed, 1000)
    if slack is None:
        return problem, mission, table, allocation, orders
    ends = [0]
    for cluster in cluster_robots(mission, allocation):
        schedule = earliest_schedule(
            make_job(problem, mission, table, allocation, cluster, orders, KANOA)
        )
        assert schedule is not None  # random orders never wait on each other
        ends += [t.end for steps in schedule.values() for t in steps]
    return random_plan(problem, seed, max(ends) + slack)


# two robots at least, missions of four tasks at least at places of their own, robots that
# may do more tasks and are as likely to succeed at them, mostly no joint task (and, in the
# test, robots that work alone whatever the allocation, and a time available the plan fits):
# with one robot, robots that could not take each other's work or would lose by it, joint work
# (which does not move) and plans over their limits, one plan in eight was moved
def _movable(alone: bool) -> st.SearchStrategy[Problem]:
    return larger_problems(
        4,
        spread=True,
        capable=True,
        alone=alone,
        fractional=True,
        min_robots=2,
        max_robots=3,
        max_mission=4,
    )


@SLOW
@given(
    # (one_of weighs strategies made apart: the same one repeated counts once)
    st.one_of(
        _movable(True), _movable(True), _movable(False), *(lone_problems() for _ in range(5))
    ),
    st.integers(0, 1000),
    st.sampled_from([0, 5, 10, None]),
)
def test_relocated_plans_keep_every_rule_and_dominate_under_storm(
    problem: Problem, seed: int, slack: int | None
) -> None:
    """Moving shares of mission tasks between robots: the new plan obeys the allocation and
    order rules, and when the old one was feasible Storm finds the new one no worse in any
    objective (it is taken only when the earliest schedule says it dominates). The time
    available is just after the plan ends, or a little later (`_tight_plan`)."""
    problem, mission, table, allocation, orders = _tight_plan(problem, seed, slack)
    rules = allocation_rules(problem, mission)
    improver = PlanImprover(problem, mission, table, KANOA)
    moved, better = improver.relocate(allocation, orders, rules)
    found = _kept_rules_and_no_worse(
        problem, mission, table, rules, (allocation, orders), (moved, better)
    )
    if reached(found is not None and moved != allocation, "a feasible plan relocated"):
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
    moved, better = PlanImprover(problem, mission, table, KANOA).relocate(allocation, orders, rules)
    assert moved.tasks["r4"] == tuple(sorted(patients(5, 6)))
    assert moved.tasks["r3"] == patients(3, 4) and "r5" not in moved.tasks
    before = evaluate(problem, mission, table, allocation, orders, KANOA).objectives
    after = evaluate(problem, mission, table, moved, better, KANOA).objectives
    assert after.failure_probability == before.failure_probability
    assert (before.travel - after.travel, after.idle) == (13.0, before.idle)


@SLOW
@given(
    # (one_of weighs strategies made apart: the same one repeated counts once)
    st.one_of(lone_problems(ordered=True), *(lone_problems() for _ in range(4))),
    st.integers(0, 1000),
    st.sampled_from([0, 5, 10, None]),
)
def test_exchanged_tails_keep_every_rule_and_dominate_under_storm(
    problem: Problem, seed: int, slack: int | None
) -> None:
    """2-opt* between robots that work alone, on robots as likely to succeed (so a swap is
    judged on travel and idle): the new plan obeys the allocation and order rules, and when
    the old one was feasible Storm finds the new one dominating it (it is taken only when the
    earliest schedule says so). Robots that work alone whatever the allocation, but for an
    ordered task one time in five (`routing_problems`, whose ordered task links the robots
    it is split between, had a fifth of its plans changed), and the time available just
    after the plan ends, or a little later (`_tight_plan`; 25 and 40 left half the plans over
    it)."""
    problem, mission, table, allocation, orders = _tight_plan(problem, seed, slack)
    rules = allocation_rules(problem, mission)
    improver = PlanImprover(problem, mission, table, KANOA)
    moved, better = improver.exchange_tails(allocation, orders, rules)
    event("changed" if moved != allocation else "unchanged")
    found = _kept_rules_and_no_worse(
        problem, mission, table, rules, (allocation, orders), (moved, better)
    )
    if reached(found is not None and moved != allocation, "a feasible plan's tails exchanged"):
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
    moved, better = PlanImprover(problem, mission, table, KANOA).exchange_tails(
        allocation, orders, rules
    )
    before = evaluate(problem, mission, table, allocation, orders, KANOA).objectives
    after = evaluate(problem, mission, table, moved, better, KANOA).objectives
    assert set(moved.tasks["r3"]) == set(patients(5, 6))  # rooms 4 and 5
    assert set(moved.tasks["r4"]) == set(patients(3, 4))  # rooms 2 and 3
    assert (before.travel, after.travel) == (79.0, 58.0)
    assert after.failure_probability == before.failure_probability
    assert after.idle == before.idle == 1.0


def test_a_tail_goes_over_reversed() -> None:
    """Robots alike on a line: a starts at 0 and does 1, 12, 20; b starts at 30 and does 29
    (travel 20 + 1). Neither moving one task nor handing a's tail (12, 20) as it is saves
    travel; handing it reversed (b: 29, 20, 12) does: 21 -> 19."""
    at = {"s0": 0, "s30": 30, "l1": 1, "l12": 12, "l20": 20, "l29": 29}
    caps = (Capability("a0", 1.0, 0.9),)
    tasks = {"m1": "l1", "m12": "l12", "m20": "l20", "m29": "l29"}
    problem = Problem(
        "line",
        tuple(Location(k, float(x), 0.0) for k, x in at.items()),
        (),
        (),
        (AtomicTask("a0", 1, "s0"),),
        (Robot("a", "s0", 1.0, caps), Robot("b", "s30", 1.0, caps)),
        tuple(MissionTask(m, "a0", "atomic_at", location=loc) for m, loc in tasks.items()),
        Constraints(1000),
    )
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    seq = {"a": ("m1", "m12", "m20"), "b": ("m29",)}
    allocation = Allocation(tuple((m, ("a",) if m in seq["a"] else ("b",)) for m in tasks))
    orders = Orders.of_mapping(seq)
    rules = allocation_rules(problem, mission)
    improver = PlanImprover(problem, mission, table, KANOA)
    assert improver.relocate(allocation, orders, rules) == (allocation, orders)
    moved, better = improver.exchange_tails(allocation, orders, rules)
    assert better.of == {"a": ("m1",), "b": ("m29", "m20", "m12")}
    before = evaluate(problem, mission, table, allocation, orders, KANOA).objectives
    after = evaluate(problem, mission, table, moved, better, KANOA).objectives
    assert (before.travel, after.travel) == (21.0, 19.0)
