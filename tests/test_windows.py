"""Time windows (spec §7): the language, the earliest schedule, the models and the search.

The oracle (tests/oracle.py) and the plan validator (tests/plan_rules.py) read windows
straight from the spec; the compact PRISM model, the explicit generator, the blocked-idle
encoding and the earliest schedule must all agree with them on random jobs with random windows.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from branches import reached
from conftest import PROBLEMS, ROOT
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from jobs import jobs_of
from oracle import earliest_schedule as oracle_schedule
from plan_rules import plan_violations
from strategies import small_problems
from test_exhaustive import _same, allocatable, brute_force, random_plan_schedule, times_of

from kanoa.exact import TooManyCandidates, exact_front
from kanoa.language import parse
from kanoa.mdp import (
    Limits,
    build_mdp,
    check_cluster,
    check_explicit,
    diagnosis,
    evaluate,
    explicit_model,
    robot_ids,
    steps_from_path,
)
from kanoa.model import Problem, ProblemError, distances, expand_mission, needed_pairs
from kanoa.schedule import (
    KANOA,
    KANOA_2022,
    Job,
    all_allocations,
    check_supported,
    count_allocations,
    earliest_schedule,
)
from kanoa.search import Settings, search

PROBLEM = """ProblemSpecification {
WorldModel:
    base: (x 0 y 0)
    ward: (x 3 y 4)
TasksModel:
    serve: 1 robots needed
    lift: 2 robots needed
RobotsModel: robots:
    r1: at initial location base has velocity 1 can do (
        serve - time required: 2, success probability: 0.9,
        lift - time required: 1, success probability: 0.95)
    r2: at initial location base has velocity 1 can do (
        serve - time required: 3, success probability: 0.99,
        lift - time required: 1, success probability: 0.95)
Mission:
    m1: atomic task serve at ward WINDOW
    m2: atomic task lift at ward
time available: 40
}
"""


def windowed(window: str) -> Problem:
    return parse(PROBLEM.replace("WINDOW", window), "meal.mydsl")


def test_a_window_is_read_with_its_position() -> None:
    p = windowed("window [20, 30]")
    m1 = p.mission[0]
    assert m1.window == (20, 30)
    assert (m1.pos["window"].line, m1.pos["window.open"].token) == (16, "20")
    assert expand_mission(p).instance["m1"].window == (20, 30)
    assert windowed("").mission[0].window is None


@pytest.mark.parametrize(
    ("window", "message"),
    [
        ("window [-1, 30]", "meal.mydsl:16:43: window [-1, 30] of m1 opens before time 0"),
        (
            "window [30, 20]",
            "meal.mydsl:16:47: inverted window [30, 20] of m1: it closes before it opens",
        ),
        ("window [20, 20]", "meal.mydsl:16:47: empty window [20, 20] of m1: no task fits in it"),
        ("window [2.5, 20]", "meal.mydsl:16:43: expected an integer, got '2.5'"),
        ("window [2, ]", "meal.mydsl:16:46: unexpected ']'"),
    ],
)
def test_bad_windows_are_errors_at_their_token(window: str, message: str) -> None:
    with pytest.raises(ProblemError) as e:
        windowed(window)
    assert str(e.value).startswith(message), str(e.value)


def test_kanoa_2022_has_no_windows() -> None:
    with pytest.raises(
        ProblemError,
        match=r"meal.mydsl:16:35: window of m1: time windows need "
        "the kanoa semantics, not kanoa-2022",
    ):
        check_supported(windowed("window [20, 30]"), KANOA_2022)
    check_supported(windowed("window [20, 30]"), KANOA)
    check_supported(windowed(""), KANOA_2022)


def _one_plan(problem: Problem, orders: dict[str, tuple[str, ...]]):
    from kanoa.schedule import Allocation, Orders

    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    robots_of: dict[str, list[str]] = {}
    for r, seq in orders.items():
        for i in seq:
            robots_of.setdefault(i, []).append(r)
    allocation = Allocation(tuple((i, tuple(sorted(rs))) for i, rs in sorted(robots_of.items())))
    return (
        evaluate(problem, mission, table, allocation, Orders.of_mapping(orders), KANOA, plan=True),
        mission,
        table,
    )


def test_a_robot_that_arrives_early_waits_for_the_window_and_the_wait_is_idle() -> None:
    # r1 reaches the ward at 5 and serves m1 from 20 (the window opens), then lifts m2 with r2
    # (who arrived at 5 and waited); r2's idle 17 is the wait for r1
    ev, mission, _ = _one_plan(windowed("window [20, 30]"), {"r1": ("m1", "m2"), "r2": ("m2",)})
    assert ev.feasible
    steps = {r: [(s.instance, s.arrive, s.start, s.end) for s in seq] for r, seq in ev.plan.robots}
    assert steps == {"r1": [("m1", 5, 20, 22), ("m2", 22, 22, 23)], "r2": [("m2", 5, 22, 23)]}
    assert ev.objectives.idle == 15 + 17
    plan = ev.plan.to_json()
    assert plan_violations(windowed("window [20, 30]"), plan, mission=mission) == []
    # the validator sees a start before the window opens
    plan["robots"]["r1"][0]["start"], plan["robots"]["r1"][0]["end"] = 19, 21
    assert any(
        v == "window: r1 step 0 (m1) starts at 19 before 20"
        for v in plan_violations(windowed("window [20, 30]"), plan, mission=mission)
    )


def test_a_missed_window_is_diagnosed_by_name() -> None:
    # m2 first: r1 serves m1 from 6, ending 8 > 7
    p = windowed("window [0, 7]")
    ev, _, _ = _one_plan(p, {"r1": ("m2", "m1"), "r2": ("m2",)})
    assert not ev.feasible
    assert ev.reason == (
        "cluster r1, r2: window [0, 7] of m1 is missed (the earliest schedule ends it at 8)"
    )
    ev, _, _ = _one_plan(p, {"r1": ("m1", "m2"), "r2": ("m2",)})
    assert ev.feasible and ev.objectives.idle == 2


# ---- random jobs with random windows: every model and the schedule against the oracle


def fractional_times(draw: st.DrawFn, problem: Problem) -> Problem:
    """Half the task times made fractional (2 -> 2.5): a duration is the time rounded up."""
    robots = tuple(
        dataclasses.replace(
            r,
            capabilities=tuple(
                dataclasses.replace(c, time=c.time + 0.5) if draw(st.booleans()) else c
                for c in r.capabilities
            ),
        )
        for r in problem.robots
    )
    return dataclasses.replace(problem, robots=robots)


@st.composite
def windowed_jobs(draw: st.DrawFn) -> Job:
    """A cluster job of a random plan with windows on some of its instances (always the
    first), placed by the job's earliest schedule without windows so that most make a robot
    wait or are missed (windows anywhere, in a time available anywhere, changed nothing in
    two jobs in five): most open from 3 before to 6 after the instance starts there (mostly
    after: a wait), and the time available is from 3 below to 20 above that schedule's end."""
    problem = draw(small_problems(max_robots=3, max_mission=3, global_rules=False, areas=False))
    jobs = jobs_of(fractional_times(draw, problem), draw(st.integers(0, 100)))
    job = jobs[draw(st.integers(0, len(jobs) - 1))]
    unwindowed = times_of([oracle_schedule(job)])
    windows = {}
    for k, inst in enumerate(job.instances):
        if k == 0 or draw(st.booleans()):
            # the rare case at 7: hypothesis draws an integer's least value far more often
            if inst in unwindowed and draw(st.integers(0, 7)) < 7:
                shift = draw(st.sampled_from([1, 2, 4, 6, -1, -3]))  # 1 the most often
                opens = max(0, unwindowed[inst][0] + shift)
            else:
                opens = draw(st.integers(0, 15))
            windows[inst] = (opens, opens + draw(st.integers(1, 20)))
    ends = max((end for _, end in unwindowed.values()), default=0)
    return dataclasses.replace(
        job,
        windows=windows,
        time_available=max(1, ends + draw(st.integers(-3, 20))),
        max_idle=draw(st.one_of(st.none(), st.integers(0, 12))),
    )


