"""Cluster MDPs under the kanoa semantics: figures, reductions, the independent oracle."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest
import stormpy
from branches import reached
from hypothesis import HealthCheck, assume, event, given, reject, settings
from hypothesis import strategies as st
from jobs import jobs_of
from oracle import earliest_schedule, oracle_objectives, plan_from_schedule
from plan_rules import plan_violations
from storm_warnings import assert_storm_reads_cleanly
from strategies import small_problems
from test_explicit import interacts
from test_oracle import (
    IDLE_SLACK,
    fractional_times,
    job_windows,
    near_limits,
    waiting_problems,
)

from kanoa.language import parse, parse_file
from kanoa.mdp import (
    NAMING,
    NAMING_2022,
    PROPERTIES,
    VARIANTS,
    build_mdp,
    check_cluster,
    check_job,
    cluster_jobs,
    evaluate,
    identifiers,
    prism_ids,
    robot_ids,
)
from kanoa.model import Problem, ProblemError, distances, expand_mission, needed_pairs
from kanoa.schedule import (
    KANOA,
    KANOA_2022,
    Allocation,
    Job,
    Orders,
    RobotSteps,
    allocations,
    cluster_robots,
    make_job,
    random_orders,
)

R3 = ("m3/0", "m3/1/0", "m3/1/1", "m4/0", "m4/1/0", "m4/1/1")
R4 = ("m6/0", "m6/1/0", "m6/1/1", "m5/0", "m5/1/0", "m5/1/1")

NO_LIMIT = 3600.0  # seconds: a check's time limit that only a hang reaches


def hospital_jobs(hospital_file, orders: dict[str, tuple[str, ...]]) -> list[Job]:
    p = parse_file(hospital_file)
    m = expand_mission(p)
    d = distances(p, needed_pairs(p, m.sites))
    robots_of: dict[str, list[str]] = {}
    for r, seq in orders.items():
        for i in seq:
            robots_of.setdefault(i, []).append(r)
    a = Allocation(tuple((i.id, tuple(sorted(robots_of[i.id]))) for i in m.instances))
    o = Orders.of_mapping(orders)
    return [
        make_job(p, m, d, a, c, o.restrict(c.robots), KANOA)
        for c in cluster_robots(m, a, tuple(r.name for r in p.robots))
    ]


Values = tuple[float, float, float | None, float | None]
MAX_STATES = 5_000_000


def values(job: Job, variant: str) -> Values:
    found = values_within(job, variant)
    assert found is not None, f"the {variant} model of {job} has over {MAX_STATES} states"
    return found


def values_within(job: Job, variant: str) -> Values | None:
    """Storm's values of `job`'s model, or None when it has more than MAX_STATES states."""
    model = build_mdp(job, variant=variant)
    # no time limit that matters: on a busy machine (load 6) the unreduced model of a drawn job
    # took over the default 60 s
    r = check_cluster(
        model.text, state_bound=model.state_bound, max_states=MAX_STATES, time_limit=NO_LIMIT
    )
    if r.status == "limit":
        return None
    assert r.status == "ok", r.message
    return (round(r.feasible, 9), round(r.success, 9), _round(r.idle), _round(r.travel))


def _round(x: float | None) -> float | None:
    return None if x is None else round(x, 6)


def test_hospital_figures_of_the_issue(hospital_file) -> None:
    jobs = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    movers, r3, r4 = jobs
    assert [r.robot for r in movers.robots] == ["r1", "r2"]
    f, s, idle, travel = values(movers, "compact")
    assert (f, idle, travel) == (1.0, 1.0, 33.0)
    assert math.isclose(s, 0.9**4)
    cleaners = [values(j, "compact") for j in (r3, r4)]
    assert sum(c[2] for c in cleaners) == 0 and sum(c[3] for c in cleaners) == 24
    # the unreduced and blocked-idle models agree on the movers
    assert values(movers, "full") == values(movers, "blocked") == (f, s, idle, travel)


def test_compact_models_grow_with_steps_not_their_product(hospital_file) -> None:
    everything = {
        "r1": ("m1", "m2"),
        "r2": ("m1", "m2"),
        "r3": R3[:3] + R4[:3],
        "r4": R3[3:],
        "r5": R4[3:],
    }
    sizes = []
    for job in hospital_jobs(hospital_file, everything):
        model = build_mdp(job)
        r = check_cluster(model.text, state_bound=model.state_bound, time_limit=NO_LIMIT)
        steps = sum(len(x.steps) for x in job.robots)
        assert r.states <= model.state_bound <= 2 * (steps + 2)
        sizes.append(r.states)
    assert max(sizes) < 40


@st.composite
def limited_jobs(
    draw: st.DrawFn,
    max_mission: int = 4,
    windows: bool = False,
    idle_slack: st.SearchStrategy[int | None] = IDLE_SLACK,
) -> list[Job]:
    """The jobs of a problem whose robots wait for each other (with `windows`, some
    instances in time windows), each with a time available and a max idle near its earliest
    schedule's: mostly just enough, often exactly, sometimes a little short."""
    problem = draw(waiting_problems(max_mission=max_mission))
    jobs = jobs_of(problem, draw(st.integers(0, 100)))
    if windows:
        jobs = [job_windows(draw, job) for job in jobs]
    return [near_limits(draw, job, idle_slack=idle_slack) for job in jobs]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(limited_jobs(max_mission=3, idle_slack=st.none() | st.integers(0, 4)))
