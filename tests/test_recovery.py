"""Recovery after a failed attempt (spec §8): the language, the recovery model against the
independent check of tests/recovery_oracle.py (exact sums over outcomes, and a seeded Monte
Carlo simulation), plans and the search."""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from pathlib import Path

import pytest
import stormpy
from branches import reached
from conftest import PROBLEMS, sweep
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from jobs import hand_job, jobs_of
from oracle import earliest_schedule as failure_free
from plan_rules import plan_violations
from recovery_oracle import exact, simulate
from strategies import small_problems
from test_exhaustive import _same, brute_force
from test_oracle import job_windows, near_limits, waiting_problems

from kanoa.language import parse
from kanoa.mdp import build_kanoa_mdp, build_mdp, check_cluster, done_by, evaluate, robot_ids
from kanoa.model import Problem, ProblemError, Recovery, distances, expand_mission, needed_pairs
from kanoa.pareto import dominates, quality
from kanoa.schedule import (
    KANOA,
    KANOA_2022,
    Job,
    all_allocations,
    check_supported,
    count_allocations,
)
from kanoa.search import Settings, search

ONE = """ProblemSpecification {
WorldModel:
    home: (x 0 y 0)
TasksModel:
    fix: 1 robots needed
RobotsModel: robots:
    r1: at initial location home has velocity 1 can do (
        fix - time required: 5, success probability: 0.9RECOVERY)
Mission:
    m1: atomic task fix at home
time available: TIME
}
"""


def one(recovery: str = ", on failure: retry 2", time: int = 20) -> Problem:
    return parse(ONE.replace("RECOVERY", recovery).replace("TIME", str(time)), "one.mydsl")


def the_job(problem: Problem) -> Job:
    (job,) = jobs_of(problem, 1)
    return job


def storm(job: Job, *formulas: str) -> list[float]:
    """Values of the job's model at its initial state (Storm's sparse engine)."""
    model = build_mdp(job)
    with tempfile.NamedTemporaryFile("w", suffix=".prism", delete=False) as f:
        f.write(model.text)
    try:
        program = stormpy.parse_prism_program(f.name)
    finally:
        os.unlink(f.name)
    props = stormpy.parse_properties(";".join(formulas), program)
    mdp = stormpy.build_model(program, props)
    init = mdp.initial_states[0]
    out = []
    for prop in props:
        try:
            out.append(float(stormpy.model_checking(mdp, prop).get_value(init)))
        except RuntimeError as e:  # a reward structure with no rewards at all: Storm drops it
            assert "Reward model for formula is empty" in str(e)
            out.append(0.0)
    return out


SUCCESS = 'Pmax=? [!"failed" U ("done" & !"failed")]'
FEASIBLE = 'Pmax=? [F "done"]'
IDLE = 'R{"idle"}min=? [F "done"]'
BUSY = 'R{"busy"}min=? [F "done"]'


def test_the_issues_single_robot() -> None:
    """p 0.9, duration 5, retry 2: success 1 - 0.1^3, busy 5 (1 + 0.1 + 0.01); with time
    available 12 only one retry fits."""
    success, busy, idle = storm(the_job(one()), SUCCESS, BUSY, IDLE)
    assert math.isclose(success, 0.999, abs_tol=1e-12) and math.isclose(busy, 5.55, abs_tol=1e-12)
    assert idle == 0
    (success,) = storm(the_job(one(time=12)), SUCCESS)
    assert math.isclose(success, 0.99, abs_tol=1e-12)
    # help: one attempt, then a person fixes it in 3 (idle), whenever it fits
    success, idle, busy = storm(the_job(one(", on failure: help 3")), SUCCESS, IDLE, BUSY)
    assert (success, busy) == (1.0, 5.0) and math.isclose(idle, 0.1 * 3, abs_tol=1e-12)
    (success,) = storm(the_job(one(", on failure: help 6", time=10)), SUCCESS)
    assert math.isclose(success, 0.9, abs_tol=1e-12)