def _values(r) -> tuple:
    return (
        round(r.feasible, 9),
        round(r.success, 9),
        None if r.idle is None else round(r.idle, 6),
        None if r.travel is None else round(r.travel, 6),
    )


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(windowed_jobs())
def test_every_model_of_a_windowed_job_says_what_the_oracle_says(job: Job) -> None:
    oracle = oracle_schedule(job)
    compact = build_mdp(job)
    p = check_cluster(compact.text, state_bound=compact.state_bound, scheduler=True)
    e = check_explicit(explicit_model(job), scheduler=list(robot_ids(job).values()))
    assert (p.states, p.transitions, p.choices) == (e.states, e.transitions, e.choices)
    assert _values(p) == _values(e)
    assert (p.feasible == 1.0) == oracle.feasible, (oracle, compact.text)
    assert math.isclose(p.success, oracle.success if oracle.feasible else 0.0, abs_tol=1e-9)
    schedule = earliest_schedule(job)
    if schedule is not None:
        got = {r: tuple((t.arrive, t.start, t.end) for t in ts) for r, ts in schedule.items()}
        want = {r: tuple(x[2:] for x in ts) for r, ts in oracle.steps.items()}
        assert got == want
    if oracle.feasible:
        assert math.isclose(p.idle, oracle.idle, abs_tol=1e-6)
        assert math.isclose(p.travel, oracle.travel, abs_tol=1e-6)
        plan = steps_from_path(job, p.path)
        assert {r: tuple((s.arrive, s.start, s.end) for s in ts) for r, ts in plan.items()} == {
            r: tuple(x[2:] for x in ts) for r, ts in oracle.steps.items()
        }
    else:
        assert diagnosis(job).excess > 0
    steps = sum(len(r.steps) for r in job.robots)
    if steps <= 5:  # the blocked-idle encoding interleaves freely: small jobs only
        blocked = build_mdp(job, variant="blocked")
        b = check_cluster(blocked.text, max_states=2_000_000)
        assert b.status == "ok", b.message
        assert _values(b) == _values(p), blocked.text
    event(f"windows: {len(job.windows)}; {'feasible' if oracle.feasible else oracle.reason}")
    # a window that changes nothing (open at 0, closing late) checks nothing about windows
    unwindowed = oracle_schedule(dataclasses.replace(job, windows={}))
    binds = (unwindowed.feasible, unwindowed.reason, unwindowed.steps) != (
        oracle.feasible,
        oracle.reason,
        oracle.steps,
    )
    reached(binds, "a window that changes the schedule")