def test_reduction_1_blocked_idle_equals_unreduced(jobs: list[Job]) -> None:
    """Under a max idle that the earliest schedule keeps (a shorter one makes both models
    infeasible alike) and a time available near its end."""
    blocked = False
    for job in jobs:
        steps = sum(len(r.steps) for r in job.robots)
        # the unreduced model grows exponentially with the steps that can run side by side:
        # past 8 steps Storm can need most of its time limit on a loaded machine
        event(f"steps: {'9+' if steps > 8 else steps}")
        if steps > 8:
            continue
        found = values(job, "blocked")
        assert found == values(job, "full"), build_mdp(job, variant="full").text
        blocked |= found[0] == 1.0 and _waits(job)
    # the reduction takes away idling where a robot is not blocked: only a robot that is
    # blocked some time (waits for a partner or a predecessor) tells it from the full model,
    # and only in a feasible job can the blocked model lose a schedule
    reached(blocked, "a feasible job where a robot is blocked")


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(limited_jobs(windows=True))
def test_reduction_2_compact_equals_blocked_and_the_oracle(jobs: list[Job]) -> None:
    waits = False
    for job in jobs:
        compact = values(job, "compact")
        # the blocked model, unreduced, of one random job in thousands has 21 million states:
        # that job is compared with the oracle only
        blocked = values_within(job, "blocked")
        assert blocked is None or compact == blocked
        oracle = earliest_schedule(job)
        assert (compact[0] == 1.0) == oracle.feasible, oracle
        # success: the schedule's product of step successes when feasible; when not, no
        # path reaches the end within the limits, and Storm's probability is 0
        expected = oracle.success if oracle.feasible else 0.0
        assert math.isclose(compact[1], expected, abs_tol=1e-9), (compact, oracle)
        event("feasible" if oracle.feasible else "infeasible (success 0)")
        if oracle.feasible:
            assert compact[2] == oracle.idle and math.isclose(
                compact[3], oracle.travel, abs_tol=1e-6
            )
        waits |= oracle.feasible and oracle.idle > 0
    # the compact model computes a start as the latest arrival, predecessor end or window
    # opening: a robot that never waits makes every start its arrival; idle and travel are
    # compared only when feasible
    reached(waits, "a feasible job where a robot waits")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(waiting_problems(max_robots=4), st.integers(0, 100), st.integers(0, 6))
def test_storm_agrees_with_the_earliest_schedule_under_tight_limits(
    problem: Problem, seed: int, max_idle: int
) -> None:
    waits = False
    for job in jobs_of(problem, seed):
        oracle = earliest_schedule(dataclasses.replace(job, time_available=10**6))
        waits |= oracle.idle > 0
        # squeeze the time to just around the earliest makespan, and bound idle
        for limit in {oracle.makespan - 1, oracle.makespan, oracle.makespan + 1}:
            tight = dataclasses.replace(job, time_available=max(limit, 0), max_idle=max_idle)
            expected = earliest_schedule(tight)
            f, s, idle, travel = values(tight, "compact")
            assert (f == 1.0) == expected.feasible, (limit, max_idle, expected)
            if expected.feasible:
                assert idle == expected.idle and math.isclose(s, expected.success, abs_tol=1e-9)
                assert math.isclose(travel, expected.travel, abs_tol=1e-6)
    # the time limit is squeezed in every example; the max idle can bind only where some
    # robot waits
    reached(waits, "a robot waits")