def test_continue_and_retry_0_are_todays_model() -> None:
    hospital = (PROBLEMS / "hospital.mydsl").read_text()
    marked = hospital.replace(
        "notify   - time required: 1.0, success probability: 0.99)",
        "notify   - time required: 1.0, success probability: 0.99, on failure: continue)",
    ).replace(
        "(move - time required: 10.0, success probability: 0.9)",
        "(move - time required: 10.0, success probability: 0.9, on failure: retry 0)",
    )
    assert marked.count("on failure") == 4
    for seed in (1, 2, 3):
        for before, after in zip(
            jobs_of(parse(hospital, "h.mydsl"), seed),
            jobs_of(parse(marked, "h.mydsl"), seed),
            strict=True,
        ):
            assert not after.recovers
            plain = build_mdp(before).text
            assert (
                build_mdp(after)
                .text.replace(" // on failure: retry 0", "")
                .replace(" // on failure: continue 0", "")
                == plain
            )
            assert plain == build_kanoa_mdp(before, "compact").text


@pytest.mark.parametrize(
    ("recovery", "message"),
    [
        (", on failure: retry -1", "one.mydsl:8:77: negative retry count -1 of r1 doing fix"),
        (", on failure: help -2", "one.mydsl:8:76: negative help delay -2 of r1 doing fix"),
        (", on failure: retry 1.5", "one.mydsl:8:77: expected an integer, got '1.5'"),
        (
            ", on failure: retry 1, on failure: help 2",
            "one.mydsl:8:80: a second 'on failure' for fix of r1",
        ),
        (
            ", on failure: again",
            "one.mydsl:8:71: unexpected 'again'; expected one of 'continue', 'help', 'retry'",
        ),
    ],
)
def test_bad_recovery_lines_are_errors_at_their_token(recovery: str, message: str) -> None:
    with pytest.raises(ProblemError) as e:
        one(recovery)
    assert str(e.value).startswith(message), str(e.value)


def test_recovery_is_read_and_kanoa_2022_refuses_it() -> None:
    fix = one(", on failure: help 4").robots[0].capabilities[0]
    assert fix.recovery == Recovery("help", 4)
    assert one("").robots[0].capabilities[0].recovery == Recovery("continue", 0)
    with pytest.raises(ProblemError, match=r"one.mydsl:8:71: 'on failure: help' of r1 doing fix"):
        check_supported(one(", on failure: help 4"), KANOA_2022)


def _hand(orders, preds, recovery, time_available=60, max_idle=None, success=0.8) -> Job:
    job = hand_job(orders, preds, time_available, 30, success, KANOA)
    robots = tuple(
        dataclasses.replace(
            r,
            steps=tuple(
                dataclasses.replace(s, recovery=recovery.get((r.robot, s.instance), s.recovery))
                for s in r.steps
            ),
        )
        for r in job.robots
    )
    return dataclasses.replace(job, robots=robots, max_idle=max_idle)


def assert_as_the_oracle(job: Job) -> None:
    expected = exact(job)
    if not job.recovers:  # today's model: no busy reward
        feasible, success, idle = storm(job, FEASIBLE, SUCCESS, IDLE)
        busy = expected.busy
    else:
        feasible, success, idle, busy = storm(job, FEASIBLE, SUCCESS, IDLE, BUSY)
    assert feasible == 1.0
    assert math.isclose(success, expected.success, abs_tol=1e-9), (success, expected)
    assert math.isclose(idle, expected.idle, abs_tol=1e-9), (idle, expected, build_mdp(job).text)
    assert math.isclose(busy, expected.busy, abs_tol=1e-9), (busy, expected)


def test_joint_partners_recover_together() -> None:
    """A joint step (r1: 2, r2: 4) with retry 3 for r1 and 1 for r2: the least count, 1; r1
    waits 2 for r2's part before the second attempt; a later step of r2 waits for the join."""
    job = _hand(
        {"r1": [("j", 1, 2)], "r2": [("j", 3, 4), ("k", 1, 3)]},
        {},
        {("r1", "j"): ("retry", 3), ("r2", "j"): ("retry", 1)},
    )
    p = 0.8 * 0.8
    success, idle = storm(job, SUCCESS, IDLE)
    # the join: 1 - (1 - p)^2; k: 0.8; idle: r1 waits 2 for r2's arrival, then 2 per retry
    assert math.isclose(success, (1 - (1 - p) ** 2) * 0.8, abs_tol=1e-12)
    assert math.isclose(idle, 2 + (1 - p) * 2, abs_tol=1e-12)
    assert_as_the_oracle(job)


