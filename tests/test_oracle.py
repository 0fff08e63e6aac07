"""The independent oracle (tests/oracle.py) and plan validator (tests/plan_rules.py) themselves,
on hospital schedules computed by hand and, with hypothesis, against each other.

Hospital figures by hand (distances from sweeps/problems/hospital.mydsl, every velocity 1.0
except r5; times as (depart, arrive, start, end)):

Cleaners (no waiting: each robot does its own rooms, notify first):
    r3 (dock3): m3 at room2, then m4 at room3
        m3/0   dock3->room2 13: (0, 13, 13, 14)   notify 1
        m3/1/0 (14, 14, 14, 19)   floor 5
        m3/1/1 (19, 19, 19, 23)   sanitise 4
        m4/0   room2->room3 2: (23, 25, 25, 26)
        m4/1/0 (26, 26, 26, 31)    m4/1/1 (31, 31, 31, 35)      idle 0, travel 13 + 2 = 15
    r4 (dock4): m6 at room5, then m5 at room4
        m6/0   dock4->room5 7: (0, 7, 7, 8);  m6/1/0 (8, 8, 8, 13);  m6/1/1 (13, 13, 13, 17)
        m5/0   room5->room4 2: (17, 19, 19, 20); m5/1/0 (20, 20, 20, 25); m5/1/1 (25, 25, 25, 29)
                                                                     idle 0, travel 7 + 2 = 9
    cleaners: idle 0, travel 24.

Movers, room1 first (r1, r2: m1 at room1, then m2 at room6; move takes 10):
    r1: m1 dock1->room1 11: (0, 11, 12, 22)   waits 1 for r2;  m2 room1->room6 5: (22, 27, 27, 37)
    r2: m1 dock2->room1 12: (0, 12, 12, 22);                   m2 (22, 27, 27, 37)
    idle 1, travel 11 + 12 + 5 + 5 = 33. With the cleaners: idle 1, travel 57 and failure
    1 - 0.9^4 * 0.99^12 = 0.418442886 (the example plan of spec §6).

Movers, room6 first (m2, then m1):
    r1: m2 dock1->room6 10: (0, 10, 12, 22)   waits 2 for r2;  m1 room6->room1 5: (22, 27, 27, 37)
    r2: m2 dock2->room6 12: (0, 12, 12, 22);                   m1 (22, 27, 27, 37)
    idle 2, travel 10 + 12 + 5 + 5 = 32. Both orders end at 37: time available 36 is too tight.

Cross-robot ordering (r4 notifies room2, r3 cleans it; see test_ordering_across_robots):
    r4: m3/0 dock4->room2 14: (0, 14, 14, 15)
    r3: m3/1/0 dock3->room2 13: (0, 13, 15, 20)   waits 2 for the notify;  m3/1/1 (20, 20, 20, 24)
"""

from __future__ import annotations

import copy
import graphlib
import itertools
import json
import math
import random
from dataclasses import replace
from functools import cache
from pathlib import Path

import pytest
from branches import reached
from hypothesis import HealthCheck, assume, given, reject, settings
from hypothesis import strategies as st
from oracle import earliest_schedule, oracle_objectives, plan_from_schedule
from plan_rules import plan_violations
from strategies import small_problems

