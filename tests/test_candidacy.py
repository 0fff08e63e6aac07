"""Candidacy (kanoa/schedule/candidacy.py): robots that cannot finish an instance in time are not
offered it, and no feasible plan ever needs one of them."""

from __future__ import annotations

import dataclasses

from branches import reached
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from oracle import feasible_plans
from strategies import small_problems

from kanoa.language import parse_file, validate
from kanoa.model import (
    Capability,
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
    allocation_rules,
    allocations,
    cluster_robots,
    earliest_arrivals,
    earliest_schedule,
    is_valid_allocation,
    make_job,
    random_orders,
    reachable_rules,
)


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


def _with_time(problem: Problem, time: int) -> Problem:
    c = dataclasses.replace(problem.constraints, time_available=time)
    return dataclasses.replace(problem, constraints=c)


def _between(problem: Problem, mission: Mission, table: Distances) -> set[int]:
    """Times available that take a robot out of some instance while enough stay: between what
    two robots need to finish it going straight to it (less one than the slower)."""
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
    return between


def _good_end(problem: Problem, seed: int) -> int | None:
    """When the best of a few random plans ends (the earliest schedule): some plan fits a time
    available that long; None when no allocation keeps the rules or all of them deadlock."""
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        plans = allocations(problem, 6, seed)
    except ProblemError:
        return None
    ends = []
    for a in plans:
        for orders in random_orders(mission, a, 2, seed=seed):
            schedules = [
                earliest_schedule(make_job(problem, mission, table, a, c, orders, KANOA))
                for c in cluster_robots(mission, a)
            ]
            if all(s is not None for s in schedules):
                ends.append(max(t.end for s in schedules for ts in s.values() for t in ts))
    return min(ends, default=None)


@st.composite
def tight_problems(draw: st.DrawFn) -> Problem:
    """A problem with a time available (or a window's close) that, mostly, takes a robot out
    of an instance while some plan still meets it: one robot made slow (a fractional time) at
    a task type that enough others can do, or one such robot added, and the deadline drawn
    from when a plan without that skill ends to just before the slow robot could end the
    instance. Else (1 in 8, or when no plan keeps the rules) the time available drawn, mostly,
    between what two robots need to finish one instance going straight to it. Half of the
    problems have global rules."""
    # half without global rules: under them a fifth of the problems have no plan at all
    rules = draw(st.booleans())
    problem = draw(small_problems(max_robots=3, max_mission=3, global_rules=rules, min_robots=2))
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    # (sampled_from: integers(0, 7) would draw its bound 0 in a third of the examples)
    if draw(st.sampled_from([True] * 7 + [False])):
        slow = _slowed(draw, problem, mission, table)
        if slow is not None:
            event("a robot made slow" + (" (a window)" if _windows(slow) else ""))
            return slow
    between = _between(problem, mission, table)
    assume(between)  # one robot per task, or robots as fast as each other: nothing to prune
    near = st.sampled_from(sorted(between))
    time = draw(st.one_of(near, near, near, st.integers(1, 20)), label="time available")
    return _with_time(problem, time)


def _windows(problem: Problem) -> bool:
    return any(m.window for m in problem.mission)


def _slowed(
    draw: st.DrawFn, problem: Problem, mission: Mission, table: Distances
) -> Problem | None:
    """The problem with one robot slow at a type of the mission that enough others can do (or,
    when none is, one robot added that does it slowly), and a deadline between when a plan
    without that robot's skill ends and just before the robot could end its nearest
    instance of the type; None when no plan without it keeps the rules."""
    needed = {i.type: i.robots_needed for i in mission.instances}
    seed = draw(st.integers(0, 100))
    spare = [
        (k, t)
        for k, r in enumerate(problem.robots)
        for t in sorted(r.skills)
        if t in needed and sum(q.can_do(t) for q in problem.robots) > needed[t]
    ]
    for k, t in draw(st.permutations(spare)):
        robot = problem.robots[k]
        without = _robot_set(problem, k, [c for c in robot.capabilities if c.task != t])
        try:
            validate(without)  # e.g. an assignment of the robot to a task of that type
        except ProblemError:
            continue
        got = _late(draw, without, k, t, robot.skills[t].success, mission, table, seed)
        if got is not None:  # else e.g. all robots deployed, and this one had nothing else
            return got
    # a robot added, where one stands and as fast; with every robot deployed, it does that
    # robot's other tasks as well (a plan must give it some)
    k, t = draw(
        st.sampled_from(
            [(k, t) for k, r in enumerate(problem.robots) for t in sorted(r.skills) if t in needed]
        )
    )
    like = problem.robots[k]
    others = tuple(c for c in like.capabilities if c.task != t)
    added = dataclasses.replace(
        like,
        name=f"r{len(problem.robots)}",
        capabilities=others if problem.constraints.all_deployed else (),
    )
    without = dataclasses.replace(problem, robots=(*problem.robots, added))
    try:
        validate(without)
    except ProblemError:  # every robot deployed, and the one added can do nothing else
        return None
    return _late(
        draw, without, len(problem.robots), t, like.skills[t].success, mission, table, seed
    )