def _waits(job: Job) -> bool:
    """Some robot of the job's earliest schedule (time limits lifted) waits."""
    return earliest_schedule(dataclasses.replace(job, time_available=10**6, max_idle=None)).idle > 0


def _tight(problem: Problem, time: int, max_idle: int | None = None) -> Problem:
    c = dataclasses.replace(problem.constraints, time_available=time, max_idle=max_idle)
    return dataclasses.replace(problem, constraints=c)


def test_plan_follows_the_min_idle_policy(hospital_file) -> None:
    jobs = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    from kanoa.mdp import steps_from_path

    movers = check_job(jobs[0], plan=True)
    steps = steps_from_path(jobs[0], movers.result.path)
    assert [(s.instance, s.arrive, s.start, s.end) for s in steps["r1"]] == [
        ("m1", 11, 12, 22),
        ("m2", 27, 27, 37),
    ]
    assert [(s.instance, s.arrive, s.start, s.end) for s in steps["r2"]] == [
        ("m1", 12, 12, 22),
        ("m2", 27, 27, 37),
    ]


def test_limits_give_a_result_not_a_dead_process(hospital_file) -> None:
    (_, r3, _) = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    full = build_mdp(r3, variant="full")  # about 3e5 states
    capped = check_cluster(full.text, max_states=1000)
    assert capped.status == "limit" and "states" in capped.message
    timed = check_cluster(full.text, max_states=10**7, time_limit=0.05)
    # Storm's alarm has 1 s granularity: the check may finish first; then its values are the
    # unlimited check's, else it says which limit stopped it
    if timed.status == "ok":
        whole = check_cluster(full.text, max_states=10**7)
        assert (timed.feasible, timed.success, timed.idle, timed.travel) == (
            whole.feasible,
            whole.success,
            whole.idle,
            whole.travel,
        )
    else:
        assert (timed.status, timed.message) == ("limit", "time limit of 0.05 s reached")
    broken = check_cluster("mdp\nmodule m x : [0..1]; endmodule\n", state_bound=10)
    assert broken.status == "error" and broken.message


@pytest.mark.parametrize("variant", ["compact", "blocked", "full"])
def test_models_parse_without_warnings_and_reload_from_disk(
    hospital_file, tmp_path, variant
) -> None:
    jobs = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    texts = [
        build_mdp(job, variant=variant).text
        for k, job in enumerate(jobs)
        if not (variant == "full" and k > 0)  # unreduced cleaner models take seconds
    ]
    assert_storm_reads_cleanly(tmp_path, texts)


# ---- sizes as Storm reports them


def test_sizes_are_storms_own(hospital_file, tmp_path) -> None:
    (movers, _, _) = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    for variant in VARIANTS:
        text = build_mdp(movers, variant=variant).text
        r = check_cluster(text, max_states=10**6)
        path = tmp_path / f"{variant}.prism"
        path.write_text(text)
        program = stormpy.parse_prism_program(str(path))
        model = stormpy.build_model(
            program, stormpy.parse_properties(";".join(PROPERTIES.values()), program)
        )
        assert (r.states, r.transitions, r.choices) == (
            model.nr_states,
            model.nr_transitions,
            model.nr_choices,
        )
        assert r.transitions >= r.choices >= r.states > 0
        if variant == "compact":  # one path and its failed twin: one choice per state
            assert r.choices == r.states
        else:
            assert r.choices > r.states


# ---- the paper's success property


def test_the_papers_success_property_runs_on_our_models(hospital_file, tmp_path) -> None:
    jobs = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    for k, job in enumerate(jobs):
        for variant in ("compact", "blocked", "full") if k == 0 else ("compact", "blocked"):
            text = build_mdp(job, variant=variant).text
            path = tmp_path / "model.prism"
            path.write_text(text)
            program = stormpy.parse_prism_program(str(path))
            (prop,) = stormpy.parse_properties('Pmin=? [G "success"]', program)
            model = stormpy.build_model(program, [prop])
            always = stormpy.model_checking(model, prop).get_value(model.initial_states[0])
            expected = math.prod(s.success for r in job.robots for s in r.steps)
            assert math.isclose(always, expected, abs_tol=1e-9), (k, variant)
            assert math.isclose(values(job, variant)[1], expected, abs_tol=1e-9)