@st.composite
def in_time(
    draw: st.DrawFn,
    problems: st.SearchStrategy[Problem],
    times: st.SearchStrategy[int],
    idles: st.SearchStrategy[int | None],
) -> Problem:
    """A problem of `problems` with fractional task times, its global rules dropped where they
    leave no allocation, and a time available and max idle of `times` and `idles`, raised in
    most problems to a random plan's end and most idle of a robot so that some plan is in time
    (drawn alone, one problem in four to two in five had no plan)."""
    problem = allocatable(fractional_times(draw, draw(problems)))
    time, max_idle = draw(times), draw(idles)
    plan = random_plan_schedule(problem, draw(st.integers(0, 100)))
    # the rare case at 7: hypothesis draws an integer's least value far more often
    if plan is not None and draw(st.integers(0, 7)) < 7:
        ends, most_idle = max(end for _, end in plan[0].values()), plan[1]
        time = max(time, ends)
        max_idle = None if max_idle is None else max(max_idle, most_idle)
    c = dataclasses.replace(problem.constraints, time_available=time, max_idle=max_idle)
    return dataclasses.replace(problem, constraints=c)


@st.composite
def windowed_problems(draw: st.DrawFn) -> Problem:
    """small_problems with fractional task times and windows on some mission tasks (always the
    first). In most problems they are placed around a random plan's earliest
    schedule, opening up to 6 before its first instance starts and closing up to 10 after its
    last one ends, and the time available and max idle are at least that plan's: the front is
    not empty (windows anywhere left one in three empty) and the windows still cut other plans
    away. Global rules that leave no allocation at all are dropped."""
    problem = fractional_times(draw, draw(small_problems(max_robots=3, max_mission=2, areas=False)))
    problem = allocatable(problem)
    plan = random_plan_schedule(problem, draw(st.integers(0, 100)))
    around = plan is not None and draw(st.integers(0, 7)) < 7  # (hypothesis favours 0)
    times, most_idle = plan if plan is not None else ({}, 0)
    mission = []
    for k, m in enumerate(problem.mission):
        if k == 0 or draw(st.booleans()):
            if around:
                mine = [t for i, t in times.items() if i == m.name or i.startswith(f"{m.name}/")]
                opens = max(0, min(start for start, _ in mine) - draw(st.integers(0, 6)))
                closes = max(opens + 1, max(end for _, end in mine)) + draw(st.integers(0, 10))
                m = dataclasses.replace(m, window=(opens, closes))
            else:
                opens = draw(st.integers(0, 10))
                m = dataclasses.replace(m, window=(opens, opens + draw(st.integers(4, 30))))
        mission.append(m)
    time_available = draw(st.integers(15, 60))
    max_idle = draw(st.one_of(st.none(), st.integers(0, 10)))
    if around:  # that plan in time
        time_available = max(time_available, max(end for _, end in times.values()))
        max_idle = None if max_idle is None else max(max_idle, most_idle)
    c = dataclasses.replace(problem.constraints, time_available=time_available, max_idle=max_idle)
    return dataclasses.replace(problem, mission=tuple(mission), constraints=c)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(windowed_problems(), st.integers(1, 3))
