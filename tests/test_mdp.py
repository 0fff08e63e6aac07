"""Cluster MDPs under the kanoa semantics: figures, reductions, the independent oracle."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jobs import jobs_of
from oracle import earliest_schedule
from storm_warnings import assert_storm_reads_cleanly
from strategies import small_problems

from kanoa.allocate import Allocation
from kanoa.check import check_cluster
from kanoa.cluster import cluster_robots
from kanoa.evaluate import check_job
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.mdp import build_mdp
from kanoa.orders import Orders
from kanoa.problem import Problem
from kanoa.semantics import KANOA, Job, make_job
from kanoa.world import distances, needed_pairs

R3 = ("m3/0", "m3/1/0", "m3/1/1", "m4/0", "m4/1/0", "m4/1/1")
R4 = ("m6/0", "m6/1/0", "m6/1/1", "m5/0", "m5/1/0", "m5/1/1")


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


def values(job: Job, variant: str) -> tuple[float, float, float | None, float | None]:
    model = build_mdp(job, variant=variant)
    r = check_cluster(model.text, state_bound=model.state_bound, max_states=5_000_000)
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
        r = check_cluster(model.text, state_bound=model.state_bound)
        steps = sum(len(x.steps) for x in job.robots)
        assert r.states <= model.state_bound <= 2 * (steps + 2)
        sizes.append(r.states)
    assert max(sizes) < 40


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    small_problems(max_robots=3, max_mission=3, global_rules=False, areas=False),
    st.integers(0, 100),
)
def test_reduction_1_blocked_idle_equals_unreduced(problem: Problem, seed: int) -> None:
    problem = _tight(problem, 18)
    for job in jobs_of(problem, seed):
        assert values(job, "blocked") == values(job, "full"), build_mdp(job, variant="full").text


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_problems(max_robots=3, global_rules=False, areas=False), st.integers(0, 100))
def test_reduction_2_compact_equals_blocked_and_the_oracle(problem: Problem, seed: int) -> None:
    for job in jobs_of(_tight(problem, 30), seed):
        compact = values(job, "compact")
        assert compact == values(job, "blocked")
        oracle = earliest_schedule(job)
        assert (compact[0] == 1.0) == oracle.feasible, oracle
        assert (
            math.isclose(compact[1], oracle.success if oracle.feasible else 0.0, abs_tol=1e-9)
            or not oracle.feasible
        )
        if oracle.feasible:
            assert compact[2] == oracle.idle and math.isclose(
                compact[3], oracle.travel, abs_tol=1e-6
            )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    small_problems(max_robots=4, global_rules=False, areas=False),
    st.integers(0, 100),
    st.integers(0, 6),
)
def test_storm_agrees_with_the_earliest_schedule_under_tight_limits(
    problem: Problem, seed: int, max_idle: int
) -> None:
    for job in jobs_of(problem, seed):
        oracle = earliest_schedule(dataclasses.replace(job, time_available=10**6))
        # squeeze the time to just around the earliest makespan, and bound idle
        for limit in {oracle.makespan - 1, oracle.makespan, oracle.makespan + 1}:
            tight = dataclasses.replace(job, time_available=max(limit, 0), max_idle=max_idle)
            expected = earliest_schedule(tight)
            f, s, idle, travel = values(tight, "compact")
            assert (f == 1.0) == expected.feasible, (limit, max_idle, expected)
            if expected.feasible:
                assert idle == expected.idle and math.isclose(s, expected.success, abs_tol=1e-9)
                assert math.isclose(travel, expected.travel, abs_tol=1e-6)


def _tight(problem: Problem, time: int) -> Problem:
    c = dataclasses.replace(problem.constraints, time_available=time)
    return dataclasses.replace(problem, constraints=c)


def test_plan_follows_the_min_idle_policy(hospital_file) -> None:
    jobs = hospital_jobs(
        hospital_file, {"r1": ("m1", "m2"), "r2": ("m1", "m2"), "r3": R3, "r4": R4}
    )
    from kanoa.plan import steps_from_path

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
    assert timed.status in ("limit", "ok")  # Storm's alarm has 1 s granularity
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
