"""Robot task orders: generation, canonical order, validity with reasons."""

from __future__ import annotations

import collections
import dataclasses
import itertools
import math
import random
from typing import Any

import pytest
import reference_data as ref
from branches import reached
from hypothesis import event, given, settings
from hypothesis import strategies as st
from strategies import small_problems

from kanoa.language import parse, parse_file, validate
from kanoa.model import (
    AtomicTask,
    Capability,
    CompoundTask,
    Mission,
    MissionTask,
    Problem,
    ProblemError,
    expand_mission,
)
from kanoa.schedule import (
    Allocation,
    Orders,
    allocations,
    canonical_orders,
    check_orders,
    orders_by_priority,
    random_orders,
    robot_sequences,
)


@st.composite
def larger_problems(
    draw: st.DrawFn,
    least: int = 3,
    *,
    spread: bool = False,
    capable: bool = False,
    alone: bool = False,
    fractional: bool = False,
    windows: bool = False,
    **kwargs: Any,
) -> Problem:
    """`small_problems(**kwargs)` with a mission of at least `least` tasks (hypothesis draws a
    mission of one atomic task in nearly half its examples: an order has nothing to choose).
    The tasks added are compound ones (a compound task defined if there is none: ordered,
    consecutive or both), or, with `spread`, atomic tasks at a location of their own; each
    task added at another location while there are some left, and (with `spread`) no two
    locations at one point (so that routes differ). Task limits are raised by the instances
    added, and rules that no allocation keeps are dropped.

    With `capable`, each robot may do each task type it could not, half the time, and robots
    are as likely to succeed at a type as each other (so that work can move between robots
    at no loss); with `alone`, every atomic task needs one robot (joint work does not move);
    with `fractional`, half the task times are half a unit longer (2.5: rounded up to whole
    durations); with `windows`, a third of the mission tasks have a time window (spec §7)
    opening at 0..8 and closing 5 to 1000 later."""
    problem = draw(small_problems(**kwargs))
    tasks = list(problem.tasks)
    if alone:
        tasks = [
            dataclasses.replace(t, robots_needed=1) if isinstance(t, AtomicTask) else t
            for t in tasks
        ]
    atomic = [t.name for t in tasks if isinstance(t, AtomicTask)]
    short = len(problem.mission) < least
    if short and not spread and not any(isinstance(t, CompoundTask) for t in tasks):
        subtasks = tuple(draw(st.lists(st.sampled_from(atomic), min_size=2, max_size=3)))
        ordered = draw(st.booleans())
        consecutive = not ordered or draw(st.booleans())
        tasks.append(CompoundTask("cx", subtasks, ordered=ordered, consecutive=consecutive))
    compound = [t.name for t in tasks if isinstance(t, CompoundTask)]
    locations = problem.locations
    if spread:  # at points of their own (hypothesis's simplest problems have them all at 0, 0)
        point = st.tuples(st.integers(0, 9), st.integers(0, 9))
        n = len(locations)
        points = draw(st.lists(point, min_size=n, max_size=n, unique=True))
        locations = tuple(
            dataclasses.replace(loc, x=float(x), y=float(y))
            for loc, (x, y) in zip(locations, points, strict=True)
        )
    places = draw(st.permutations([loc.name for loc in locations]))
    mission = list(problem.mission)
    while len(mission) < least:
        name, at = f"m{len(mission)}", places[len(mission) % len(places)]
        if spread:
            mission.append(MissionTask(name, draw(st.sampled_from(atomic)), "atomic_at", at))
        else:
            task = draw(st.sampled_from(compound))
            mission.append(MissionTask(name, task, "compound_at", location=at))
    if windows:
        for k, m in enumerate(mission):
            if draw(st.sampled_from([True, False, False])):  # one in three
                opens = draw(st.integers(0, 8))
                closes = opens + draw(st.sampled_from([5, 15, 30, 1000]))
                mission[k] = dataclasses.replace(m, window=(opens, closes))
    robots = list(problem.robots)
    if capable:
        success = {c.task: c.success for r in reversed(robots) for c in r.capabilities}
        for k, r in enumerate(robots):
            more = [
                Capability(t, draw(st.sampled_from([1.0, 2.0, 3.0, 4.0])), success[t])
                for t in atomic
                if not r.can_do(t) and draw(st.booleans())
            ]
            alike = tuple(dataclasses.replace(c, success=success[c.task]) for c in r.capabilities)
            robots[k] = dataclasses.replace(r, capabilities=(*alike, *more))
    if fractional:
        robots = [
            dataclasses.replace(
                r,
                capabilities=tuple(
                    dataclasses.replace(c, time=c.time + 0.5) if draw(st.booleans()) else c
                    for c in r.capabilities
                ),
            )
            for r in robots
        ]
    grown = dataclasses.replace(
        problem,
        locations=locations,
        tasks=tuple(tasks),
        mission=tuple(mission),
        robots=tuple(robots),
    )
    # task limits raised by the instances added (else a fifth of the missions grown have no
    # allocation)
    added = len(expand_mission(grown).instances) - len(expand_mission(problem).instances)
    limits = tuple(
        dataclasses.replace(x, limit=x.limit + added) for x in problem.constraints.task_limits
    )
    grown = dataclasses.replace(
        grown, constraints=dataclasses.replace(problem.constraints, task_limits=limits)
    )
    validate(grown)
    # rules that no allocation keeps are dropped, one kind after the other (a test that needs
    # an allocation would skip the problem: a third of them, with four tasks and windows)
    for rule, none in (("areas", ()), ("all_deployed", False), ("task_limits", ())):
        try:
            allocations(grown, 1)
        except ProblemError:
            c = dataclasses.replace(grown.constraints, **{rule: none})
            grown = dataclasses.replace(grown, constraints=c)
    return grown