def test_help_for_joint_steps_takes_the_largest_delay() -> None:
    job = _hand(
        {"r1": [("j", 1, 2)], "r2": [("j", 1, 2)]},
        {},
        {("r1", "j"): ("help", 5), ("r2", "j"): ("retry", 2)},
    )
    success, idle = storm(job, SUCCESS, IDLE)
    assert success == 1.0 and math.isclose(idle, (1 - 0.64) * 2 * 5, abs_tol=1e-12)
    assert_as_the_oracle(job)


def test_ordered_successors_wait_for_the_real_end() -> None:
    """b (r2) comes after a (r1); a retries up to 2 times, so b starts at 4, 8 or 12."""
    job = _hand(
        {"r1": [("a", 0, 4)], "r2": [("b", 0, 1)]},
        {"b": {"a"}},
        {("r1", "a"): ("retry", 2)},
        time_available=13,
    )
    (idle,) = storm(job, IDLE)
    assert math.isclose(idle, 0.8 * 4 + 0.2 * 0.8 * 8 + 0.04 * 12, abs_tol=1e-12)
    assert_as_the_oracle(job)


def test_out_of_time_robots_stop_and_partners_go_on() -> None:
    """r1's second attempt of a does not fit: r1 stops, its joint step j with r2 is dropped,
    and r2 goes on to c at once."""
    job = _hand(
        {"r1": [("a", 0, 6), ("j", 0, 1)], "r2": [("j", 0, 1), ("c", 0, 2)]},
        {},
        {("r1", "a"): ("retry", 1)},
        time_available=11,
    )
    success, idle = storm(job, SUCCESS, IDLE)
    assert math.isclose(success, 0.8 * 0.64 * 0.8, abs_tol=1e-12)
    assert math.isclose(idle, 0.8 * 6, abs_tol=1e-12)  # r2 waits for r1 only if r1 comes
    assert_as_the_oracle(job)


# help with three delays: joint partners often get help after different delays
RECOVERY_LINES = [
    ("continue", 0),
    ("retry", 1),
    ("retry", 2),
    ("retry", 3),
    ("help", 0),
    ("help", 2),
    ("help", 4),
]
RECOVERIES = st.sampled_from(RECOVERY_LINES)


def _with_recovery(draw: st.DrawFn, problem: Problem) -> Problem:
    """The problem with a random recovery for every capability."""
    robots = tuple(
        dataclasses.replace(
            r,
            capabilities=tuple(
                dataclasses.replace(c, recovery=Recovery(*draw(RECOVERIES))) for c in r.capabilities
            ),
        )
        for r in problem.robots
    )
    return dataclasses.replace(problem, robots=robots)


def _recovering(draw: st.DrawFn, problem: Problem, time_available: int) -> Problem:
    """The problem with a random recovery for every capability, the time available and a
    random max idle."""
    problem = _with_recovery(draw, problem)
    c = dataclasses.replace(
        problem.constraints,
        time_available=time_available,
        max_idle=draw(st.one_of(st.none(), st.integers(0, 10))),
    )
    return dataclasses.replace(problem, constraints=c)


@st.composite
def recovering_jobs(draw: st.DrawFn, least_slack: int = -1) -> Job:
    """One job of a small problem (half of them with a joint type and robots from different
    places) whose capabilities recover at random (some step of the job does), a third of its
    instances in time windows,
    with the time available, the windows' closes and the max idle drawn around the
    failure-free schedule's (from `least_slack` short of it, -1: infeasible, to well past
    it): mostly feasible, often tight, so that retries and help run out of time and stop
    robots."""
    small = small_problems(max_robots=3, max_mission=3, global_rules=False, areas=False)
    problem = draw(st.one_of(small, waiting_problems(max_robots=3, max_mission=3)))
    jobs = jobs_of(_with_recovery(draw, problem), draw(st.integers(0, 100)))
    job = jobs[draw(st.integers(0, len(jobs) - 1))]
    if not job.recovers:  # one in six: today's model, which tests/test_mdp.py checks
        first = next(r for r in job.robots if r.steps)
        line = draw(st.sampled_from([r for r in RECOVERY_LINES if r[0] != "continue"]))
        step = dataclasses.replace(first.steps[0], recovery=line)
        first_steps = dataclasses.replace(first, steps=(step, *first.steps[1:]))
        robots = tuple(first_steps if r is first else r for r in job.robots)
        job = dataclasses.replace(job, robots=robots)
    job = job_windows(draw, job, slack=st.integers(least_slack, 12))
    idle_slack = st.none() | st.integers(least_slack, 6)
    return near_limits(draw, job, st.integers(least_slack, 15), idle_slack)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(recovering_jobs())