def _robot_set(problem: Problem, k: int, capabilities: list[Capability]) -> Problem:
    """The problem with robot k doing these tasks."""
    robots = list(problem.robots)
    robots[k] = dataclasses.replace(robots[k], capabilities=tuple(capabilities))
    return dataclasses.replace(problem, robots=tuple(robots))


def _late(
    draw: st.DrawFn,
    problem: Problem,
    k: int,
    task: str,
    success: float,
    mission: Mission,
    table: Distances,
    seed: int,
) -> Problem | None:
    """Robot k given `task` at a time (fractional, rounded up) that ends its nearest instance
    of it 1..6 after the best of a few plans without it ends, and a deadline from that end to
    just before: the time available, or (half the time) the close of a window of the
    instance's mission task that opens at 0..4, the time available then later. None when no
    plan keeps the rules."""
    robot = problem.robots[k]
    nearest = min(
        (i for i in mission.instances if i.type == task),
        key=lambda i: KANOA.travel_time(table(robot.start, i.location), robot.velocity),
    )
    hop = KANOA.travel_time(table(robot.start, nearest.location), robot.velocity)
    opens = draw(st.sampled_from([None, 0, 2, 4]))
    if opens is not None:  # closed later, at the deadline (plans' ends do not depend on it)
        problem = _window(problem, nearest.mission_task, (opens, 10_000))
    end = _good_end(problem, seed)
    if end is None:
        return None
    arrive = max(hop, opens or 0)
    time = max(end - arrive + draw(st.integers(1, 6)), 2) - 0.5
    slow = _robot_set(problem, k, [*robot.capabilities, Capability(task, time, success)])
    finish = arrive + KANOA.duration(time)
    deadline = draw(st.integers(max(end, (opens or 0) + 1), finish - 1))
    if opens is None:
        slow = _with_time(slow, deadline)
    else:
        slow = _window(slow, nearest.mission_task, (opens, deadline))
        slow = _with_time(slow, deadline + draw(st.integers(0, 10)))
    validate(slow)
    return slow


def _window(problem: Problem, task: str, window: tuple[int, int]) -> Problem:
    mission = tuple(
        dataclasses.replace(m, window=window) if m.name == task else m for m in problem.mission
    )
    return dataclasses.replace(problem, mission=mission)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tight_problems())
def test_no_feasible_plan_needs_a_robot_taken_out(problem) -> None:
    """Pruning by reachability never removes a robot that some feasible plan uses. The time
    available (or a window's close) is drawn, mostly, so that a robot is pruned while some plan
    still meets it (see `tight_problems`; 2% of cases pruned when the time was drawn from
    1..20, 22% pruned with a feasible plan when it was drawn between two robots' finishing
    times alone)."""
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    full = allocation_rules(problem, mission)
    narrow = reachable_rules(problem, mission, table, KANOA, full)
    event("pruned" if narrow != full else "kept")
    plans = feasible_plans(problem, 3_000)
    if plans is None:
        event("too many plans")
        reached(False, "pruned, with feasible plans")
        return
    reached(narrow != full and bool(plans), "pruned, with feasible plans")
    for a, _, _ in plans:
        assert is_valid_allocation(problem, a, narrow), (a, narrow.eligible)


def test_a_time_limit_no_plan_can_meet_is_an_error_at_its_line(hospital_file) -> None:
    """In this process what `kanoa check` says in test_cli: the first late instance, who
    finishes it first and when, how many more are late; at the limit's own line."""
    import re
    from pathlib import Path

    from kanoa.language import parse
    from kanoa.schedule import unmeetable

    text = Path(hospital_file).read_text()

    def said(edited: str, windows_only: bool = False) -> str | None:
        problem = parse(edited, "h.mydsl")
        validate(problem)
        mission = expand_mission(problem)
        table = distances(problem, needed_pairs(problem, mission.sites))
        error = unmeetable(problem, mission, table, windows_only=windows_only)
        return None if error is None else str(error)

    m3 = "m3: compound task patient at room2"
    assert said(text) is None
    assert said(re.sub(r"time available: \d+", "time available: 22", text)) is None
    assert said(re.sub(r"time available: \d+", "time available: 21", text)) == (
        "h.mydsl:90:21: time available 21: no plan can meet it: m1 needs 2 robots finishing by "
        "then; 1 can (the first to finish is r1, at 21) (and 1 more instance)"
    )
    assert said(text.replace(m3, f"{m3} window [0, 3]")) == (
        "h.mydsl:85:40: window [0, 3] of m3: no plan can meet it: m3/0 needs a robot finishing "
        "by then; the first to finish is r5, at 9 (and 2 more instances)"
    )
    m2 = "m2: atomic task move at room6"
    assert said(text.replace(m2, f"{m2} window [0, 20]")) == (
        "h.mydsl:84:35: window [0, 20] of m2: no plan can meet it: m2 needs 2 robots finishing "
        "by then; 1 can (the first to finish is r1, at 20)"
    )
    # a window is checked before the time available, and only windows when asked
    both = re.sub(
        r"time available: \d+", "time available: 21", text.replace(m3, f"{m3} window [0, 3]")
    )
    assert said(both).startswith("h.mydsl:85:40: window [0, 3] of m3")
    assert said(re.sub(r"time available: \d+", "time available: 21", text), True) is None