from kanoa.language import parse_file, validate
from kanoa.model import (
    Area,
    Assignment,
    AtomicTask,
    Capability,
    CompoundTask,
    Distances,
    Mission,
    MissionTask,
    Problem,
    ProblemError,
    TaskLimit,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.schedule import (
    KANOA,
    Allocation,
    Cluster,
    Job,
    Orders,
    allocations,
    cluster_robots,
    make_job,
    random_orders,
)

HOSPITAL = Path(__file__).resolve().parent.parent / "sweeps" / "problems" / "hospital.mydsl"

CLEANERS = {
    "r3": ["m3/0", "m3/1/0", "m3/1/1", "m4/0", "m4/1/0", "m4/1/1"],
    "r4": ["m6/0", "m6/1/0", "m6/1/1", "m5/0", "m5/1/0", "m5/1/1"],
}
ROOM1_FIRST = {"r1": ["m1", "m2"], "r2": ["m1", "m2"]}
ROOM6_FIRST = {"r1": ["m2", "m1"], "r2": ["m2", "m1"]}

R3_TIMES = (
    ("m3/0", 0, 13, 13, 14),
    ("m3/1/0", 14, 14, 14, 19),
    ("m3/1/1", 19, 19, 19, 23),
    ("m4/0", 23, 25, 25, 26),
    ("m4/1/0", 26, 26, 26, 31),
    ("m4/1/1", 31, 31, 31, 35),
)
R4_TIMES = (
    ("m6/0", 0, 7, 7, 8),
    ("m6/1/0", 8, 8, 8, 13),
    ("m6/1/1", 13, 13, 13, 17),
    ("m5/0", 17, 19, 19, 20),
    ("m5/1/0", 20, 20, 20, 25),
    ("m5/1/1", 25, 25, 25, 29),
)


@cache
def hospital() -> tuple[Problem, Mission, Distances]:
    problem = parse_file(HOSPITAL)
    mission = expand_mission(problem)
    return problem, mission, distances(problem, needed_pairs(problem, mission.sites))


def with_constraints(problem: Problem, **changes: object) -> Problem:
    return replace(problem, constraints=replace(problem.constraints, **changes))


def allocation_of(problem: Problem, mission: Mission, orders: dict[str, list[str]]) -> Allocation:
    """The allocation the orders imply (instances nobody does are left out)."""
    pairs = []
    for inst in mission.instances:
        robots = tuple(r.name for r in problem.robots if inst.id in orders.get(r.name, ()))
        if robots:
            pairs.append((inst.id, robots))
    return Allocation(tuple(pairs))


def one_job(orders: dict[str, list[str]], problem: Problem | None = None) -> Job:
    """One job over all robots of the orders (independent robots do not interact)."""
    base, mission, dist = hospital()
    problem = problem or base
    alloc = allocation_of(problem, mission, orders)
    robots = tuple(r.name for r in problem.robots if r.name in orders)
    cluster = Cluster(robots, tuple(i for i, _ in alloc.robots))
    return make_job(problem, mission, dist, alloc, cluster, Orders.of_mapping(orders), KANOA)


def cluster_jobs(orders: dict[str, list[str]], problem: Problem | None = None) -> list[Job]:
    """The jobs of every cluster of a complete allocation."""
    base, mission, dist = hospital()
    problem = problem or base
    alloc = allocation_of(problem, mission, orders)
    robot_order = tuple(r.name for r in problem.robots)
    of = Orders.of_mapping(orders)
    return [
        make_job(problem, mission, dist, alloc, c, of.restrict(c.robots), KANOA)
        for c in cluster_robots(mission, alloc, robot_order)
    ]


def violations(plan: dict, problem: Problem | None = None) -> list[str]:
    base, mission, dist = hospital()
    return plan_violations(problem or base, plan, mission=mission, distances=dist)


def base_plan() -> dict:
    problem, _, _ = hospital()
    return plan_from_schedule(problem, cluster_jobs({**ROOM1_FIRST, **CLEANERS}))


def step(plan: dict, robot: str, instance: str) -> dict:
    return next(s for s in plan["robots"][robot] if s["instance"] == instance)


def rules(found: list[str]) -> list[str]:
    return [v.split(":", 1)[0] for v in found]


# ---- oracle on hand-computed hospital schedules


def test_cleaners_rooms_2_3_and_5_4() -> None:
    s = earliest_schedule(one_job(CLEANERS))
    assert s.feasible and s.reason is None
    assert s.steps == {"r3": R3_TIMES, "r4": R4_TIMES}
    assert (s.idle, s.travel) == (0, 24.0)
    assert s.success == pytest.approx(0.99**12, abs=1e-12)


def test_movers_room1_first() -> None:
    s = earliest_schedule(one_job(ROOM1_FIRST))
    assert s.feasible
    assert s.steps == {
        "r1": (("m1", 0, 11, 12, 22), ("m2", 22, 27, 27, 37)),
        "r2": (("m1", 0, 12, 12, 22), ("m2", 22, 27, 27, 37)),
    }
    assert (s.idle, s.travel, s.makespan) == (1, 33.0, 37)
    assert (s.idle_of("r1"), s.idle_of("r2")) == (1, 0)


def test_movers_room6_first() -> None:
    # by hand (module docstring): r1 arrives at room6 at 10, r2 at 12 -> joint start 12, r1
    # idles 2; both reach room1 at 27. Idle 2, travel 10 + 12 + 5 + 5 = 32.
    s = earliest_schedule(one_job(ROOM6_FIRST))
    assert s.feasible
    assert s.steps == {
        "r1": (("m2", 0, 10, 12, 22), ("m1", 22, 27, 27, 37)),
        "r2": (("m2", 0, 12, 12, 22), ("m1", 22, 27, 27, 37)),
    }
    assert (s.idle, s.travel) == (2, 32.0)


def test_whole_hospital_objectives_match_the_spec_example() -> None:
    failure, idle, travel, feasible = oracle_objectives(cluster_jobs({**ROOM1_FIRST, **CLEANERS}))
    assert feasible
    assert (idle, travel) == (1, 57.0)
    assert failure == pytest.approx(1 - 0.9**4 * 0.99**12, abs=1e-12)
    assert failure == pytest.approx(0.418442886, abs=1e-9)
    plan = base_plan()
    assert step(plan, "r1", "m1") == {
        "instance": "m1",
        "type": "move",
        "location": "room1",
        "depart": 0,
        "arrive": 11,
        "start": 12,
        "end": 22,
    }


def test_joint_orders_crossing_deadlock() -> None:
    s = earliest_schedule(one_job({"r1": ["m1", "m2"], "r2": ["m2", "m1"]}))
    assert not s.feasible and s.reason == "deadlock"
    assert s.steps == {"r1": (), "r2": ()}
    assert "r1 waits at m1" in s.detail and "r2 waits at m2" in s.detail


def test_ordered_successor_first_in_one_robot_deadlocks() -> None:
    s = earliest_schedule(one_job({"r3": ["m3/1/0", "m3/0", "m3/1/1"]}))
    assert s.reason == "deadlock"


def test_time_available() -> None:
    problem, _, _ = hospital()
    tight = earliest_schedule(one_job(ROOM1_FIRST, with_constraints(problem, time_available=36)))
    assert not tight.feasible and tight.reason == "time available"
    assert tight.steps == earliest_schedule(one_job(ROOM1_FIRST)).steps  # times unchanged
    exact = earliest_schedule(one_job(ROOM1_FIRST, with_constraints(problem, time_available=37)))
    assert exact.feasible


def test_max_idle() -> None:
    problem, _, _ = hospital()
    s = earliest_schedule(one_job(ROOM6_FIRST, with_constraints(problem, max_idle=1)))
    assert s.reason == "max idle" and "r1 idles 2" in s.detail
    assert earliest_schedule(one_job(ROOM6_FIRST, with_constraints(problem, max_idle=2))).feasible


def test_ordering_across_robots() -> None:
    orders = {"r3": ["m3/1/0", "m3/1/1"], "r4": ["m3/0"]}
    s = earliest_schedule(one_job(orders))
    assert s.feasible
    assert s.steps["r4"] == (("m3/0", 0, 14, 14, 15),)
    assert s.steps["r3"] == (("m3/1/0", 0, 13, 15, 20), ("m3/1/1", 20, 20, 20, 24))
    assert s.idle == 2


def test_oracle_objectives_combine_clusters() -> None:
    jobs = cluster_jobs({**ROOM6_FIRST, **CLEANERS})
    assert len(jobs) == 3  # movers, r3, r4
    failure, idle, travel, feasible = oracle_objectives(jobs)
    assert (idle, travel, feasible) == (2, 56.0, True)
    assert failure == pytest.approx(1 - 0.9**4 * 0.99**12, abs=1e-12)
    problem, _, _ = hospital()
    tight = cluster_jobs({**ROOM6_FIRST, **CLEANERS}, with_constraints(problem, time_available=36))
    assert oracle_objectives(tight)[3] is False


# ---- validator


def test_oracle_plan_is_valid_and_json() -> None:
    plan = base_plan()
    assert json.loads(json.dumps(plan)) == plan
    assert plan["feasible"] is True
    assert set(plan["robots"]) == {"r1", "r2", "r3", "r4"}  # r5 has no steps: left out
    assert violations(plan) == []


def test_room6_first_plan_is_valid() -> None:
    problem, _, _ = hospital()
    plan = plan_from_schedule(problem, cluster_jobs({**ROOM6_FIRST, **CLEANERS}))
    assert violations(plan) == []
    assert plan["objectives"]["idle"] == 2 and plan["objectives"]["travel"] == 56.0


def test_shifted_start() -> None:
    plan = base_plan()
    step(plan, "r3", "m3/0")["start"] = 14  # end stays 14
    found = violations(plan)
    assert "end" in rules(found) and "objectives" in rules(found)
    assert any("m3/0" in v for v in found)


def test_start_before_arrival() -> None:
    plan = base_plan()
    s = step(plan, "r4", "m6/0")
    s["start"], s["end"] = 6, 7  # arrives at 7
    assert "start" in rules(violations(plan))


def test_dropped_instance() -> None:
    plan = base_plan()
    plan["robots"]["r4"] = [s for s in plan["robots"]["r4"] if s["instance"] != "m5/1/1"]
    found = violations(plan)
    assert any(v.startswith("robots needed: m5/1/1 needs 1") for v in found)


def test_joint_instance_with_one_robot() -> None:
    plan = base_plan()
    plan["robots"]["r2"] = [s for s in plan["robots"]["r2"] if s["instance"] != "m2"]
    assert any(v.startswith("robots needed: m2 needs 2") for v in violations(plan))


def test_changed_robot() -> None:
    plan = base_plan()
    plan["robots"]["r5"] = plan["robots"].pop("r3")  # r5 starts at dock5, velocity 2
    found = violations(plan)
    assert "arrive" in rules(found) and "end" in rules(found)
    plan = base_plan()
    plan["robots"]["r5"] = plan["robots"].pop("r2")  # r5 cannot move
    assert any(v.startswith("capability: r5 cannot do move") for v in violations(plan))
    plan = base_plan()
    plan["robots"]["r9"] = plan["robots"].pop("r2")
    assert any(v.startswith("format: r9 is not a robot") for v in violations(plan))


def test_broken_joint_start() -> None:
    plan = base_plan()
    # r1 starts m1 as soon as it arrives (11) without r2 (12); its m2 stays joint at 27.
    m1, m2 = plan["robots"]["r1"]
    m1["start"], m1["end"] = 11, 21
    m2["depart"], m2["arrive"] = 21, 26  # still starts 27, ends 37; r1's idle is 0 + 1 = 1
    found = violations(plan)
    assert len(found) == 1 and found[0].startswith("joint: the robots of m1"), found


def test_broken_ordering() -> None:
    problem, _, _ = hospital()
    orders = {
        **ROOM1_FIRST,
        "r3": ["m3/1/0", "m3/1/1", "m4/0", "m4/1/0", "m4/1/1"],
        "r4": ["m3/0", "m6/0", "m6/1/0", "m6/1/1", "m5/0", "m5/1/0", "m5/1/1"],
    }
    jobs = cluster_jobs(orders)
    assert violations(plan_from_schedule(problem, jobs)) == []
    # The same orders scheduled as if nothing were ordered: r3 floors room2 at 13, before
    # r4's notify there ends at 15.
    unordered = [replace(j, predecessors={i: frozenset() for i in j.predecessors}) for j in jobs]
    found = violations(plan_from_schedule(problem, unordered))
    assert found == ["ordered: r3 starts m3/1/0 at 13, before m3/0 ends at 15"]


def test_wrong_objectives() -> None:
    for key, value in (("idle", 2), ("travel", 58.0), ("failure_probability", 0.4184439)):
        plan = base_plan()
        plan["objectives"][key] = value
        found = violations(plan)
        assert len(found) == 1 and found[0].startswith(f"objectives: {key}"), found


def test_moved_consecutive_member() -> None:
    problem, _, _ = hospital()
    r3 = ["m3/0", "m3/1/0", "m4/0", "m3/1/1", "m4/1/0", "m4/1/1"]  # room2's clean split
    plan = plan_from_schedule(problem, cluster_jobs({**ROOM1_FIRST, **CLEANERS, "r3": r3}))
    found = violations(plan)
    assert len(found) == 1 and found[0].startswith("consecutive: r3 does m3/1/0"), found
    assert "m4/0 between" in found[0]


def test_wrong_type_and_location_fields() -> None:
    plan = base_plan()
    step(plan, "r3", "m3/0")["type"] = "floor"
    step(plan, "r4", "m6/0")["location"] = "room4"
    assert sorted(rules(violations(plan))) == ["location", "type"]


def test_broken_depart_chain() -> None:
    plan = base_plan()
    s = step(plan, "r3", "m4/0")
    s["depart"] += 1  # arrive unchanged: arrive != depart + 2 as well
    assert {"depart", "arrive"} <= set(rules(violations(plan)))


def test_allocation_rules_of_the_problem() -> None:
    problem, _, _ = hospital()
    plan = base_plan()
    deployed = violations(plan, with_constraints(problem, all_deployed=True))
    assert deployed == ["all robot deployed: r5 has no instance"]
    limited = violations(plan, with_constraints(problem, task_limits=(TaskLimit("r3", 5),)))
    assert limited == ["task limit: r3 does 6 instances, limit 5"]
    everyone = violations(plan, with_constraints(problem, task_limits=(TaskLimit(None, 2),)))
    assert rules(everyone) == ["task limit"] * 2  # r3 and r4 do 6; the movers do 2
    forced = violations(plan, with_constraints(problem, assignments=(Assignment("m3", "r4"),)))
    assert forced == [
        f"allocate task: {i} must be done by r4" for i in ("m3/0", "m3/1/0", "m3/1/1")
    ]
    by_type = violations(plan, with_constraints(problem, assignments=(Assignment("move", "r5"),)))
    assert by_type == []  # r5 cannot move: the line binds nothing it can do
    area = Area("r3", "x", high=14.5)  # room3 stands at x 15
    outside = violations(plan, with_constraints(problem, areas=(area,)))
    assert rules(outside) == ["work area"] * 3 and all("m4/" in v for v in outside)
    everywhere = Area(None, "y", low=4.5)  # room6 at y 4 (both movers at m2)
    assert (
        rules(violations(plan, with_constraints(problem, areas=(everywhere,)))) == ["work area"] * 2
    )


def test_time_limits_and_the_feasible_claim() -> None:
    problem, _, _ = hospital()
    tight = with_constraints(problem, time_available=36)
    plan = plan_from_schedule(tight, cluster_jobs({**ROOM1_FIRST, **CLEANERS}, tight))
    assert plan["feasible"] is False
    assert violations(plan, tight) == []  # an honest infeasible plan
    claimed = {**plan, "feasible": True}
    assert violations(claimed, tight) == [
        "time available: r1 step 1 (m2) ends at 37 > 36",
        "time available: r2 step 1 (m2) ends at 37 > 36",
    ]
    idle = with_constraints(problem, max_idle=0)
    assert violations(base_plan(), idle) == ["max idle: r1 idles 1 > 0"]
    lying = {**base_plan(), "feasible": False}
    assert rules(violations(lying)) == ["feasible"]


def test_header() -> None:
    plan = base_plan()
    plan["format"], plan["semantics"], plan["problem"] = "kanoa-plan/2", "kanoa-2022", "x"
    assert rules(violations(plan)) == ["format"] * 3
    broken = copy.deepcopy(base_plan())
    del broken["robots"]["r1"][0]["start"]
    found = violations(broken)
    assert any(v.startswith("format: r1 step 0 lacks start") for v in found)


# ---- generators (the model tests of other files draw theirs from these too)


@st.composite
def waiting_problems(
    draw: st.DrawFn,
    max_robots: int = 3,
    max_mission: int = 4,
    global_rules: bool = False,
    areas: bool = False,
) -> Problem:
    """A small problem (tests/strategies.py) of two or more robots that start at different
    places, with one atomic type that its mission does made joint: partners then arrive at
    different times and one waits for the other (where most small problems' robots each go
    their own way, or come from the same place)."""
    problem = draw(
        small_problems(
            max_robots=max_robots,
            max_mission=max_mission,
            global_rules=global_rules,
            areas=areas,
            min_robots=2,
        )
    )
    used = list(dict.fromkeys(t for m in problem.mission for t in problem.leaf_types(m.task)))
    joint = draw(st.sampled_from(used))
    tasks = tuple(
        replace(t, robots_needed=2) if isinstance(t, AtomicTask) and t.name == joint else t
        for t in problem.tasks
    )
    starts = draw(st.permutations([loc.name for loc in problem.locations]))
    robots = [replace(r, start=starts[k % len(starts)]) for k, r in enumerate(problem.robots)]
    for k, robot in enumerate(robots):  # as small_problems does: enough robots able
        if sum(r.can_do(joint) for r in robots) >= 2:
            break
        if not robot.can_do(joint):
            skill = Capability(joint, float(draw(st.integers(0, 6))), 0.9)
            robots[k] = replace(robot, capabilities=(*robot.capabilities, skill))
    return checked(replace(problem, tasks=tasks, robots=tuple(robots)))


def checked(problem: Problem) -> Problem:
    """The problem, or the example rejected when a change broke one of its rules."""
    try:
        validate(problem)
    except ProblemError:  # a rule of the drawn problem that the change broke (rare)
        reject()
    return problem


def fractional_times(draw: st.DrawFn, problem: Problem) -> Problem:
    """The problem with some task times fractional (2.5, 3.25): `kanoa` rounds them up, as
    the validator does, `kanoa-2022` truncates them."""
    robots = tuple(
        replace(
            r,
            capabilities=tuple(
                replace(c, time=c.time + draw(st.sampled_from([0.0, 0.5, 0.25])))
                for c in r.capabilities
            ),
        )
        for r in problem.robots
    )
    return replace(problem, robots=robots)


def with_windows(draw: st.DrawFn, problem: Problem) -> Problem:
    """About one mission task in three with a time window (spec §7)."""
    mission = []
    for m in problem.mission:
        if draw(st.integers(0, 2)) == 0:
            opens = draw(st.integers(0, 12))
            m = replace(m, window=(opens, opens + draw(st.integers(3, 40))))
        mission.append(m)
    return replace(problem, mission=tuple(mission))


def with_ordered_task(draw: st.DrawFn, problem: Problem) -> Problem:
    """The problem's compound tasks ordered, and one more mission task: an ordered compound
    task of two or three of the mission's atomic types at one place."""
    tasks = [replace(t, ordered=True) if isinstance(t, CompoundTask) else t for t in problem.tasks]
    atomic = [t.name for t in tasks if isinstance(t, AtomicTask)]
    subtasks = tuple(draw(st.lists(st.sampled_from(atomic), min_size=2, max_size=3)))
    tasks.append(CompoundTask("ordered", subtasks, ordered=True))
    at = draw(st.sampled_from(problem.locations)).name
    task = MissionTask(f"m{len(problem.mission)}", "ordered", "compound_at", location=at)
    return replace(problem, tasks=tuple(tasks), mission=(*problem.mission, task))


TIME_SLACK = st.integers(-2, 10)
IDLE_SLACK = st.none() | st.integers(-1, 4)


def job_windows(
    draw: st.DrawFn, job: Job, closing: bool = True, slack: st.SearchStrategy[int] = TIME_SLACK
) -> Job:
    """The job with about one instance in three in a time window (spec §7) that opens at 0 to
    12 and closes `slack` after the instance ends in the earliest schedule (with the windows
    open till then), or with `closing` False never."""
    opens = {i: draw(st.integers(0, 12)) for i in job.instances if draw(st.integers(0, 2)) == 0}
    job = replace(job, windows={i: (t, 10**6) for i, t in opens.items()})
    if not closing:
        return job
    ends: dict[str, int] = {}
    loose = earliest_schedule(replace(job, time_available=10**6, max_idle=None))
    for steps in loose.steps.values():
        for inst, _, _, _, end in steps:
            ends[inst] = max(end, ends.get(inst, 0))
    windows = {i: (t, max(ends.get(i, t) + draw(slack), t + 1)) for i, t in opens.items()}
    return replace(job, windows=windows)


def near_limits(
    draw: st.DrawFn,
    job: Job,
    time_slack: st.SearchStrategy[int] = TIME_SLACK,
    idle_slack: st.SearchStrategy[int | None] = IDLE_SLACK,
) -> Job:
    """The job with a time available and a max idle (None: none) drawn around the end and
    the most idle of a robot of its earliest schedule (`kanoa`'s, an estimate under
    `kanoa-2022`): mostly just enough, often exactly, sometimes a little short."""
    loose = earliest_schedule(replace(job, time_available=10**6, max_idle=None))
    most_idle = max((loose.idle_of(r.robot) for r in job.robots), default=0)
    idle = draw(idle_slack)
    return replace(
        job,
        time_available=max(loose.makespan + draw(time_slack), 1),
        max_idle=None if idle is None else max(most_idle + idle, 0),
    )


# ---- oracle against validator on random problems


@st.composite
def schedule_problems(draw: st.DrawFn) -> Problem:
    """Problems with the allocation rules, whose robots wait for each other, some task times
    fractional and some mission tasks in time windows."""
    problem = draw(waiting_problems(max_robots=4, global_rules=True, areas=True))
    return checked(with_windows(draw, fractional_times(draw, problem)))


# 200 examples, nine in ten of which wait (300 of small problems waited in one in three)
@settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    problem=schedule_problems(),
    seed=st.integers(0, 10_000),
    max_idle=st.none() | st.integers(0, 6),
    no_limit=st.booleans(),
)
def test_oracle_plans_pass_the_validator(
    problem: Problem, seed: int, max_idle: int | None, no_limit: bool
) -> None:
    time_available = None if no_limit else problem.constraints.time_available
    problem = with_constraints(problem, max_idle=max_idle, time_available=time_available)
    mission = expand_mission(problem)
    try:
        alloc = allocations(problem, 1, seed)[0]
    except ProblemError:  # no allocation meets the rules
        assume(False)
    found = random_orders(mission, alloc, 1, seed)
    assume(found)
    orders = found[0]
    dist = distances(problem, needed_pairs(problem, mission.sites))
    robot_order = tuple(r.name for r in problem.robots)
    jobs = [
        make_job(problem, mission, dist, alloc, c, orders.restrict(c.robots), KANOA)
        for c in cluster_robots(mission, alloc, robot_order)
    ]
    schedules = [earliest_schedule(j) for j in jobs]
    # valid orders (acyclic by construction) never deadlock
    assert all(s.reason != "deadlock" for s in schedules)
    failure, idle, travel, feasible = oracle_objectives(jobs)
    plan = plan_from_schedule(problem, jobs, schedules)
    assert plan["feasible"] == feasible
    assert plan["objectives"]["idle"] == idle
    assert math.isclose(plan["objectives"]["travel"], travel)
    assert math.isclose(plan["objectives"]["failure_probability"], failure, abs_tol=1e-12)
    assert plan_violations(problem, plan, mission=mission, distances=dist) == []
    if not feasible:
        # infeasible only for the time limits, which the validator then finds
        claimed = {**plan, "feasible": True}
        broken = plan_violations(problem, claimed, mission=mission, distances=dist)
        assert broken
        limits = ("time available:", "max idle:", "window:")
        assert all(v.startswith(limits) for v in broken), broken
    # a start that is the robot's arrival is checked by any validator; a wait for a partner
    # or a predecessor is where oracle and validator compute something
    reached(idle > 0, "a robot waits")


