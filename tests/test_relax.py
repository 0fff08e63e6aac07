"""Graceful degradation (kanoa/pipeline/relaxation.py, `kanoa solve --relax`): the least relaxation,
found independently by a brute force over every plan, the criticality order of dropped tasks, and
plans that keep the rules of the relaxed problem."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
from pathlib import Path

import pytest
from branches import reached
from conftest import PROBLEMS, sweep
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from plan_rules import plan_violations
from strategies import small_problems
from test_exhaustive import brute_force

from kanoa.exact import exact_front
from kanoa.language import parse
from kanoa.mdp import evaluate
from kanoa.model import Problem, distances, expand_mission, needed_pairs
from kanoa.pipeline import CannotRelax, Change, drop_order, front_finder, relax
from kanoa.schedule import KANOA, all_allocations, count_allocations
from kanoa.search import Settings


def finder(problem: Problem):
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    return front_finder(table, KANOA, Settings(seed=1), 50_000), table


def hospital(time: int = 100, extra: str = "") -> Problem:
    text = (PROBLEMS / "hospital.mydsl").read_text()
    text = text.replace("time available: 100", f"time available: {time}\n{extra}")
    return parse(text, "hospital.mydsl")


@pytest.mark.slow
def test_the_hospital_gets_the_least_time_it_needs() -> None:
    front_of, table = finder(hospital(30))
    r = relax(hospital(30), front_of)
    assert r.changes == (Change("time available", 30, 37),)
    assert r.problem.constraints.time_available == 37
    # independently: the exact fronts at 36 and 37
    for t, points in ((36, 0), (37, 2)):
        p = hospital(t)
        assert len(exact_front(p, expand_mission(p), table, KANOA).points) == points


def test_a_feasible_problem_is_left_alone() -> None:
    front_of, _ = finder(hospital())
    assert relax(hospital(), front_of).changes == ()


@pytest.mark.slow
def test_max_idle_is_raised_when_time_alone_cannot_help() -> None:
    # the movers wait 1 for each other at best: max idle 0 admits no plan, whatever the time
    p = hospital(30, "max idle: 0")
    front_of, _ = finder(p)
    r = relax(p, front_of)
    assert r.changes == (Change("time available", 30, 37), Change("max idle", 0, 1))


def test_minimum_success_is_lowered_to_the_best_plans() -> None:
    p = hospital(100, "minimum success probability: 0.9")
    front_of, _ = finder(p)
    r = relax(p, front_of)
    (change,) = r.changes
    assert change.what == "minimum success probability" and change.before == 0.9
    assert math.isclose(change.after, 1 - 0.418442886, abs_tol=1e-8)
    assert change.after <= 1 - 0.418442886  # the best plan stays feasible
    assert front_of(r.problem)


def test_tasks_are_dropped_least_critical_first_and_critical_ones_only_when_asked() -> None:
    text = (PROBLEMS / "hospital.mydsl").read_text()
    text = text.replace('("move the bed in storage")', '- criticality "high"')
    text = text.replace('("move the trolley in the supply room")', '- criticality "low"')
    text = text.replace("time available: 100", "time available: 100\nmax idle: 0")
    # max idle 0 and no time bound to relax first: the movers' joint tasks must go
    p = dataclasses.replace(
        parse(text, "hospital.mydsl"),
    )
    assert drop_order(p) == ["m2", "m6", "m5", "m4", "m3"]
    assert drop_order(p, drop_critical=True)[-1] == "m1"
    c = dataclasses.replace(p.constraints, time_available=None)
    p = dataclasses.replace(p, constraints=c)
    front_of, _ = finder(p)
    r = relax(p, front_of)
    # max idle comes before dropping tasks: raised to the movers' least wait
    assert r.changes == (Change("max idle", 0, 1),)


def test_cannot_relax_says_so() -> None:
    one = """ProblemSpecification {
WorldModel:
    a: (x 0 y 0)
TasksModel:
    t: 1 robots needed with criticality: true
RobotsModel: robots:
    r1: at initial location a has velocity 1 can do (t - time required: 5, success probability: 0.9)
Mission:
    m1: atomic task t at a
time available: 3
}
"""
    p = parse(one, "one.mydsl")
    front_of, _ = finder(p)
    assert relax(p, front_of).changes == (Change("time available", 3, 5),)
    p = dataclasses.replace(
        p, robots=(dataclasses.replace(p.robots[0], capabilities=p.robots[0].capabilities),)
    )
    hopeless = parse(one.replace("allocate", "").replace("time available: 3", "max idle: 0"), "x")
    assert relax(hopeless, finder(hopeless)[0]).changes == ()


@st.composite
def too_little_time(draw: st.DrawFn) -> Problem:
    """A small problem with a short time available (mostly too short: the test wants it so),
    task times that are often fractional (a plan's steps take them rounded up), and global
    rules that leave some allocation."""
    p = draw(small_problems(max_robots=3, max_mission=2, areas=False))
    robots = tuple(
        dataclasses.replace(
            r,
            capabilities=tuple(
                dataclasses.replace(c, time=c.time + draw(st.sampled_from([0.5, 0.0])))
                for c in r.capabilities
            ),
        )
        for r in p.robots
    )
    c = dataclasses.replace(
        p.constraints, time_available=draw(st.integers(1, 8)), max_idle=None, min_success=None
    )
    p = dataclasses.replace(p, robots=robots, constraints=c)
    if count_allocations(p) == 0:  # the limits, `allocate` lines or deployment rule it all out
        c = dataclasses.replace(c, all_deployed=False, task_limits=(), assignments=())
        p = dataclasses.replace(p, constraints=c)
    return p


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(too_little_time())
def test_the_relaxed_time_is_the_least_a_brute_force_finds(problem: Problem) -> None:
    assume(count_allocations(problem) > 0)
    orders = sum(
        math.prod(math.factorial(len(t)) for t in a.tasks.values())
        for a in all_allocations(problem)
    )
    assume(orders <= 500)
    assume(not brute_force(problem, KANOA))  # infeasible as drawn
    front_of, table = finder(problem)
    try:
        r = relax(problem, front_of)
    except CannotRelax:
        # then no time at all helps: the brute force says so with the time lifted
        lifted = dataclasses.replace(
            problem, constraints=dataclasses.replace(problem.constraints, time_available=None)
        )
        assert not brute_force(lifted, KANOA)
        reached(False, "the least time checked by the brute force")
        return
    kinds = {c.what for c in r.changes}
    reached(kinds == {"time available"}, "the least time checked by the brute force")
    if kinds == {"time available"}:
        least = r.problem.constraints.time_available
        below = dataclasses.replace(
            problem, constraints=dataclasses.replace(problem.constraints, time_available=least - 1)
        )
        assert brute_force(r.problem, KANOA) and not brute_force(below, KANOA)
        event(f"time +{least - problem.constraints.time_available}")
    else:
        event(f"relaxed: {sorted(kinds)}")
    # every plan of the relaxed problem's front keeps its rules
    mission = expand_mission(r.problem)
    for point in exact_front(r.problem, mission, table, KANOA).points:
        ev = evaluate(r.problem, mission, table, point.allocation, point.orders, KANOA, plan=True)
        assert plan_violations(r.problem, ev.plan.to_json(), mission=mission) == []


def solve(*args: str) -> tuple[int, str, str]:
    from runner.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(["solve", *args])
        except SystemExit as e:  # argparse's refusal
            code = int(e.code or 0)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.slow
def test_solve_relax_writes_the_relaxation(tmp_path: Path) -> None:
    problem = tmp_path / "hospital.mydsl"
    problem.write_text(
        (PROBLEMS / "hospital.mydsl")
        .read_text()
        .replace("time available: 100", "time available: 30")
    )
    code, _, err = solve(str(problem), "--out", str(tmp_path / "plain"))
    assert code == 3 and "time available 30 is too short" in err
    assert "relaxation" not in (tmp_path / "plain" / "summary.json").read_text()
    code, out, _ = solve(str(problem), "--relax", "--out", str(tmp_path / "relaxed"))
    assert code == 0
    assert "relaxed: time available 30 -> 37" in out
    summary = json.loads((tmp_path / "relaxed" / "summary.json").read_text())
    assert summary["relaxation"] == [{"constraint": "time available", "from": 30, "to": 37}]
    plan = json.loads((tmp_path / "relaxed" / "plans" / "plan-1.json").read_text())
    assert plan["relaxation"] == summary["relaxation"]
    relaxed = parse(problem.read_text().replace("time available: 30", "time available: 37"), "x")
    relaxed = dataclasses.replace(relaxed, name="hospital")
    plan.pop("relaxation")
    assert plan_violations(relaxed, plan) == []


@pytest.mark.parametrize("value", ["drop", "everything"])
def test_a_bad_relax_value_is_one_line(tmp_path: Path, value: str) -> None:
    code, _, err = solve(str(PROBLEMS / "hospital.mydsl"), "--relax", value)
    assert code == 2 and err.count("\n") == 1 and "--relax" in err


def test_a_sweep_variant_with_relax_records_the_relaxation_and_replays(tmp_path: Path) -> None:

    from runner.record import read_recording
    from runner.replay import replay

    problem = tmp_path / "hospital.mydsl"
    problem.write_text(
        (PROBLEMS / "hospital.mydsl")
        .read_text()
        .replace("time available: 100", "time available: 30")
    )
    (tmp_path / "s.yaml").write_text(
        f"name: s\nproblem: {problem}\nseeds: [1]\n"
        "search: {strategy: direct, population: 8, generations: 3, relax: true}\n"
        "variants:\n  - name: movers\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
        "  - name: plain\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
        "    search: {relax: false}\n"
    )
    done = sweep(str(tmp_path / "s.yaml"), "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    run = read_recording(tmp_path / "out" / "movers-s1.mcap")
    (relaxation,) = run["/relaxation"]
    assert relaxation["changes"] == [{"constraint": "time available", "from": 30, "to": 37}]
    assert relaxation["problem"]["constraints"]["time_available"] == 37
    points = run["/front"][0]["points"]
    assert [p["objectives"]["idle"] for p in points] == [1, 2]
    indexes = [e["index"] for e in run["/evaluation"]]
    assert indexes == list(range(len(indexes)))  # the relaxed search's follow the first's
    stages = [m["stage"] for m in run["/timing"]]
    assert stages == ["distances", "search", "relaxation", "relaxed search", "plans", "total"]
    assert replay(run).differences == ()
    plain = read_recording(tmp_path / "out" / "plain-s1.mcap")
    assert "/relaxation" not in plain.messages and plain["/front"][0]["points"] == []
    assert "relax" not in plain["/run"][0]["params"]["search"]


def test_the_drop_order_ranks_every_criticality() -> None:
    """Least critical first (low, then none or an unknown word, then medium: any case), later
    tasks first among equals; critical ones (high or critical, or of a critical task type)
    never, or last when asked, later first."""
    text = """ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
TasksModel:
    note : 1 robots needed
    lift : 1 robots needed with criticality: true
RobotsModel:
  robots:
    r1: at initial location a has velocity 1.0
        can do (note - time required: 1.0, success probability: 0.9,
                lift - time required: 1.0, success probability: 0.9)
Mission:
    t1: atomic task note at a - criticality "Medium"
    t2: atomic task note at a
    t3: atomic task note at a - criticality "LOW"
    t4: atomic task lift at a
    t5: atomic task note at a - criticality "high"
    t6: atomic task note at a - criticality "Critical"
    t7: atomic task note at a
    t8: atomic task note at a - criticality "urgent"
}"""
    p = parse(text, "ranks.mydsl")
    assert drop_order(p) == ["t3", "t8", "t7", "t2", "t1"]
    assert drop_order(p, drop_critical=True) == ["t3", "t8", "t7", "t2", "t1", "t6", "t5", "t4"]


@pytest.mark.parametrize(
    ("success", "lowered"), [(0.1234567896, 0.123456789), (0.25, 0.25), (0.2500000004, 0.25)]
)
def test_the_lowered_minimum_success_is_never_above_the_best_plans(success, lowered) -> None:
    """Rounded to 9 decimals, down where rounding would go up (the best plan stays feasible),
    and left as it is where it has no more decimals."""
    text = f"""ProblemSpecification {{
WorldModel:
    a : (x 0.0 y 0.0)
TasksModel:
    note : 1 robots needed
RobotsModel:
  robots:
    r1: at initial location a has velocity 1.0
        can do (note - time required: 1.0, success probability: {success})
Mission:
    t1: atomic task note at a
    minimum success probability: 0.5
}}"""
    p = parse(text, "success.mydsl")
    front_of, _ = finder(p)
    (change,) = relax(p, front_of).changes
    assert change.what == "minimum success probability" and change.before == 0.5
    assert change.after == pytest.approx(lowered, abs=1e-12) and change.after <= success
    relaxed = dataclasses.replace(p.constraints, min_success=change.after)
    assert front_of(dataclasses.replace(p, constraints=relaxed))


def test_tasks_out_of_every_work_area_are_dropped_and_critical_ones_only_when_asked() -> None:
    """r1 works only beyond x 5: t2 and t3 are out of its reach whatever else is relaxed.
    Without drop_critical, t3 (critical) stays and nothing helps; with it, both go, and t1,
    dropped on the way, is put back."""
    text = """ProblemSpecification {
WorldModel:
    a : (x 10.0 y 0.0)
    b : (x 0.0 y 0.0)
    c : (x 0.0 y 1.0)
TasksModel:
    note : 1 robots needed
RobotsModel:
  robots:
    r1: at initial location a has velocity 1.0
        can do (note - time required: 1.0, success probability: 0.9)
Mission:
    t1: atomic task note at a
    t2: atomic task note at b - criticality "low"
    t3: atomic task note at c - criticality "critical"
    robot r1 work in x greater than 5.0
}"""
    p = parse(text, "drop.mydsl")
    front_of, _ = finder(p)
    with pytest.raises(CannotRelax) as e:
        relax(p, front_of)
    assert str(e.value) == (
        "no plan exists even with every constraint relaxed and every non-critical mission task "
        "dropped"
    )
    r = relax(p, front_of, drop_critical=True)
    assert r.changes == (Change("mission task", "t2", None), Change("mission task", "t3", None))
    assert [m.name for m in r.problem.mission] == ["t1"]
    assert [str(c) for c in r.changes] == ["mission task t2 dropped", "mission task t3 dropped"]


def test_a_change_reads_as_from_and_to() -> None:
    assert str(Change("time available", 100, 120)) == "time available 100 -> 120"
    assert str(Change("max idle", 0, None)) == "max idle 0 -> none"
    assert str(Change("minimum success probability", 0.9, 0.12345678912)) == (
        "minimum success probability 0.9 -> 0.123456789"
    )
    assert Change("max idle", 0, 1).to_json() == {"constraint": "max idle", "from": 0, "to": 1}