def test_storms_values_are_the_exact_sums_over_outcomes(job: Job) -> None:
    """Random jobs with joint, ordered and consecutive steps, windows, tight time and max
    idle: feasible exactly when the failure-free run is; then success, expected idle and
    expected busy time equal the oracle's sums over every outcome to 1e-9."""
    steps = sum(len(r.steps) for r in job.robots)
    assume(steps <= 7)  # the oracle enumerates every combination of outcomes
    plain = failure_free(job)
    (feasible,) = storm(job, FEASIBLE)
    assert (feasible == 1.0) == plain.feasible, (plain, build_mdp(job).text)
    if plain.feasible:
        assert_as_the_oracle(job)
        # the distribution of the end time, read off the model, is the oracle's
        times = list(range(job.time_available + 1))
        clocks = [f"{rid}_t" for rid in robot_ids(job).values()]
        cdf = exact(job).end_cdf
        expected = [max((p for t0, p in cdf.items() if t0 <= t), default=0.0) for t in times]
        got = done_by(build_mdp(job).text, clocks, times)
        assert all(math.isclose(a, b, abs_tol=1e-9) for a, b in zip(got, expected, strict=True))
    event(f"recovers: {job.recovers}; {'feasible' if plain.feasible else plain.reason}")
    # only a feasible job's values are compared; without recovery they are today's model's
    reached(plain.feasible and job.recovers, "a feasible job that recovers")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(recovering_jobs(least_slack=0), st.integers(0, 1000))
def test_a_simulation_agrees_with_storm(job: Job, seed: int) -> None:
    """Seeded Monte Carlo runs of the plan: the success rate and the mean idle fall within
    five standard errors of Storm's values (a false alarm once in millions of runs)."""
    assume(failure_free(job).feasible and job.recovers)
    # a recovery that never runs (its step cannot fail) simulates as today's model
    reached(_can_recover(job), "a step that can fail and recover")
    success, idle = storm(job, SUCCESS, IDLE)
    runs = simulate(job, 4000, seed)
    n = len(runs)
    rate = sum(r.succeeded for r in runs) / n
    se = math.sqrt(max(success * (1 - success), 1e-12) / n)
    assert abs(rate - success) <= 5 * se + 1e-9, (rate, success)
    mean = sum(r.idle for r in runs) / n
    sd = math.sqrt(sum((r.idle - mean) ** 2 for r in runs) / (n - 1))
    assert abs(mean - idle) <= 5 * sd / math.sqrt(n) + 1e-9, (mean, idle, sd)


def _can_recover(job: Job) -> bool:
    return any(
        s.success < 1 and s.recovery[0] != "continue" and (s.recovery != ("retry", 0))
        for r in job.robots
        for s in r.steps
    )


def test_the_retry_hospital_fails_less_and_its_plans_keep_the_rules() -> None:
    text = (PROBLEMS / "hospital.mydsl").read_text()
    retry = parse(
        text.replace(
            "success probability: 0.99,", "success probability: 0.99, on failure: retry 1,"
        ).replace(
            "(move - time required: 10.0, success probability: 0.9)",
            "(move - time required: 10.0, success probability: 0.9, on failure: help 5)",
        ),
        "retry.mydsl",
    )
    plain = parse(text, "hospital.mydsl")
    fronts = []
    for p in (plain, retry):
        m = expand_mission(p)
        d = distances(p, needed_pairs(p, m.sites))
        result = search(p, m, d, KANOA, Settings(seed=1))
        fronts.append(result.front)
        for c in result.front:
            ev = evaluate(p, m, d, c.allocation, c.orders, KANOA, plan=True)
            plan = ev.plan.to_json()
            assert plan.get("recovery", False) == (p is retry)
            assert plan_violations(p, plan, mission=m) == []
    assert max(c.vector[0] for c in fronts[1]) < min(c.vector[0] for c in fronts[0])