def test_reference_permutations_are_valid_except_for_consecutive() -> None:
    _, mission = ref.hospital()
    allocs = ref.allocations(mission)
    verdicts = collections.Counter()
    for (alloc, _), orders in ref.permutations(mission).items():
        verdict = check_orders(mission, allocs[alloc], orders)
        verdicts[verdict.rule] += 1
        if not verdict:
            assert verdict.rule == "consecutive", verdict
            assert "consecutive group" in verdict.reason
            # ... and that is the only rule they break
            assert check_orders(mission, allocs[alloc], orders, consecutive=False)
    assert sum(verdicts.values()) == 290
    # The original tool did not enforce consecutive tasks: most of its orders break them.
    assert verdicts[None] == 95 and verdicts["consecutive"] == 195


def test_hospital_generation_speed_and_validity(hospital_file) -> None:
    p = parse_file(hospital_file)
    mission = expand_mission(p)
    # the speed (target: under 1 s) is measured by `make bench`, not here
    allocs = allocations(p, 1000, seed=5)
    generated = [random_orders(mission, a, 20, seed=k) for k, a in enumerate(allocs)]
    assert sum(map(len, generated)) == 20000
    for a, orders in zip(allocs[:100], generated[:100], strict=True):
        assert len(set(orders)) == 20
        for o in [*orders, canonical_orders(mission, a)]:
            assert check_orders(mission, a, o), check_orders(mission, a, o)
    assert random_orders(mission, allocs[0], 20, seed=0) == generated[0]


def test_canonical_follows_mission_order(hospital_file) -> None:
    p = parse_file(hospital_file)
    mission = expand_mission(p)
    a = Allocation(tuple((i.id, ("r1", "r2") if i.joint else ("r3",)) for i in mission.instances))
    o = canonical_orders(mission, a)
    assert o.of["r1"] == ("m1", "m2")
    assert o.of["r3"] == tuple(i.id for i in mission.instances if not i.joint)