# ---- PRISM names: clashing and reserved names still give models Storm reads

CLASHING = """\
ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
    b : (x 3.0 y 4.0)
TasksModel:
    t1 : 1 robots needed
    t2 : 2 robots needed
    c : subtasks [t1, t1] ordered: true
RobotsModel:
  robots:
    ROBOT1: at initial location a has velocity 1.0
        can do (t1 - time required: 1.0, success probability: 0.9,
                t2 - time required: 2.0, success probability: 0.8)
    ROBOT2: at initial location b has velocity 2.0
        can do (t1 - time required: 3.0, success probability: 0.7,
                t2 - time required: 1.0, success probability: 0.95)
    ROBOT3: at initial location a has velocity 1.0
        can do (t1 - time required: 2.0, success probability: 0.99)
Mission:
    M1: compound task c at b
    M2: atomic task t1 at a
    M3: atomic task t2 at b
    M4: atomic task t1 at b
    time available: 14
}
"""
# `min` and `outcome` clash with a keyword and a module; instance `m3/0` of `m3` and the
# mission task `m3_0` are both `m3_0`; robot `end_x`'s clock `end_x_t` is the end variable
# of instance `x_t`; `done` and `TT` are fixed names of the two encodings.
NASTY = {
    "ROBOT1": "min",
    "ROBOT2": "outcome",
    "ROBOT3": "end_x",
    "M1": "m3",
    "M2": "m3_0",
    "M3": "x_t",
    "M4": '"TT"',
}
PLAIN = {"ROBOT1": "ra", "ROBOT2": "rb", "ROBOT3": "rc", "M1": "ma", "M2": "mb", "M3": "mc"}
PLAIN["M4"] = "md"


def _named(names: dict[str, str]) -> Problem:
    text = CLASHING
    for key, name in names.items():
        text = text.replace(key, name)
    return parse(text, "clashing.mydsl")


def _renamed(names: dict[str, str], key: str) -> str:
    """A robot or instance id of the PLAIN problem under other names."""
    head, *rest = key.split("/")
    back = {v: k for k, v in PLAIN.items()}
    return "/".join([names[back[head]].strip('"'), *rest])


@pytest.mark.parametrize("semantics", [KANOA, KANOA_2022], ids=lambda s: s.name)
def test_clashing_and_reserved_names_give_models_storm_reads(semantics, tmp_path) -> None:
    plain, nasty = _named(PLAIN), _named(NASTY)
    texts, paths = [], 0
    for seed in range(3):
        mission = expand_mission(plain)
        table = distances(plain, needed_pairs(plain, mission.sites))
        a = allocations(plain, 1, seed=seed)[0]
        o = random_orders(mission, a, 1, seed=seed)[0]
        # the very same allocation and orders under the nasty names
        a2 = Allocation(
            tuple((_renamed(NASTY, i), tuple(_renamed(NASTY, r) for r in rs)) for i, rs in a.robots)
        )
        o2 = Orders.of_mapping(
            {_renamed(NASTY, r): [_renamed(NASTY, i) for i in seq] for r, seq in o.sequences}
        )
        m2 = expand_mission(nasty)
        t2 = distances(nasty, needed_pairs(nasty, m2.sites))
        jobs = cluster_jobs(plain, mission, table, a, o, semantics)
        jobs2 = cluster_jobs(nasty, m2, t2, a2, o2, semantics)
        assert len(jobs) == len(jobs2)
        for job, job2 in zip(jobs, jobs2, strict=True):
            for reduced in (True, False):
                model, model2 = build_mdp(job, reduced=reduced), build_mdp(job2, reduced=reduced)
                texts.append(model2.text)
                r = check_cluster(model.text, state_bound=model.state_bound)
                r2 = check_cluster(model2.text, state_bound=model2.state_bound)
                assert r.status == r2.status == "ok", r2.message
                assert (r.feasible, r.idle, r.travel) == (r2.feasible, r2.idle, r2.travel)
                assert math.isclose(r.success, r2.success, abs_tol=1e-12)
                assert (r.states, r.transitions) == (r2.states, r2.transitions)
        # plans read the policy's path by the model's own (possibly indexed) names
        e, e2 = (
            evaluate(plain, mission, table, a, o, semantics, plan=True),
            evaluate(nasty, m2, t2, a2, o2, semantics, plan=True),
        )
        assert e.feasible == e2.feasible and e.objectives == e2.objectives
        if e.feasible:
            steps = [[(s.instance, s.start, s.end) for s in seq] for _, seq in e.plan.robots]
            steps2 = [[(s.instance, s.start, s.end) for s in seq] for _, seq in e2.plan.robots]
            assert [[t[1:] for t in x] for x in steps] == [[t[1:] for t in x] for x in steps2]
        for job2 in jobs2:
            # the policy's path names each robot's order and clock by `robot_ids` (for plans)
            path = check_cluster(build_mdp(job2).text, scheduler=True).path  # () if infeasible
            for rid in robot_ids(job2).values() if path else ():
                assert {f"{rid}_order", f"{rid}_t"} <= set(path[0][1]), path[0][1]
                paths += 1
    assert any("ids carry indices" in t for t in texts) and paths > 0
    assert_storm_reads_cleanly(tmp_path, texts)