@st.composite
def crossable_problems(draw: st.DrawFn) -> Problem:
    """Problems with an ordered compound task, half of them with a joint type and robots
    from different places: what shuffled orders can cross."""
    base = draw(st.one_of(small_problems(), waiting_problems(global_rules=True)))
    return checked(with_ordered_task(draw, base))


@settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(problem=crossable_problems(), seed=st.integers(0, 10_000), cross=st.booleans())
def test_deadlock_iff_the_orders_have_a_cycle(problem: Problem, seed: int, cross: bool) -> None:
    """Shuffled (often invalid) orders: the oracle deadlocks exactly when robot sequences plus
    ordering constraints have a cycle, i.e. no global order of the instances exists. With
    `cross`, one ordered pair or two shared joint instances are put in crossing order (few
    shuffles cross on their own)."""
    mission = expand_mission(problem)
    try:
        alloc = allocations(problem, 1, seed)[0]
    except ProblemError:
        assume(False)
    rng = random.Random(seed)
    orders = {}
    for r, mine in alloc.tasks.items():
        seq = list(mine)
        rng.shuffle(seq)
        orders[r] = seq
    if cross:
        crossing(orders, mission, rng)
    dist = distances(problem, needed_pairs(problem, mission.sites))
    cluster = Cluster(tuple(orders), tuple(i for i, _ in alloc.robots))
    job = make_job(problem, mission, dist, alloc, cluster, Orders.of_mapping(orders), KANOA)
    graph = graphlib.TopologicalSorter()
    for seq in orders.values():
        for a, b in itertools.pairwise(seq):
            graph.add(b, a)
    for x, ps in mission.predecessors.items():
        graph.add(x, *ps)
    try:
        graph.prepare()
        cyclic = False
    except graphlib.CycleError:
        cyclic = True
    schedule = earliest_schedule(job)
    assert (schedule.reason == "deadlock") == cyclic
    reached(cyclic, "a cycle")  # acyclic shuffles are the common case
    if not cyclic:
        assert violations_of(problem, mission, dist, job, schedule) == []


