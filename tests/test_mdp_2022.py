"""Cluster MDPs under kanoa-2022: the original tool's models, the reductions, Storm warnings."""

from __future__ import annotations

import dataclasses
import math
import re
import tempfile
from pathlib import Path

import pytest
import reference_data as ref
import stormpy
from branches import reached
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from jobs import hand_job as _job
from jobs import jobs_of, ordered_jobs
from storm_warnings import assert_storm_reads_cleanly
from test_oracle import near_limits, waiting_problems

from kanoa.mdp import build_mdp, build_mdp_2022, check_cluster
from kanoa.model import distances, needed_pairs
from kanoa.schedule import KANOA_2022, Job, RobotSteps, cluster_robots, make_job

Values = tuple[float, float, float | None, float | None]


def reference_jobs(allocation: str, permutation: int) -> list[Job]:
    problem, mission = ref.hospital()
    alloc = ref.allocations(mission)[allocation]
    orders = ref.permutations(mission)[allocation, permutation]
    table = distances(problem, needed_pairs(problem, mission.sites))
    return [
        make_job(problem, mission, table, alloc, c, orders.restrict(c.robots), KANOA_2022)
        for c in cluster_robots(mission, alloc, tuple(r.name for r in problem.robots))
    ]


def check(text: str, bound: int | None = None) -> tuple[Values, int]:
    """(feasible, success, idle, travel), idle and travel rounded off Storm's float noise on
    whole numbers, and the states."""
    r = check_cluster(text, state_bound=bound, max_states=5_000_000, time_limit=120)
    assert r.status == "ok", r.message
    idle = None if r.idle is None else round(r.idle, 6)
    travel = None if r.travel is None else round(r.travel, 6)
    return (round(r.feasible, 9), r.success, idle, travel), r.states


def same(*values: Values) -> bool:
    """Equal values: success to 1e-9 (Storm sums in another order), the rest exactly."""
    first = values[0]
    return all(
        (v[0], v[2], v[3]) == (first[0], first[2], first[3])
        and math.isclose(v[1], first[1], abs_tol=1e-9)
        for v in values
    )


def both(job: Job) -> tuple[tuple[Values, int], tuple[Values, int]]:
    """Reduced and unreduced: values and states; each state bound holds."""
    out = []
    for reduced in (True, False):
        model = build_mdp_2022(job, reduced=reduced)
        got = check(model.text, model.state_bound)
        assert model.state_bound is None or got[1] <= model.state_bound
        out.append(got)
    return out[0], out[1]


PARETO = ("hospital", "pareto-models")


@pytest.mark.parametrize("k", [0, 1, 2])
def test_generated_models_give_the_reference_models_values(k: int) -> None:
    """Allocation17, permutation 9 (Table 1 row 1): each of the original's three models, with
    the two labels of our convention, against our reduced and unreduced models of the cluster
    with the same robots."""
    text = ref.reference(*PARETO, f"Allocation17_9_{k}.prism").read_text()
    robots = set(re.findall(r"^module (\w+)", text, re.M))
    (job,) = [j for j in reference_jobs("Allocation17", 9) if {r.robot for r in j.robots} == robots]
    original, original_states = check(text + '\nlabel "done" = done;\nlabel "failed" = !success;\n')
    (reduced, reduced_states), (unreduced, unreduced_states) = both(job)
    assert same(reduced, unreduced, original)
    # Same shape as the original: the very same reachable states (23496 / 45834 / 434).
    assert unreduced_states == original_states
    assert reduced_states <= 30 and reduced_states * 30 < original_states


