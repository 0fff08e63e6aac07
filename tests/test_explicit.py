"""The explicit builder (kanoa/mdp/explicit.py) against Storm's own build of the PRISM text: the
same states, transitions and choices, the same four values and the same plan, on random jobs of
both semantics; the earliest schedule behind a diagnosis against the independent oracle."""

from __future__ import annotations

import dataclasses
import math

from branches import reached
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from jobs import jobs_of, ordered_jobs
from oracle import earliest_schedule as oracle_schedule
from test_oracle import job_windows, near_limits, waiting_problems

from kanoa.mdp import (
    Cache,
    CheckResult,
    Limits,
    ModelLimit,
    build_mdp,
    check_cluster,
    check_explicit,
    check_job,
    diagnosis,
    explicit_model,
    robot_ids,
    run_check,
    steps_from_path,
)
from kanoa.schedule import KANOA, KANOA_2022, Job, earliest_schedule, objectives_of


def by_prism(job: Job, plan: bool = True) -> CheckResult:
    model = build_mdp(job)
    # no time limit that matters: the machine may be busy
    return check_cluster(
        model.text, state_bound=model.state_bound, scheduler=plan, time_limit=3600.0
    )


def by_explicit(job: Job, plan: bool = True) -> CheckResult:
    ids = list(robot_ids(job).values()) if plan else None
    return check_explicit(explicit_model(job), scheduler=ids)


def interacts(job: Job) -> bool:
    """Some step waits for another: a joint instance or an ordered one."""
    return bool(job.awaited) or any(len(rs) > 1 for rs in job.partners.values())


def assert_same(job: Job) -> CheckResult:
    """The explicit model is Storm's build of the PRISM text; returns Storm's result."""
    e, p = by_explicit(job), by_prism(job)
    assert (e.status, p.status) == ("ok", "ok"), (e.message, p.message)
    assert (e.states, e.transitions, e.choices) == (p.states, p.transitions, p.choices), build_mdp(
        job
    ).text
    for field in ("feasible", "success", "idle", "travel"):
        a, b = getattr(e, field), getattr(p, field)
        assert (a is None) == (b is None), field
        if a is not None:
            assert math.isclose(a, b, abs_tol=1e-9), (field, a, b)
    if p.is_feasible:
        mine, storms = steps_from_path(job, e.path), steps_from_path(job, p.path)
        if job.semantics.predecessor_clock:
            # kanoa-2022's schedules depend on the firing order, and two least-idle policies
            # may fire in different orders (a hypothesis example found one): both optimal
            assert objectives_of([job], mine) == objectives_of([job], storms)
        else:
            assert mine == storms
    event(f"{job.semantics.name}: {'feasible' if p.is_feasible else 'infeasible'}")
    event(f"states {'< 10' if p.states < 10 else '>= 10'}")
    return p


@st.composite
def limited_jobs(draw: st.DrawFn) -> list[Job]:
    """The jobs of a problem whose robots wait for each other, under either semantics, each
    with a time available and a max idle near its earliest schedule's, and under `kanoa`
    some instances in time windows."""
    semantics = draw(st.sampled_from([KANOA, KANOA_2022]))
    problem = draw(waiting_problems(max_robots=4))
    jobs = jobs_of(problem, draw(st.integers(0, 100)), semantics)
    if semantics is KANOA:
        jobs = [job_windows(draw, job) for job in jobs]
    return [near_limits(draw, job) for job in jobs]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(limited_jobs())
def test_explicit_models_equal_storms_build_of_the_prism_text(jobs: list[Job]) -> None:
    """Joint, ordered and consecutive tasks, windows, with and without max idle, tight and
    loose time."""
    hit = False
    for job in jobs:
        hit |= assert_same(job).is_feasible and interacts(job)
    # a plan is compared only when feasible; robots that never wait make it a sum of steps
    reached(hit, "a feasible job with joint or ordered steps")


@st.composite
def order_sensitive_jobs(draw: st.DrawFn) -> Job:
    """tests/jobs.py's `ordered_jobs` with limits near its earliest schedule's (theirs, drawn
    blind, make half of them infeasible)."""
    job = draw(ordered_jobs(semantics=draw(st.sampled_from([KANOA, KANOA_2022]))))
    return near_limits(draw, job)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(order_sensitive_jobs())