NASTY_POOL = ["min", "outcome", "done", "failed", "finish", "TT", "maxIdle", "some_safe"]
NASTY_POOL += ["end_x", "x_t", "t", "m_1", "m/1", "R0_a", "I0_a", "a", "a_b", "b_c", "R0", "I1"]
NASTY_NAMES = st.one_of(st.sampled_from(NASTY_POOL), st.text("aRI01t_/", min_size=1, max_size=4))


@st.composite
def nasty_names(draw: st.DrawFn) -> list[str]:
    """40 distinct names, the first three for robots: half the time the first robot's is one
    that clashes whatever the others are (a keyword, a fixed name of one of the encodings)."""
    names = draw(st.lists(NASTY_NAMES, min_size=40, max_size=40, unique=True))
    if draw(st.booleans()):
        first = draw(st.sampled_from(NASTY_POOL[:7]))
        names = [first, *(n for n in names if n != first)][:40]
    return names


def _rename(job: Job, robots: list[str], instances: list[str]) -> Job:
    r_map = dict(zip([r.robot for r in job.robots], robots, strict=False))
    i_map = dict(zip(job.instances, instances, strict=False))
    return dataclasses.replace(
        job,
        robots=tuple(
            RobotSteps(
                r_map[r.robot],
                r.start,
                tuple(dataclasses.replace(s, instance=i_map[s.instance]) for s in r.steps),
            )
            for r in job.robots
        ),
        predecessors={
            i_map[i]: frozenset(map(i_map.get, ps)) for i, ps in job.predecessors.items()
        },
        partners={i_map[i]: tuple(map(r_map.get, rs)) for i, rs in job.partners.items()},
    )


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    small_problems(max_robots=3, global_rules=False, areas=False),
    st.integers(0, 100),
    nasty_names(),
)
def test_any_names_give_the_same_models_up_to_ids(
    problem: Problem, seed: int, names: list[str]
) -> None:
    indexed = False
    for semantics, naming in ((KANOA, NAMING), (KANOA_2022, NAMING_2022)):
        for job in jobs_of(_tight(problem, 30), seed, semantics):
            renamed = _rename(job, names[:3], names[3:])
            for one in (job, renamed):
                assert len(set(prism_ids(one, NAMING).robot.values())) == len(one.robots)
            indexed |= prism_ids(renamed, naming).indexed
            before, after = build_mdp(job), build_mdp(renamed)
            a = check_cluster(before.text, state_bound=before.state_bound)
            b = check_cluster(after.text, state_bound=after.state_bound)
            assert a.status == b.status == "ok", (b.message, after.text)
            assert (a.feasible, a.idle, a.travel, a.states) == (
                b.feasible,
                b.idle,
                b.travel,
                b.states,
            )
            assert math.isclose(a.success, b.success, abs_tol=1e-12)
    # names that clash (with each other, a keyword, Storm's reserved prefix) are what the ids
    # must get around; readable names only test `ident`
    reached(indexed, "the names clash")


# ---- plans from Storm's min-idle policy on random problems


