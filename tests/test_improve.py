"""kanoa/search/local/improve.py: the search's local step over robot orders, with the allocation
fixed.

Oracles: real Storm evaluations (kanoa.mdp.evaluation) of the orders before and after, and every
valid order of a lone robot listed by kanoa.schedule.orders.robot_sequences."""

from __future__ import annotations

import itertools
from pathlib import Path

from branches import reached
from hypothesis import given
from hypothesis import strategies as st
from random_plans import SLOW, random_plan
from test_orders import larger_problems

from kanoa.language import parse_file
from kanoa.mdp import evaluate
from kanoa.model import Distances, Mission, Problem, distances, expand_mission, needed_pairs
from kanoa.schedule import (
    KANOA,
    KANOA_2022,
    Allocation,
    Orders,
    allocation_rules,
    canonical_orders,
    check_orders,
    cluster_robots,
    make_job,
    orders_by_priority,
    robot_sequences,
)
from kanoa.search.local import OrderImprover, PlanImprover, order_priorities, score

PROBLEMS = Path(__file__).parent.parent / "sweeps" / "problems"


# missions of five tasks at least, spread over the locations, with fractional task times and
# time windows: with fewer, at fewer places, a random order was the best in four examples of
# five
MANY_PLACES = larger_problems(
    5, spread=True, fractional=True, windows=True, max_robots=3, max_mission=4
)


@SLOW
@given(MANY_PLACES, st.integers(0, 1000), st.sampled_from([25, 60]))
def test_improved_orders_keep_the_rules_and_are_no_worse_under_storm(
    problem: Problem, seed: int, time: int
) -> None:
    problem, mission, table, allocation, orders = random_plan(problem, seed, time)
    better = OrderImprover(problem, mission, table, KANOA).improve(allocation, orders)
    assert check_orders(mission, allocation, better)
    before = evaluate(problem, mission, table, allocation, orders, KANOA)
    after = evaluate(problem, mission, table, allocation, better, KANOA)
    if before.feasible:
        assert after.feasible
        a, b = after.objectives, before.objectives
        assert abs(a.failure_probability - b.failure_probability) < 1e-12
        assert a.idle <= b.idle + 1e-9 and a.travel <= b.travel + 1e-9
    # changed orders: some cluster got strictly better by the earliest schedule
    if reached(better != orders, "orders improved"):
        gains = []
        for cluster in cluster_robots(mission, allocation):
            old = score(make_job(problem, mission, table, allocation, cluster, orders, KANOA))
            new = score(make_job(problem, mission, table, allocation, cluster, better, KANOA))
            assert new is not None and old is not None
            assert not old.better_than(new)
            gains.append(new.better_than(old))
        assert any(gains)


# a lone robot with four mission tasks at least, at places of their own: with fewer, at fewer
# places, its random route was the cheapest in nine examples of ten; one robot mostly (two are
# linked by joint tasks, or by ordered ones split between them), else two with no joint task
def _alone(robots: int) -> st.SearchStrategy[Problem]:
    return larger_problems(
        4,
        spread=True,
        alone=robots > 1,
        max_robots=robots,
        max_mission=robots + 1,
        global_rules=False,
    )


# (one_of weighs strategies made apart: the same one repeated counts once)
@SLOW
@given(st.one_of(_alone(1), _alone(1), _alone(1), _alone(2)), st.integers(0, 1000))
def test_a_lone_robot_gets_its_cheapest_valid_route(problem: Problem, seed: int) -> None:
    problem, mission, table, allocation, orders = random_plan(problem, seed, time=10_000)
    better = OrderImprover(problem, mission, table, KANOA).improve(allocation, orders)
    longer = False  # some lone robot's random route was longer than its cheapest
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
        longer |= cost(orders.of[r]) > cheapest + 1e-9
        assert abs(cost(better.of[r]) - cheapest) < 1e-9
    reached(longer, "a lone robot's route longer than its cheapest")


# missions of four tasks at least (with fewer, two random orders in three were the canonical
# ones, and the memetic step changed a fifth of the plans), with fractional task times and
# time windows
LARGER = larger_problems(4, fractional=True, windows=True, max_robots=3, max_mission=4)