def test_explicit_models_equal_storms_on_order_sensitive_jobs(job: Job) -> None:
    """Predecessors of other robots, joint predecessors, tight limits: where kanoa-2022's
    models have real choices."""
    reached(assert_same(job).is_feasible, "a feasible job")  # its plan is compared too


def test_the_cap_and_the_time_limit_apply(hospital_file) -> None:
    from test_mdp import R3, R4, hospital_jobs

    job = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )[0]
    states = explicit_model(job).states
    assert states > 2
    try:
        explicit_model(job, max_states=states - 1)
        raise AssertionError("the cap did not apply")
    except ModelLimit as e:
        assert str(e) == f"more than {states - 1} states"
    tiny = run_check(job, Limits(max_states=2))
    assert tiny.status == "limit" and "more than 2 states" in tiny.message
    assert run_check(job, Limits(max_states=states)).status == "ok"
    prism = run_check(job, Limits(max_states=2), builder="prism")
    assert prism.status == "limit"


def test_a_cache_hit_costs_no_model_text(hospital_file) -> None:
    from test_mdp import R3, R4, hospital_jobs

    jobs = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    cache = Cache()
    first = [check_job(j, cache=cache) for j in jobs]
    again = [check_job(j, cache=cache) for j in jobs]
    assert all(c.cached for c in again) and not any(c.cached for c in first)
    assert all("prism" not in c.model.__dict__ for c in first + again)  # no text made
    assert again[0].model is first[0].model  # one model object per job: its text made once
    assert first[0].model_hash == again[0].model_hash == again[0].model.hash
    assert "prism" in again[0].model.__dict__


@st.composite
def opening_jobs(draw: st.DrawFn) -> list[Job]:
    """The jobs of a problem whose robots wait for each other, some instances in windows that
    open late and never close."""
    problem = draw(waiting_problems(max_robots=4))
    return [
        job_windows(draw, j, closing=False) for j in jobs_of(problem, draw(st.integers(0, 100)))
    ]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(opening_jobs())
def test_the_earliest_schedule_is_the_oracles(jobs: list[Job]) -> None:
    waits = False
    for job in jobs:
        loose = dataclasses.replace(job, time_available=10**6, max_idle=None)
        mine, theirs = earliest_schedule(loose), oracle_schedule(loose)
        assert (mine is not None) == theirs.feasible
        if mine is not None:
            assert max((t[-1].end for t in mine.values() if t), default=0) == theirs.makespan
            idle = sum(t.start - t.arrive for ts in mine.values() for t in ts)
            assert idle == theirs.idle
        waits |= theirs.idle > 0
    # without a wait each start is the arrival: a planted bug in the joint start, a
    # predecessor's end or a window's opening shows only where some robot waits
    reached(waits, "a robot waits")


@st.composite
def squeezed_jobs(draw: st.DrawFn) -> list[Job]:
    """The jobs of a problem whose robots wait for each other, with a time available and a
    max idle around their earliest schedule's: short of it in about half the jobs."""
    problem = draw(waiting_problems(max_robots=3))
    jobs = jobs_of(problem, draw(st.integers(0, 100)))
    time, idle = st.sampled_from([-1, 0, -2, 1, -4]), st.sampled_from([-1, 0, -3])
    return [near_limits(draw, job, time_slack=time, idle_slack=idle) for job in jobs]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(squeezed_jobs())
def test_a_diagnosis_needs_no_storm_call_and_says_what_model_checking_says(
    jobs: list[Job],
) -> None:
    """Under kanoa the diagnosis comes from the earliest schedule alone; relaxing the limit it
    names makes the model feasible, and the relaxations it rules out do not."""
    diagnosed = False
    for job in jobs:
        if by_explicit(job, plan=False).is_feasible:
            continue
        diagnosed = True
        cache = Cache()
        found = diagnosis(job, cache=cache)
        assert cache.lookups == 0  # not one model checked
        no_idle = by_explicit(dataclasses.replace(job, max_idle=None), plan=False).is_feasible
        more_time = by_explicit(
            dataclasses.replace(job, time_available=10**6), plan=False
        ).is_feasible
        if "no schedule follows" in found.reason:
            assert not no_idle and not more_time
            event("deadlock")
        elif "max idle" in found.reason and "time available" not in found.reason:
            assert no_idle
            event("max idle")
        elif "time available" in found.reason and "max idle" not in found.reason:
            assert more_time and not no_idle
            event("time available")
        else:
            assert not no_idle and not more_time
            event("both")
        assert found.excess > 0
    reached(diagnosed, "an infeasible job diagnosed")
