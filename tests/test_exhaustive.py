"""The exact front by enumeration (kanoa/exact/exhaustive.py) against a plain brute force: every
allocation with every order set, each evaluated by Storm as a whole plan."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
from branches import reached
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from oracle import DEADLOCK, feasible_plans
from oracle import Schedule as OracleSchedule
from oracle import earliest_schedule as oracle_schedule
from strategies import small_problems, trade_off_problems

from kanoa.exact import ExactFront, TooManyCandidates, exact_front
from kanoa.language import parse_file, validate
from kanoa.mdp import Cache, Limits, evaluate
from kanoa.model import (
    AtomicTask,
    Capability,
    CompoundTask,
    MissionTask,
    Problem,
    TaskLimit,
    disjoint_copies,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.pareto import combine
from kanoa.schedule import (
    KANOA,
    KANOA_2022,
    Orders,
    all_allocations,
    allocation_rules,
    allocations,
    check_orders,
    cluster_robots,
    count_allocations,
    independent_parts,
    make_job,
    random_orders,
    robot_sequences,
)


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


def _pruned_a_front(exact: ExactFront | None) -> None:
    """The branch of the two properties below: a bound that prunes wrongly loses a point of a
    non-empty front, and only where some allocation was pruned."""
    pruned = exact is not None and bool(exact.points) and exact.expanded < exact.allocations
    reached(pruned, "a non-empty front, allocations pruned")


def times_of(schedules: list[OracleSchedule]) -> dict[str, tuple[int, int]]:
    """Each scheduled instance's start and end (the latest of its robots')."""
    out: dict[str, tuple[int, int]] = {}
    for schedule in schedules:
        for steps in schedule.steps.values():
            for inst, _, _, start, end in steps:
                out[inst] = (start, max(end, out.get(inst, (start, end))[1]))
    return out


def random_plan_schedule(
    problem: Problem, seed: int
) -> tuple[dict[str, tuple[int, int]], int] | None:
    """The start and end of each instance in one random plan's earliest schedule (the oracle's,
    without windows), and the most idle of a robot in it; None when the problem has no
    allocation or the plan deadlocks."""
    if count_allocations(problem) == 0:
        return None
    mission = expand_mission(problem)
    allocation = allocations(problem, 1, seed=seed)[0]
    orders = random_orders(mission, allocation, 1, seed=seed)
    if not orders:
        return None
    table = distances(problem, needed_pairs(problem, mission.sites))
    robot_order = tuple(r.name for r in problem.robots)
    schedules = [
        oracle_schedule(
            make_job(problem, mission, table, allocation, c, orders[0].restrict(c.robots), KANOA)
        )
        for c in cluster_robots(mission, allocation, robot_order)
    ]
    if any(s.reason == DEADLOCK for s in schedules):
        return None
    idle = max((s.idle_of(r) for s in schedules for r in s.steps), default=0)
    return times_of(schedules), idle


def allocatable(problem: Problem) -> Problem:
    """The problem, less its global rules where they leave no allocation at all (no plan
    whatever the rest, so a property compares two empty fronts)."""
    if count_allocations(problem) > 0:
        return problem
    c = dataclasses.replace(
        problem.constraints, all_deployed=False, task_limits=(), areas=(), assignments=()
    )
    return dataclasses.replace(problem, constraints=c)


def _instances(problem: Problem, mission: list[MissionTask]) -> int:
    """How many instances the problem has with this mission."""
    return len(expand_mission(dataclasses.replace(problem, mission=tuple(mission))).instances)


def _more_skills(draw: st.DrawFn, problem: Problem, percent: int) -> Problem:
    """Each robot gets each atomic type it lacks with about `percent` probability (its own time
    and success): more robot sets to choose from for each instance."""
    types = [t.name for t in problem.tasks if isinstance(t, AtomicTask)]
    robots = []
    for r in problem.robots:
        extra = tuple(
            Capability(t, float(draw(st.integers(0, 6))), draw(st.sampled_from([0.8, 0.9, 1.0])))
            for t in types
            if not r.can_do(t) and draw(st.integers(0, 99)) < percent
        )
        robots.append(dataclasses.replace(r, capabilities=(*r.capabilities, *extra)))
    return dataclasses.replace(problem, robots=tuple(robots))


@st.composite
def prunable_problems(draw: st.DrawFn) -> Problem:
    """small_problems of 2-3 robots over up to three mission tasks (with four, one in six had
    more plans than the oracle takes) where the bounds have something to prune. An allocation's
    bound has idle 0, so only a plan without idle prunes, which joint tasks rarely have (robots
    that meet wait for each other): few joint types are kept, the others need one robot. Half
    the skills a robot lacks are added (allocations to choose among), and global rules that
    leave no allocation at all are dropped."""
    problem = _more_skills(
        draw, draw(small_problems(max_robots=3, max_mission=3, min_robots=2)), 50
    )
    # the rare case is 7, not 0: hypothesis draws an integer's least value far more often
    tasks = tuple(
        dataclasses.replace(t, robots_needed=1)
        if isinstance(t, AtomicTask) and t.robots_needed > 1 and draw(st.integers(0, 7)) < 7
        else t
        for t in problem.tasks
    )
    problem = allocatable(dataclasses.replace(problem, tasks=tasks))
    validate(problem)
    return problem


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(prunable_problems(), st.integers(20, 80), st.one_of(st.none(), st.integers(0, 6)))
def test_the_bounds_keep_every_front_point(problem, time, max_idle) -> None:
    """Larger problems than Storm's brute force can take, against the oracle's: the bounds and
    the parts prune, and must never prune a front point."""
    c = dataclasses.replace(problem.constraints, time_available=time, max_idle=max_idle)
    problem = dataclasses.replace(problem, constraints=c)
    exact = _against_the_oracle(problem, 5_000)
    if exact is not None:
        event(f"{len(exact.points)} points, {len(exact.parts)} parts")
    _pruned_a_front(exact)


def _few_joint(draw: st.DrawFn, problem: Problem) -> list[MissionTask]:
    """A trade-off problem's mission where a joint task is rarely kept (at 3: hypothesis
    favours 0), else made a single-robot one."""
    return [
        dataclasses.replace(m, task=draw(st.sampled_from(["a0", "a1"])))
        if m.task == "j" and draw(st.integers(0, 3)) < 3
        else m
        for m in problem.mission
    ]


@st.composite
def prunable_trade_offs(draw: st.DrawFn) -> Problem:
    """trade_off_problems that the oracle can take and the bounds can prune. Each joint task
    (whose robots wait for each other, while only a plan without idle prunes) is rarely kept,
    else it is a single-robot one; and the last mission tasks are left out while r robots could
    order n instances in more ways than the oracle tries (r (r + 1) ... (r + n - 1) > 10,000:
    one problem in three had more plans than that)."""
    problem = draw(trade_off_problems())
    mission = _few_joint(draw, problem)
    robots = len(problem.robots)
    while (
        len(mission) > 2
        and math.prod(range(robots, robots + _instances(problem, mission))) > 10_000
    ):
        mission.pop()
    return dataclasses.replace(problem, mission=tuple(mission))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(prunable_trade_offs())
def test_the_bounds_keep_every_front_point_of_trade_offs(problem) -> None:
    """Robots that all may do everything, with their own successes, speeds and starts: fronts
    of several points, where the bounds prune the most."""
    exact = _against_the_oracle(problem, 10_000)
    _pruned_a_front(exact)
    if exact is None:
        return
    found = exact.points
    event(f"{min(len(found), 5)}{'+' if len(found) >= 5 else ''} points")
    event(
        f"{exact.expanded} of {exact.allocations} allocations expanded"
        if exact.allocations > 50
        else "few"
    )


@st.composite
def ruled_problems(draw: st.DrawFn) -> Problem:
    """small_problems of 3-4 robots that can do every type and at least two instances, with
    global rules that rule some allocations out and keep some: the limits of some robots that
    could take more are what a random allocation gives them, and every robot deployed when that
    allocation deploys all; areas and assignments that leave no allocation are dropped. (Drawn
    alone, one problem in two had one instance or one robot set per instance, a joint one of
    two robots, and the rules ruled out nothing.)"""
    problem = _more_skills(
        draw, draw(small_problems(max_robots=4, max_mission=4, min_robots=3)), 100
    )
    if len(expand_mission(problem).instances) < 2:  # one more: the first type again
        first = next(t for t in problem.tasks if isinstance(t, AtomicTask))
        again = MissionTask(f"m{len(problem.mission)}", first.name, "atomic")
        problem = dataclasses.replace(problem, mission=(*problem.mission, again))
    problem = allocatable(problem)
    rules = dataclasses.replace(allocation_rules(problem), limits={}, all_deployed=False)
    a = allocations(problem, 1, seed=draw(st.integers(0, 1000)), rules=rules)[0]
    mine = {r.name: len(a.tasks.get(r.name, ())) for r in problem.robots}
    loose = [r for r in mine if sum(r in e for e in rules.eligible) > mine[r]]
    limited = draw(st.lists(st.sampled_from(loose), min_size=1, unique=True)) if loose else []
    c = dataclasses.replace(
        problem.constraints,
        task_limits=tuple(TaskLimit(r, mine[r]) for r in limited),
        all_deployed=len(a.tasks) == len(problem.robots) and draw(st.booleans()),
    )
    problem = dataclasses.replace(problem, constraints=c)
    validate(problem)
    return problem


@settings(max_examples=60, deadline=None)
@given(ruled_problems())
def test_both_ways_of_bounding_the_allocations_agree(problem) -> None:
    """The product of the choices filtered by the global rules, and the valid allocations one
    by one: the same allocations with the same bounds."""
    from kanoa.exact import CandidateBudget, PartEnumeration

    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    budget = CandidateBudget(10**6, 0)
    e = PartEnumeration(problem, table, KANOA, Cache(), Limits(), "explicit", budget)
    # one by one is Python per allocation: a drawn problem with millions of them ran for
    # more than ten minutes
    allocations = count_allocations(problem, e.rules)
    event(f"{'over' if allocations > 20_000 else 'at most'} 20,000 allocations")
    assume(allocations <= 20_000)
    fast, slow = e.allocation_bounds(), e.allocation_bounds_one_by_one()

    def rows(b):
        return sorted((int(c), round(float(f), 12), float(t)) for c, f, t in zip(*b, strict=True))

    assert rows(fast) == rows(slow)
    assert {e._decode(int(c)) for c in slow[0]} <= set(all_allocations(problem))
    # the product filtered by the rules against the rules enumerated: a difference shows only
    # where the rules rule some allocations out and keep some
    product = math.prod(len(o) for o in e.rules.options)
    reached(0 < len(slow[0]) < product, "valid allocations, some ruled out")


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


@st.composite
def ordered_problems(draw: st.DrawFn) -> Problem:
    """small_problems with one more mission task, an ordered compound task over two or three of
    its atomic types (consecutive or not), so that some robot's instances have an order to keep
    (the compound tasks of small_problems are often absent, or split among robots); the other
    mission tasks before it are left out while there are more than six instances (the property
    skips a robot of more than six)."""
    problem = draw(small_problems(global_rules=False, max_mission=3))
    types = [t.name for t in problem.tasks if isinstance(t, AtomicTask)]
    subtasks = tuple(draw(st.lists(st.sampled_from(types), min_size=2, max_size=3)))
    ordered = CompoundTask("cx", subtasks, ordered=True, consecutive=draw(st.booleans()))
    at = draw(st.sampled_from([loc.name for loc in problem.locations]))
    mission = [
        *problem.mission,
        MissionTask(f"m{len(problem.mission)}", "cx", "compound_at", location=at),
    ]
    problem = dataclasses.replace(problem, tasks=(*problem.tasks, ordered))
    while len(mission) > 1 and _instances(problem, mission) > 6:
        del mission[-2]
    problem = dataclasses.replace(problem, mission=tuple(mission))
    validate(problem)
    return problem


@settings(max_examples=80, deadline=None)
@given(ordered_problems(), st.integers(0, 1000), st.booleans())
def test_a_robots_sequences_are_its_valid_permutations(problem, seed, consecutive) -> None:
    """Every permutation of the robot's own instances that breaks no ordered or consecutive
    rule among them, each once."""
    from kanoa.schedule import allocations

    mission = expand_mission(problem)
    a = allocations(problem, 1, seed=seed)[0]
    ruled_out = False  # all permutations valid: a sequence generator ignoring rules passes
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
        ruled_out |= len(want) < math.factorial(len(mine))
    reached(ruled_out, "a permutation ruled out")


SUCCESSES = [0.7, 0.8, 0.9, 0.95, 1.0]  # trade_off_problems' successes


@st.composite
def reliable_far_trade_offs(draw: st.DrawFn) -> Problem:
    """trade_off_problems of two robots where success costs travel, so that the front has
    several points (a nearer robot as reliable makes one plan best; drawn alone, half the
    fronts had one point): for each type the robot that starts farther from the mission's
    sites gets the higher of the two successes, one step higher where they were equal, and of
    two robots that start at one place, one is moved to the place farthest from the sites.
    Joint tasks, which both robots do whatever the plan, are rarely kept."""
    problem = draw(trade_off_problems(max_robots=2, max_mission=3))
    problem = dataclasses.replace(problem, mission=tuple(_few_joint(draw, problem)))
    at = {loc.name: loc for loc in problem.locations}
    sites = [at[m.location] for m in problem.mission if m.location is not None]

    def away(location: str) -> float:
        start = at[location]
        return sum(math.dist((start.x, start.y), (q.x, q.y)) for q in sites)

    far, near = sorted(problem.robots, key=lambda r: away(r.start), reverse=True)
    if far.start == near.start:
        far = dataclasses.replace(far, start=max((x for x in at if x != near.start), key=away))
    caps = []
    for mine, other in zip(far.capabilities, near.capabilities, strict=True):
        low, high = sorted((mine.success, other.success))
        if low == high:
            k = SUCCESSES.index(low)
            low, high = (SUCCESSES[k - 1], high) if k > 0 else (low, SUCCESSES[k + 1])
        caps.append(
            (dataclasses.replace(mine, success=high), dataclasses.replace(other, success=low))
        )
    far = dataclasses.replace(far, capabilities=tuple(c for c, _ in caps))
    near = dataclasses.replace(near, capabilities=tuple(c for _, c in caps))
    robots = tuple(far if r.name == far.name else near for r in problem.robots)
    return dataclasses.replace(problem, robots=robots)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(reliable_far_trade_offs(), st.integers(2, 4))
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
        reached(False, "a front of several points")
        return
    single = [(1 - v[0], v[1], v[2], ()) for v in (p.vector for p in one.points)]
    want = [(1 - s, i, t) for s, i, t, _ in combine([single] * n)]
    assert _same([p.vector for p in many.points], want), ([p.vector for p in many.points], want)
    event(f"{len(one.points)} points each, {len(want)} combined")
    # one point each combines trivially: the non-dominated combinations need several
    reached(len(one.points) > 1, "a front of several points")