def test_model_states_grow_polynomially_with_retries() -> None:
    """One robot, n steps in a row, each retried up to k times: the states grow with n and k,
    not with (k + 1)^n (the clock merges outcomes that end at the same time)."""
    sizes = {}
    for n in (2, 4, 8):
        for k in (0, 1, 2, 4):
            job = _hand(
                {"r1": [(f"i{j}", 1, 2) for j in range(n)]},
                {},
                {("r1", f"i{j}"): ("retry", k) for j in range(n)},
                time_available=200,
            )
            model = build_mdp(job)
            r = check_cluster(model.text, state_bound=model.state_bound)
            assert r.status == "ok", r.message
            sizes[n, k] = r.states
    assert sizes[8, 4] < 400 and sizes[8, 4] < 5**8 / 100
    assert all(sizes[n, 1] < sizes[n, 2] < sizes[n, 4] for n in (2, 4, 8))


def test_the_hospital_meals_problem_has_no_recovery(tmp_path: Path) -> None:
    # a file without recovery lines makes no recovery model
    p = parse((PROBLEMS / "hospital-meals.mydsl").read_text(), "m.mydsl")
    assert not any(j.recovers for j in jobs_of(p, 1))


def test_solve_writes_the_end_time_distribution(tmp_path: Path) -> None:
    import contextlib
    import io
    import json

    from runner.cli import main

    out = tmp_path / "out"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        code = main(
            [
                "solve",
                str(PROBLEMS / "hospital-retry.mydsl"),
                "--out",
                str(out),
                "--generations",
                "4",
                "--population",
                "12",
            ]
        )
    assert code == 0
    assert (out / "end-time.png").stat().st_size > 0
    plan = json.loads((out / "plans" / "plan-1.json").read_text())
    assert plan["recovery"] is True
    p = parse((PROBLEMS / "hospital-retry.mydsl").read_text(), "hospital-retry.mydsl")
    assert plan_violations(p, plan) == []


def test_recovery_is_recorded_and_read_back() -> None:
    from runner.record.messages import problem_from_json, problem_message
    from runner.record.topics import fast_valid

    p = parse((PROBLEMS / "hospital-retry.mydsl").read_text(), "hospital-retry.mydsl")
    message = problem_message(p)
    assert fast_valid("/problem", message)
    r1 = message["problem"]["robots"][0]["capabilities"][0]
    assert r1["recovery"] == {"kind": "help", "amount": 5}
    assert "recovery" not in message["problem"]["robots"][2]["capabilities"][2]  # notify
    assert problem_from_json(message["problem"]) == p
    plain = problem_message(parse((PROBLEMS / "hospital.mydsl").read_text(), "h.mydsl"))
    assert all("recovery" not in c for r in plain["problem"]["robots"] for c in r["capabilities"])