def test_the_search_finds_the_exact_front_of_tiny_windowed_problems(
    problem: Problem, seed: int
) -> None:
    assume(count_allocations(problem) > 0)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        exact = exact_front(problem, mission, table, KANOA, max_candidates=3_000)
    except TooManyCandidates:
        event("too many candidates")
        reached(False, "a non-empty front")
        return
    found = search(problem, mission, table, KANOA, Settings(seed=seed, population=16))
    vectors, want = [c.vector for c in found.front], [x.vector for x in exact.points]
    # a search is no exact method: one draw in some thousands (seed 2 of a three-robot job
    # with a window) ends at idle 12 where 10 is possible. What must hold every time: nothing
    # it finds is beyond the exact front, and every plan keeps the rules; that it finds the
    # whole front is its branch, which most examples must reach
    beyond = [v for v in vectors if not any(_weakly_dominates(w, v) for w in want)]
    assert not beyond, (vectors, want)
    for c in found.front:
        ev = evaluate(
            problem, mission, table, c.allocation, c.orders, KANOA, plan=True, limits=Limits()
        )
        assert plan_violations(problem, ev.plan.to_json(), mission=mission) == []
    event(f"{len(exact.points)} exact points; all found: {_same(vectors, want)}")
    reached(bool(want) and _same(vectors, want), "a non-empty exact front, all of it found")


def _weakly_dominates(w: tuple[float, ...], v: tuple[float, ...]) -> bool:
    """w is no worse than v in each objective, within spec §9's tolerances."""
    return all(a <= b + tol for a, b, tol in zip(w, v, (1e-9, 1e-6, 1e-6), strict=True))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(windowed_problems())