def test_reasons_name_the_rule(hospital_file) -> None:
    p = parse_file(hospital_file)
    mission = expand_mission(p)
    a = Allocation(
        tuple(
            (
                i.id,
                ("r1", "r2") if i.joint else ("r3",) if i.mission_task in ("m3", "m4") else ("r4",),
            )
            for i in mission.instances
        )
    )
    r3 = ("m3/0", "m3/1/0", "m3/1/1", "m4/0", "m4/1/0", "m4/1/1")
    r4 = ("m5/0", "m5/1/0", "m5/1/1", "m6/0", "m6/1/0", "m6/1/1")
    good = {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": r3, "r4": r4}
    assert check_orders(mission, a, Orders.of_mapping(good))
    cases = {
        "deadlock": {**good, "r2": ("m2", "m1")},
        "ordered": {**good, "r3": ("m3/1/0", "m3/1/1", "m3/0", *r3[3:])},
        "consecutive": {**good, "r3": ("m3/0", "m3/1/0", "m4/0", "m3/1/1", "m4/1/0", "m4/1/1")},
        "allocation": {**good, "r3": r3[:-1]},
    }
    for rule, orders in cases.items():
        verdict = check_orders(mission, a, Orders.of_mapping(orders))
        assert verdict.rule == rule, (rule, verdict)
    assert "m1" in check_orders(mission, a, Orders.of_mapping(cases["deadlock"])).reason


def oracle_valid(mission: Mission, allocation: Allocation, orders: Orders) -> bool:
    """Independent check: simulate the robots; consecutive adjacency checked directly."""
    if {r: sorted(s) for r, s in orders.sequences} != {
        r: sorted(s) for r, s in allocation.tasks.items()
    }:
        return False
    for seq in orders.of.values():
        for group in mission.consecutive_groups:
            mine = [k for k, x in enumerate(seq) if x in group]
            if mine and mine != list(range(mine[0], mine[0] + len(mine))):
                return False
    head = {r: 0 for r in orders.of}
    done: set[str] = set()
    progress = True
    while progress:
        progress = False
        for inst, robots in allocation.robots:
            if inst in done:
                continue
            at_head = all(
                head[r] < len(orders.of[r]) and orders.of[r][head[r]] == inst for r in robots
            )
            if at_head and mission.predecessors[inst] <= done:
                done.add(inst)
                for r in robots:
                    head[r] += 1
                progress = True
    return len(done) == len(allocation.robots)


@settings(max_examples=80, deadline=None)
@given(larger_problems(global_rules=False), st.integers(0, 1000))
def test_generated_orders_are_valid_and_checks_match_oracle(problem: Problem, seed: int) -> None:
    """Generated orders keep the rules, and the check agrees with the simulation oracle on
    random permutations (on missions of three tasks at least, with ordered or consecutive
    ones, so that some permutations break the rules: with `small_problems` a third did)."""
    mission = expand_mission(problem)
    rng = random.Random(seed)
    rejected = False  # some shuffled order broke a rule: the check had to say no
    for a in allocations(problem, 3, seed=seed):
        generated = random_orders(mission, a, 10, seed=seed)
        assert generated, "some order always exists for a valid allocation"
        assert random_orders(mission, a, 10, seed=seed) == generated
        assert len(set(generated)) == len(generated)
        for o in [*generated, canonical_orders(mission, a)]:
            assert check_orders(mission, a, o)
            assert oracle_valid(mission, a, o)
        # random permutations per robot: the check agrees with the simulation oracle
        for _ in range(20):
            shuffled = {r: tuple(rng.sample(seq, len(seq))) for r, seq in a.tasks.items()}
            o = Orders.of_mapping(shuffled)
            valid = oracle_valid(mission, a, o)
            rejected |= not valid
            assert bool(check_orders(mission, a, o)) == valid
    reached(rejected, "a shuffled order the check rejects")


@settings(max_examples=50, deadline=None)
@given(larger_problems(2, max_robots=3, max_mission=3, global_rules=False), st.integers(0, 20))
def test_generation_reaches_every_valid_order(problem: Problem, seed: int) -> None:
    """Random order generation reaches every valid set of orders, the valid ones found by
    the simulation oracle over every permutation of each robot's instances; only problems
    where there is a choice (more than one valid set) count, and those small enough to
    enumerate (a mission of two tasks at least: most of one task had no choice)."""
    mission = expand_mission(problem)
    a = allocations(problem, 1, seed=seed)[0]
    if math.prod(math.factorial(len(seq)) for seq in a.tasks.values()) > 5000:
        reached(False, "a choice of valid orders")  # too many permutations to enumerate
        return
    per_robot = [itertools.permutations(seq) for seq in a.tasks.values()]
    everything = set()
    for combo in itertools.product(*per_robot):
        o = Orders(tuple(zip(a.tasks, combo, strict=True)))
        if oracle_valid(mission, a, o):
            everything.add(o)
    # a choice, and few enough to reach by sampling
    if not reached(1 < len(everything) <= 40, "a choice of valid orders"):
        return
    event(f"valid order sets: {len(everything) if len(everything) < 6 else '6-40'}")
    # as many as there are: the draws stop once all are found, so that a budget that finds
    # orders the sampler draws once in a thousand costs little (it picks among placeable
    # instances uniformly: some order sets are 90 times rarer than others, and 3000 draws
    # of n + 1 missed one in 24 for seed 1)
    found = random_orders(mission, a, len(everything), seed=1, attempts=30_000)
    assert set(found) == everything


@settings(max_examples=150, deadline=None)
@given(larger_problems(global_rules=False), st.integers(0, 1000), st.data())
def test_decoding_by_priority_takes_the_least_placeable_instance(
    problem: Problem, seed: int, data: st.DataObject
) -> None:
    """The heap that decodes priorities picks what a scan of every placeable instance picks
    (least priority, the earliest placeable among equals), and gives valid orders (on
    missions of three tasks at least: with fewer there is seldom a choice to make)."""
    from kanoa.schedule import order_rules, orders_by_priority
    from kanoa.schedule.orders import _place

    mission = expand_mission(problem)
    allocation = allocations(problem, 1, seed=seed)[0]
    rules = order_rules(mission, allocation)
    # few distinct values, so that equal priorities are common
    keys = data.draw(st.lists(st.sampled_from([0.0, 0.25, 0.5, 1.0]), min_size=len(rules.ids)))
    keys = keys[: len(rules.ids)]
    by_heap = _place(rules, None, keys)
    tied = False  # some choice among placeable instances of equal least priority

    def least(candidates: list[int]) -> int:
        nonlocal tied
        low = min(keys[k] for k in candidates)
        tied |= sum(keys[k] == low for k in candidates) > 1
        return min(candidates, key=keys.__getitem__)

    by_scan = _place(rules, least)
    reached(tied, "a tie at the least priority")
    assert by_heap == by_scan
    decoded = orders_by_priority(mission, allocation, dict(zip(rules.ids, keys, strict=True)))
    assert check_orders(mission, allocation, decoded)


@settings(max_examples=80, deadline=None)
@given(
    larger_problems(4, spread=True, max_robots=3, global_rules=False),
    st.integers(0, 1000),
    st.booleans(),
)
def test_route_costs_list_a_robots_orders_cheapest_first(problem, seed, consecutive) -> None:
    """Every order `robot_sequences` lists, once, in order of route cost, the first the least
    (on missions spread over the locations: a robot's instances at one place cost alike)."""
    from kanoa.model import distances, needed_pairs
    from kanoa.schedule import RouteCosts, allocations

    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    a = allocations(problem, 1, seed=seed)[0]
    ranked = False  # some robot's orders listed at different costs: the order of listing matters
    for r, mine in a.tasks.items():
        if len(mine) > 6:
            continue
        start = problem.robot[r].start

        def cost(seq, start=start):
            here, total = start, 0.0
            for x in seq:
                total += table(here, mission.instance[x].location)
                here = mission.instance[x].location
            return total

        # one programme for every set of the robot's instances: of all, then of this one
        universe = [i.id for i in mission.instances if problem.robot[r].can_do(i.type)]
        routes = RouteCosts(mission, r, universe, start, table, consecutive=consecutive)
        routes.shortest(universe)
        listed = list(routes.sequences(mine))
        want = robot_sequences(mission, a, r, consecutive=consecutive)
        assert sorted(s for _, s in listed) == sorted(want)
        assert all(c == pytest.approx(cost(s)) for c, s in listed)
        assert [c for c, _ in listed] == sorted(c for c, _ in listed)
        ranked |= len({round(c, 9) for c, _ in listed}) > 1
        best = routes.shortest(mine)
        assert (best is None) == (not want)
        if want:
            assert best == pytest.approx(min(cost(s) for s in want))
    reached(ranked, "a robot's orders at different costs")


# Found by hypothesis (test_improve, seed 298): robots in two consecutive groups that also
# work jointly on each other's tasks leave one order in 20,000 random placements; the
# canonical order's greedy rule runs into a dead end too, and its fallback to random
# placements once raised IndexError (the search decodes every gene through it).
FEW_ORDERS = """ProblemSpecification {
WorldModel:
    l0 : (x 0.0 y 0.0)
    l1 : (x 0.0 y 0.0)
TasksModel:
    a0 : 2 robots needed
    a1 : 1 robots needed
    a2 : 1 robots needed
    c0 : subtasks [a2, a2, a2]
    c1 : subtasks [c0, a0, a0] ordered: true consecutive: true
RobotsModel:
  robots:
    r0: at initial location l0 has velocity 1.0
        can do (a0 - time required: 0.0, success probability: 0.8,
                a1 - time required: 0.0, success probability: 0.8)
    r1: at initial location l0 has velocity 1.0
        can do (a0 - time required: 0.0, success probability: 0.8,
                a1 - time required: 0.0, success probability: 0.8,
                a2 - time required: 0.0, success probability: 0.8)
    r2: at initial location l0 has velocity 1.0
        can do (a0 - time required: 0.0, success probability: 0.8,
                a2 - time required: 0.0, success probability: 0.8)
Mission:
    m0: atomic task a0 at l0
    m1: compound task c1 at l0
    m2: compound task c1 at l0
    m3: compound task c0 at l1
}"""


def test_an_allocation_with_few_orders_still_gets_them() -> None:
    problem = parse(FEW_ORDERS, "few.mydsl")
    mission = expand_mission(problem)
    held = {
        "r0": "m0 m1/1",
        "r1": "m0 m1/0/0 m1/0/1 m1/0/2 m1/1 m1/2 m2/1 m2/2 m3/0",
        "r2": "m1/2 m2/0/0 m2/0/1 m2/0/2 m2/1 m2/2 m3/1 m3/2",
    }
    robots_of = collections.defaultdict(list)
    for r, xs in held.items():
        for x in xs.split():
            robots_of[x].append(r)
    allocation = Allocation(tuple((i.id, tuple(robots_of[i.id])) for i in mission.instances))
    found = random_orders(mission, allocation, 3, seed=298)
    assert found and all(check_orders(mission, allocation, o) for o in found)
    assert check_orders(mission, allocation, canonical_orders(mission, allocation))
    for seed in range(5):
        rng = random.Random(seed)
        priority = {i.id: rng.random() for i in mission.instances}
        got = orders_by_priority(mission, allocation, priority)
        assert check_orders(mission, allocation, got)