def _value(text: str, prop: str) -> float:
    """One property's value at the initial state, on a model given as text."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "model.prism"
        path.write_text(text)
        program = stormpy.parse_prism_program(str(path))
    (formula,) = stormpy.parse_properties(prop, program)
    model = stormpy.build_model(program, [formula])
    return stormpy.model_checking(model, formula).get_value(model.initial_states[0])


@pytest.mark.parametrize("k", [0, 1, 2])
def test_the_papers_success_property_runs_on_our_models(k: int) -> None:
    """`Pmin=? [G success]` (the paper's, on the original's formula `success`) gives the same
    value on the original's model as `Pmin=? [G "success"]` on ours, reduced or not: the
    product of every success factor, which is also our success property's value."""
    text = ref.reference(*PARETO, f"Allocation17_9_{k}.prism").read_text()
    robots = set(re.findall(r"^module (\w+)", text, re.M))
    (job,) = [j for j in reference_jobs("Allocation17", 9) if {r.robot for r in j.robots} == robots]
    original = _value(text, "Pmin=? [G success]")
    assert 0.5 < original < 0.95
    for reduced in (True, False):
        ours = build_mdp_2022(job, reduced=reduced).text
        assert math.isclose(_value(ours, 'Pmin=? [G "success"]'), original, abs_tol=1e-9)
        assert math.isclose(check(ours)[0][1], original, abs_tol=1e-9)


def test_table_1_row_1_is_reproduced() -> None:
    results = [check(build_mdp_2022(j).text)[0] for j in reference_jobs("Allocation17", 9)]
    assert all(v[0] == 1.0 for v in results)
    assert math.isclose(1 - math.prod(v[1] for v in results), 0.6342381093023137, abs_tol=1e-9)
    assert sum(v[2] or 0 for v in results) == 6
    assert sum(v[3] or 0 for v in results) + KANOA_2022.travel_offset == 80


def test_build_mdp_dispatches_on_the_semantics() -> None:
    for job in reference_jobs("Allocation17", 9):
        for reduced in (True, False):
            assert build_mdp(job, reduced=reduced) == build_mdp_2022(job, reduced=reduced)


def test_models_name_things_readably() -> None:
    job = next(j for j in reference_jobs("Allocation17", 9) if j.robots[0].robot == "r3")
    text = build_mdp_2022(job).text
    assert "module r3" in text and "//   0: m4/0 (at4_notify at room3)" in text
    assert "[r3_m3_1_0]" in text and "m3_1_0_start" in text  # m3/1/0 as an identifier
    movers = build_mdp_2022(reference_jobs("Allocation17", 9)[0], reduced=False).text
    assert "[m2_joint]" in movers and "r1_t=r2_t" in movers


# --- reduced == unreduced: the reference pairs whose unreduced models are small, and variants