def test_the_exact_front_of_windowed_problems_is_the_brute_forces(problem: Problem) -> None:
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        exact = exact_front(problem, mission, table, KANOA, max_candidates=2_000)
    except TooManyCandidates:
        event("too many candidates")
        reached(False, "a non-empty front")
        return
    orders = sum(
        math.prod(math.factorial(len(t)) for t in a.tasks.values())
        for a in all_allocations(problem)
    )
    assume(orders <= 20_000)  # the brute force tries every permutation of every robot's list
    assert _same([x.vector for x in exact.points], brute_force(problem, KANOA))
    event(f"{len(exact.points)} exact points")
    reached(bool(exact.points), "a non-empty front")


def test_a_windowed_problem_is_recorded_and_read_back() -> None:
    from runner.record.messages import problem_from_json, problem_message
    from runner.record.topics import fast_valid

    p = windowed("window [20, 30]")
    message = problem_message(p)
    assert fast_valid("/problem", message)
    assert message["problem"]["mission"][0]["window"] == [20, 30]
    assert "window" not in message["problem"]["mission"][1]  # none: the message as before
    assert problem_from_json(message["problem"]) == p
    message["problem"]["mission"][0]["window"] = [20]
    assert not fast_valid("/problem", message)


def test_evaluate_draws_the_windows_of_the_lunch_plan(tmp_path) -> None:
    import contextlib
    import io
    import json

    from runner.cli import main

    out = tmp_path / "ev"
    with contextlib.redirect_stdout(io.StringIO()) as said:
        code = main(
            [
                "evaluate",
                str(PROBLEMS / "hospital-meals.mydsl"),
                str(ROOT / "sweeps" / "orders" / "hospital-meals.yaml"),
                "--out",
                str(out),
            ]
        )
    assert code == 0
    assert "failure probability 0.435773288, idle 8, travel 109" in said.getvalue()
    assert (out / "gantt.png").stat().st_size > 0
    plan = json.loads((out / "plan.json").read_text())
    # the movers wait for lunch at 40 (r2 arrives at room 4 at 36)
    assert [(s["instance"], s["arrive"], s["start"]) for s in plan["robots"]["r2"]][1] == (
        "m8",
        36,
        40,
    )


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_lone_robot_goes_elsewhere_rather_than_wait_for_a_window(seed: int) -> None:
    """Jobs at the robots' start whose window opens at 9 (one that only r0 can do) and jobs 9
    away: waiting for the window and going then (idle 9, travel 9), or r0 doing everything,
    going first and coming back when the window is open (idle 0, travel 18), are the exact
    front. For a lone robot only windows make it wait, and the search finds both (it found
    only the first, before reorders of a lone robot's route counted waiting; hypothesis)."""
    text = """ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
    b : (x 0.0 y 9.0)
TasksModel:
    wipe : 1 robots needed
    check : 1 robots needed
    three : subtasks [wipe, check, wipe] ordered: false consecutive: false
    two : subtasks [wipe, wipe] ordered: false consecutive: false
RobotsModel:
  robots:
    r0: at initial location a has velocity 1.0
        can do (wipe - time required: 0.0, success probability: 0.8,
                check - time required: 2.0, success probability: 0.9)
    r1: at initial location a has velocity 1.0
        can do (wipe - time required: 0.0, success probability: 0.8)
    r2: at initial location a has velocity 1.0
        can do (wipe - time required: 0.0, success probability: 0.8)
Mission:
    early: compound task three at a window [9, 20]
    far: compound task two at b
    time available: 20
}"""
    problem = parse(text, "lone.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    exact = exact_front(problem, mission, table, KANOA)
    assert [x.vector[1:] for x in exact.points] == [(0.0, 18.0), (9.0, 9.0)]
    found = search(problem, mission, table, KANOA, Settings(seed=seed, population=16))
    assert _same([c.vector for c in found.front], [x.vector for x in exact.points])