def crossing(orders: dict[str, list[str]], mission: Mission, rng: random.Random) -> None:
    """Put, in place, one instance of a robot's order before its predecessor, or two joint
    instances in the other robot's order opposite to the first's: a cycle (if the orders do
    neither, nothing)."""
    swaps = []  # (robot, instance, instance) to swap in its order
    for r, seq in orders.items():
        at = {x: k for k, x in enumerate(seq)}
        swaps += [
            (r, p, x) for x in seq for p in mission.predecessors[x] if at.get(p, len(seq)) < at[x]
        ]
    for (_, seq), (q, other) in itertools.permutations(orders.items(), 2):
        shared = [x for x in seq if x in other]
        swaps += [
            (q, a, b)
            for a, b in itertools.combinations(shared, 2)
            if other.index(a) < other.index(b)
        ]
    if swaps:
        r, a, b = rng.choice(swaps)
        seq = orders[r]
        i, j = seq.index(a), seq.index(b)
        seq[i], seq[j] = seq[j], seq[i]


def violations_of(
    problem: Problem, mission: Mission, dist: Distances, job: Job, schedule: object
) -> list[str]:
    """The validator on the oracle's plan, ignoring the consecutive rule (shuffled orders break
    it) and the time limits (an honest infeasible plan reports none)."""
    plan = plan_from_schedule(problem, [job], [schedule])
    found = plan_violations(problem, plan, mission=mission, distances=dist)
    return [v for v in found if not v.startswith("consecutive:")]