@st.composite
def plan_problems(draw: st.DrawFn) -> Problem:
    """Problems with the allocation rules, whose robots wait for each other, some task times
    fractional."""
    problem = draw(waiting_problems(max_robots=4, global_rules=True, areas=True))
    return fractional_times(draw, problem)


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(
    plan_problems(),
    st.integers(0, 100),
    st.integers(0, 12),
    st.one_of(st.none(), st.integers(0, 4)),
)
def test_storm_plans_pass_the_validator_and_equal_the_oracle(
    problem: Problem, seed: int, time_slack: int, idle_slack: int | None
) -> None:
    """Under a time available and a max idle (None: none) just enough for the earliest
    schedule (slack 0: exactly), so that it is feasible and the limits bind."""
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    try:
        allocation = allocations(problem, 1, seed=seed)[0]
    except ProblemError:  # the problem's rules admit no allocation
        reject()
    orders = random_orders(mission, allocation, 1, seed=seed)[0]
    loose = cluster_jobs(_tight(problem, 10**6), mission, table, allocation, orders, KANOA)
    schedules = [earliest_schedule(j) for j in loose]
    most_idle = max(s.idle_of(r) for s in schedules for r in s.steps)
    time_available = max(s.makespan for s in schedules) + time_slack
    max_idle = None if idle_slack is None else most_idle + idle_slack
    problem = _tight(problem, time_available, max_idle)
    jobs = cluster_jobs(problem, mission, table, allocation, orders, KANOA)
    failure, idle, travel, feasible = oracle_objectives(jobs)
    assert feasible  # the limits are the earliest schedule's own, or more
    # with joint or ordered instances (most small problems have neither)
    joint = any(len(rs) > 1 for j in jobs for rs in j.partners.values())
    assume(joint or any(j.awaited for j in jobs))
    found = evaluate(problem, mission, table, allocation, orders, KANOA, plan=True)
    assert found.feasible and found.plan is not None, found.reason
    plan = found.plan.to_json()
    assert plan_violations(problem, plan, mission=mission, distances=table) == []
    o = found.objectives
    assert math.isclose(o.failure_probability, failure, abs_tol=1e-9)
    assert math.isclose(o.idle, idle, abs_tol=1e-6)  # Storm's values carry float noise
    assert math.isclose(o.travel, travel, abs_tol=1e-6)
    # the policy's plan is the earliest schedule, step by step
    assert plan["robots"] == plan_from_schedule(problem, jobs)["robots"]
    event(f"idle {'> 0' if idle else '0'}")
    # the min-idle policy is a choice only where some robot waits
    reached(idle > 0, "a robot waits")


# words of the PRISM language our models use; every other identifier must come from a Naming
PRISM_WORDS = {"mdp", "module", "endmodule", "const", "int", "double", "bool", "init"}
PRISM_WORDS |= {"true", "false", "max", "min", "formula", "label", "rewards", "endrewards"}


def _identifiers(text: str) -> set[str]:
    body = re.sub(r'"[^"]*"', "", re.sub(r"//.*", "", text))
    return set(re.findall(r"\b[A-Za-z_]\w*", body)) - PRISM_WORDS


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    waiting_problems(max_robots=3, max_mission=3),
    st.integers(0, 100),
    st.one_of(st.none(), st.integers(0, 4)),
    st.data(),
)
def test_every_identifier_of_a_model_is_in_its_naming(
    problem: Problem, seed: int, max_idle: int | None, data: st.DataObject
) -> None:
    """So that the clash check sees every name the builders make (of windows too, under
    kanoa)."""
    problem = _tight(problem, 12, max_idle)
    waiting = False
    for semantics, naming in ((KANOA, NAMING), (KANOA_2022, NAMING_2022)):
        for job in jobs_of(problem, seed, semantics):
            if semantics is KANOA:
                job = job_windows(data.draw, job)
            waiting |= interacts(job)
            known = set(identifiers(prism_ids(job, naming), naming))
            variants = VARIANTS if semantics is KANOA else ("compact", "full")
            for variant in variants:
                if semantics is KANOA:
                    text = build_mdp(job, variant=variant).text
                else:
                    text = build_mdp(job, reduced=variant == "compact").text
                assert _identifiers(text) <= known, _identifiers(text) - known
    # joint and ordered steps make the identifiers of waiting (ends, joint actions, blocks)
    reached(waiting, "a job with joint or ordered steps")