def _small_reference_jobs(limit: int = 16, max_bound: int = 200_000) -> list[tuple[str, Job]]:
    problem, mission = ref.hospital()
    table = distances(problem, needed_pairs(problem, mission.sites))
    allocs, perms = ref.allocations(mission), ref.permutations(mission)
    robot_order = tuple(r.name for r in problem.robots)
    seen: dict[str, tuple[str, Job]] = {}
    for (a, p), orders in sorted(perms.items()):
        for c in cluster_robots(mission, allocs[a], robot_order):
            job = make_job(
                problem, mission, table, allocs[a], c, orders.restrict(c.robots), KANOA_2022
            )
            bound = build_mdp_2022(job, reduced=False).state_bound
            key = build_mdp_2022(job).text
            if len(job.robots) > 1 and bound is not None and bound <= max_bound:
                seen.setdefault(key, (f"{a}_{p}_{'_'.join(c.robots)}", job))
    found = list(seen.values())
    return found[:: max(1, len(found) // limit)][:limit]  # spread over the allocations


def _variants(job: Job) -> list[Job]:
    """The job as given, with less time, and with a small idle budget."""
    work = max(sum(s.travel + s.duration for s in r.steps) for r in job.robots)
    return [
        job,
        dataclasses.replace(job, time_available=work + 3),
        dataclasses.replace(job, time_available=work + 1),
        dataclasses.replace(job, max_idle=2),
        dataclasses.replace(job, max_idle=0, time_available=work + 8),
    ]


@pytest.fixture(scope="module")
def small_jobs() -> list[tuple[str, Job]]:
    return _small_reference_jobs()


@pytest.mark.slow
def test_reduced_equals_unreduced_on_reference_clusters(small_jobs) -> None:
    assert len(small_jobs) == 16
    outcomes = set()
    for name, job in small_jobs:
        for k, variant in enumerate(_variants(job)):
            (red, red_states), (unred, unred_states) = both(variant)
            assert same(red, unred), (name, k, build_mdp_2022(variant).text)
            assert red_states < unred_states
            outcomes.add((red[0], red[2] is not None and red[2] > 0))
    # the variants reach feasible schedules with idle, and infeasible ones
    assert outcomes >= {(1.0, True), (0.0, False)}


@st.composite
def problem_jobs(draw: st.DrawFn) -> list[Job]:
    """The kanoa-2022 jobs of a problem whose robots wait for each other, with a time
    available and a max idle near the earliest schedule's (an estimate: `kanoa`'s), the max
    idle never below the estimate's (the ordered guard can make kanoa-2022's larger) nor
    none (the unreduced model would have no state bound)."""
    problem = draw(waiting_problems(max_robots=3, max_mission=3))
    jobs = jobs_of(problem, draw(st.integers(0, 100)), KANOA_2022)
    return [near_limits(draw, job, idle_slack=st.integers(0, 4)) for job in jobs]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem_jobs())
def test_reduced_equals_unreduced_on_random_problems(jobs: list[Job]) -> None:
    """Random problems have joint instances with predecessors, predecessors of other robots,
    fractional distances (travel time truncated, travel cost rounded up)."""
    hit = False
    for job in jobs:
        bound = build_mdp_2022(job, reduced=False).state_bound
        if bound is not None and bound > 300_000:
            continue  # too slow for the unreduced model
        (red, _), (unred, _) = both(job)
        assert same(red, unred), build_mdp_2022(job).text
        hit |= red[0] == 1.0 and _order_sensitive(job)
    # the reduction fires safe steps alone: it can lose a schedule only where robots wait on
    # each other, and only a feasible job has a schedule to lose
    reached(hit, "a feasible job whose robots wait on each other")


def _order_sensitive(job: Job) -> bool:
    """Some instance is joint or has a predecessor that another robot does."""
    return any(
        len(rs) > 1 or any(set(job.partners[p]) - set(rs) for p in job.predecessors[i])
        for i, rs in job.partners.items()
    )


@st.composite
def limited_ordered_jobs(draw: st.DrawFn) -> Job:
    """tests/jobs.py's `ordered_jobs` with limits near the earliest schedule's (`kanoa`'s, an
    estimate; theirs, drawn blind, make more than half of them infeasible), always a max idle
    (without one the unreduced model has no state bound)."""
    return near_limits(draw, draw(ordered_jobs()), idle_slack=st.integers(-1, 6))


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(limited_ordered_jobs())
def test_reduced_equals_unreduced_on_random_ordered_jobs(job: Job) -> None:
    bound = build_mdp_2022(job, reduced=False).state_bound
    assume(bound is not None and bound <= 400_000)
    (red, _), (unred, _) = both(job)
    assert same(red, unred), build_mdp_2022(job).text
    reached(red[0] == 1.0, "a feasible job")  # infeasible on both sides checks little


# --- hand-made jobs where the firing order decides


def test_ordered_guard_reads_the_current_clock_of_the_predecessor_robot() -> None:
    # b's u waits for a's p and for a's clock: right after p (clock 2) no idle is needed; after
    # a's long q (clock 52) b would idle 41 > 30. Only the right firing order is feasible.
    job = _job({"a": [("p", 1, 1), ("q", 0, 50)], "b": [("x", 10, 1), ("u", 0, 1)]}, {"u": {"p"}})
    (red, _), (unred, _) = both(job)
    assert same(red, unred, (1.0, 0.9**4, 0.0, 11.0))
    # the same with b slower than a: b must idle up to a's clock, 5 - 4 = 1
    job = _job({"a": [("p", 4, 1), ("q", 0, 50)], "b": [("x", 3, 1), ("u", 0, 1)]}, {"u": {"p"}})
    (red, _), (unred, _) = both(job)
    assert same(red, unred) and red[2] == 1.0


def test_mutually_ordered_robots_and_joint_steps() -> None:
    # each robot waits for the other's first step: neither step after the first is safe
    job = _job(
        {
            "a": [("p", 3, 2), ("u", 1, 1), ("j", 2, 3)],
            "b": [("q", 1, 1), ("v", 2, 2), ("j", 0, 3)],
        },
        {"u": {"q"}, "v": {"p"}, "j": {"u"}},
    )
    for variant in _variants(job):
        (red, _), (unred, _) = both(variant)
        assert same(red, unred)


def test_edge_cases_no_idle_limit_a_robot_without_steps_and_name_clashes() -> None:
    job = _job({"a": [("p", 1, 1), ("q", 0, 50)], "b": [("x", 10, 1), ("u", 0, 1)]}, {"u": {"p"}})
    (red, _), (unred, _) = both(dataclasses.replace(job, max_idle=None, time_available=60))
    assert same(red, unred, (1.0, 0.9**4, 0.0, 11.0))
    one = _job({"a": [("p", 1, 1)]}, {})
    lazy = dataclasses.replace(one, robots=(*one.robots, RobotSteps("z", "l", ())))
    (red, _), (unred, _) = both(lazy)
    assert same(red, unred, (1.0, 0.9, 0.0, 1.0))
    # `m/1` and `m_1` are both `m_1` as identifiers (this raised ValueError): indexed ids
    clash = _job({"a": [("m/1", 1, 1)], "b": [("m_1", 2, 1)]}, {})
    assert "I0_m_1" in build_mdp_2022(clash).text and "I1_m_1" in build_mdp_2022(clash).text
    (red, _), (unred, _) = both(clash)
    assert same(red, unred, (1.0, 0.81, 0.0, 3.0))
    # a job of no robots: one state, done, never failed, in both encodings
    (red, states), (unred, unred_states) = both(_job({}, {}))
    assert same(red, unred, (1.0, 1.0, 0.0, 0.0)) and states == unred_states == 1
    assert 'label "success" = !(false);' in build_mdp_2022(_job({}, {}), reduced=False).text


def test_safe_steps_first_reads_in_the_guards() -> None:
    """Reduction 2 as the model says it: a's step fires when safe (or when nothing is safe);
    b's also needs that no robot before it (a) goes, and says so; a has none before it."""
    job = _job({"a": [("p", 1, 1), ("q", 0, 50)], "b": [("x", 10, 1), ("u", 0, 1)]}, {"u": {"p"}})
    guards = [
        line.split(" -> ")[0].strip()
        for line in build_mdp_2022(job).text.splitlines()
        if line.startswith("  [") and "_order=" in line
    ]
    assert guards == [
        "[a_p] a_order=0 & p_en & (!a_read | !some_safe)",
        "[a_q] a_order=1 & q_en & (!a_read | !some_safe)",
        "[b_x] b_order=0 & x_en & (!b_read & !((a_go)) | !some_safe)",
        "[b_u] b_order=1 & u_en & (!b_read & !((a_go)) | !some_safe)",
    ]


def test_models_parse_without_storm_warnings(tmp_path: Path) -> None:
    texts = []
    for job in reference_jobs("Allocation17", 9):
        texts.append(build_mdp_2022(job).text)
        if len(job.robots) < 3:
            texts.append(build_mdp_2022(job, reduced=False).text)
    mixed = _job(
        {
            "a": [("p", 3, 2), ("u", 1, 1), ("j", 2, 3)],
            "b": [("q", 1, 1), ("v", 2, 2), ("j", 0, 3)],
        },
        {"u": {"q"}, "v": {"p"}, "j": {"u"}},
    )
    texts += [build_mdp_2022(mixed).text, build_mdp_2022(mixed, reduced=False).text]
    assert_storm_reads_cleanly(tmp_path, texts)