@st.composite
def recovering_problems(draw: st.DrawFn) -> Problem:
    """Tiny problems with the allocation rules, some capability of which recovers."""
    problem = draw(small_problems(max_robots=3, max_mission=2, areas=False))
    problem = _recovering(draw, problem, draw(st.integers(10, 50)))
    if not any(c.recovery.kind != "continue" for r in problem.robots for c in r.capabilities):
        # about one in five: what the exhaustive tests cover (tests/test_exhaustive.py)
        first, *others = problem.robots
        line = draw(st.sampled_from([r for r in RECOVERY_LINES if r[0] != "continue"]))
        capability = dataclasses.replace(first.capabilities[0], recovery=Recovery(*line))
        first = dataclasses.replace(first, capabilities=(capability, *first.capabilities[1:]))
        problem = dataclasses.replace(problem, robots=(first, *others))
    return problem


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(recovering_problems(), st.integers(1, 3))
def test_the_search_comes_near_the_brute_forces_front_of_tiny_recovering_problems(
    problem: Problem, seed: int
) -> None:
    assume(count_allocations(problem) > 0)
    orders = sum(
        math.prod(math.factorial(len(t)) for t in a.tasks.values())
        for a in all_allocations(problem)
    )
    assume(orders <= 2_000)  # the brute force checks every order set by Storm
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    exact = brute_force(problem, KANOA)
    found = [c.vector for c in search(problem, mission, table, KANOA, Settings(seed=seed)).front]
    # nothing found beats the exact front (the search's values are Storm's, as the brute
    # force's), and it comes within 2% of its hypervolume
    assert not any(dominates(v, w) for v in found for w in exact), (found, exact)
    assert (found == [] and exact == []) or quality(found, exact).hypervolume_ratio >= 0.98
    recovers = any(c.recovery.kind != "continue" for r in problem.robots for c in r.capabilities)
    event(f"{len(exact)} points; recovers: {recovers}; the exact front: {_same(found, exact)}")
    reached(bool(exact) and recovers, "a non-empty front of a recovering problem")


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(recovering_jobs())
def test_the_explicit_builder_makes_storms_model_of_the_prism_text(job: Job) -> None:
    from kanoa.mdp import ModelLimit, check_explicit, explicit_model

    # robots whose clocks drift apart multiply the states: a drawn job can reach millions,
    # which Python explores for minutes (the bench measures those)
    try:
        explicit = explicit_model(job, max_states=50_000)
    except ModelLimit:
        event("over 50,000 states")
        reached(False, "a feasible job that recovers")
        return
    model = build_mdp(job)
    p = check_cluster(model.text, state_bound=model.state_bound)
    e = check_explicit(explicit)
    assert (p.status, e.status) == ("ok", "ok"), (p.message, e.message)
    assert (e.states, e.transitions, e.choices) == (p.states, p.transitions, p.choices)
    for field in ("feasible", "success", "idle", "travel"):
        a, b = getattr(e, field), getattr(p, field)
        assert (a is None) == (b is None), field
        if a is not None:
            assert math.isclose(a, b, abs_tol=1e-9), (field, a, b)
    event(f"recovers: {job.recovers}; states {'< 50' if p.states < 50 else '>= 50'}")
    # the recovery generator runs only for a job that recovers; an infeasible one stops at
    # its first step
    reached(job.recovers and p.is_feasible, "a feasible job that recovers")


def test_large_recovery_models_go_to_storms_builder_with_the_same_values() -> None:
    """Past EXPLICIT_RECOVERY_STATES the explicit builder hands the model to Storm's."""
    from kanoa.mdp import EXPLICIT_RECOVERY_STATES, Limits, run_check
    from runner.bench.models import synthetic_cluster
    from runner.bench.recovery import with_recovery

    job = with_recovery(synthetic_cluster(2, 16), ("retry", 3))
    explicit = run_check(job, Limits())
    prism = run_check(job, Limits(), builder="prism")
    assert explicit.states == prism.states > EXPLICIT_RECOVERY_STATES
    for field in ("feasible", "success", "idle", "travel"):
        assert math.isclose(getattr(explicit, field), getattr(prism, field), abs_tol=1e-9)


@pytest.mark.slow
def test_a_sweep_with_windows_and_retries_records_and_replays(tmp_path: Path) -> None:

    from runner.record import read_recording
    from runner.replay import replay

    (tmp_path / "s.yaml").write_text(
        f"name: s\nproblem: {PROBLEMS / 'hospital-meals.mydsl'}\nseeds: [1]\n"
        "search: {strategy: direct, population: 8, generations: 3}\n"
        "variants:\n  - name: lunch\n    mission: [m1, m2, m3, m7, m8]\n"
        "    robots: [r1, r2, r3]\n"
        "    axes: {retries: {tasks: [floor, sanitise], values: [2]}, window_width: [20]}\n"
    )
    done = sweep(str(tmp_path / "s.yaml"), "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    run = read_recording(tmp_path / "out" / "lunch-retry2-window20-s1.mcap")
    mission = {m["name"]: m for m in run["/problem"][0]["problem"]["mission"]}
    assert mission["m7"]["window"] == [40, 60] and "window" not in mission["m1"]
    robots = {r["name"]: r for r in run["/problem"][0]["problem"]["robots"]}
    floor = robots["r3"]["capabilities"][0]
    assert floor["recovery"] == {"kind": "retry", "amount": 2}
    assert any("on failure: retry 2" in m["text"] for m in run["/model"])
    plans = [p["plan"] for p in run["/front"][0]["points"]]
    assert plans and all(p["recovery"] is True for p in plans)
    report = replay(run)
    assert report.differences == () and report.models == len(run["/model"])