@SLOW
@given(LARGER, st.integers(0, 1000))
def test_order_priorities_decode_to_the_orders(problem: Problem, seed: int) -> None:
    problem, mission, table, allocation, orders = random_plan(problem, seed)
    rank = order_priorities(problem, mission, table, allocation, orders, KANOA)
    assert rank is not None  # random_orders never deadlock
    # the canonical orders are what priorities that say little decode to
    reached(orders != canonical_orders(mission, allocation), "orders other than the canonical")
    assert orders_by_priority(mission, allocation, rank) == orders


def test_the_original_semantics_is_left_alone(hospital_file) -> None:
    problem, mission, table, allocation, orders = random_plan(parse_file(hospital_file), 3)
    same = OrderImprover(problem, mission, table, KANOA_2022).improve(allocation, orders)
    assert same == orders


def long_way_round(hospital_file: Path) -> tuple[Problem, Mission, Distances, Allocation, Orders]:
    """The hospital where r3 crosses the floor twice: rooms 2, 5, 3, 4."""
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
    return problem, mission, table, allocation, orders


def test_a_long_way_round_is_shortened(hospital_file) -> None:
    """r3 crossing the floor twice (rooms 2, 5, 3, 4: travel 56): from its dock the cheapest
    way is rooms 5, 4, 2, 3 (26)."""
    problem, mission, table, allocation, orders = long_way_round(hospital_file)
    before = evaluate(problem, mission, table, allocation, orders, KANOA)
    better = OrderImprover(problem, mission, table, KANOA).improve(allocation, orders)
    after = evaluate(problem, mission, table, allocation, better, KANOA)
    assert before.feasible and after.feasible
    assert (before.objectives.travel, after.objectives.travel) == (89.0, 59.0)
    assert after.objectives.idle == before.objectives.idle == 1.0
    rooms = [mission.instance[x].location for x in better.of["r3"][::3]]
    assert rooms in (["room5", "room4", "room2", "room3"], ["room4", "room5", "room2", "room3"])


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
@given(LARGER, st.integers(0, 1000))
def test_improved_plans_decode_from_their_genes(problem: Problem, seed: int) -> None:
    """What the memetic step writes back into a candidate's genes decodes to the plan it
    made, robots listed as decoding lists them (the search compares plans whole)."""
    problem, mission, table, allocation, orders = random_plan(problem, seed, 60)
    rules = allocation_rules(problem, mission)
    improver = PlanImprover(problem, mission, table, KANOA)
    moved, better = improver.relocate(allocation, improver.improve(allocation, orders), rules)
    better = improver.improve(moved, better)
    reached((moved, better) != (allocation, orders), "a plan the memetic step changed")
    rank = order_priorities(problem, mission, table, moved, better, KANOA)
    assert rank is not None
    assert orders_by_priority(mission, moved, rank) == better


def test_a_long_way_round_too_large_for_the_exact_programme_is_shortened_by_blocks(
    hospital_file, monkeypatch
) -> None:
    """As above with the exact programme capped at 10 states (a lone robot with hundreds of
    instances overflows it): 2-opt and or-opt over the blocks of one mission task's instances
    find the same cheapest way round, and the order of each block's instances stays."""
    import kanoa.search.local.improve

    monkeypatch.setattr(kanoa.search.local.improve, "EXACT_STATES", 10)
    problem, mission, table, allocation, orders = long_way_round(hospital_file)
    # no schedule for the moves after the blocks: the blocks alone shorten the way
    better = OrderImprover(problem, mission, table, KANOA, budget=0).improve(allocation, orders)
    after = evaluate(problem, mission, table, allocation, better, KANOA)
    assert after.feasible and after.objectives.travel == 59.0
    blocks = [better.of["r3"][k : k + 3] for k in range(0, 12, 3)]
    assert all([x.split("/", 1)[1] for x in b] == ["0", "1/0", "1/1"] for b in blocks)
    rooms = [mission.instance[b[0]].location for b in blocks]
    assert rooms in (["room5", "room4", "room2", "room3"], ["room4", "room5", "room2", "room3"])
