"""Replanning after events (spec §10, kanoa/pipeline/replanning.py, `kanoa replan`): what was done
stays, a broken robot does nothing after it broke, and the whole plan, past and new, keeps §4."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
from pathlib import Path

import pytest
from branches import reached
from conftest import PROBLEMS
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from plan_rules import plan_violations
from strategies import small_problems

from kanoa.language import parse_file
from kanoa.mdp import evaluate
from kanoa.model import (
    AtomicTask,
    Capability,
    Problem,
    ProblemError,
    Recovery,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.pipeline import Event, ReplanError, check_plan, underway
from kanoa.schedule import KANOA, allocations, count_allocations, random_orders

HOSPITAL = PROBLEMS / "hospital.mydsl"


def replan(*args: str) -> tuple[int, str, str]:
    from runner.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(["replan", *args])
        except SystemExit as e:
            code = int(e.code or 0)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def front(tmp_path_factory) -> Path:
    """The hospital's front plans, by kanoa solve."""
    from runner.cli import main

    out = tmp_path_factory.mktemp("front")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["solve", str(HOSPITAL), "--out", str(out / "solve")]) == 0
    return out / "solve" / "plans"


def kept_steps(plan: dict, until: int) -> dict:
    """The steps that started before `until`, per robot."""
    return {r: [s for s in seq if s["start"] < until] for r, seq in plan["robots"].items()}


def test_cleaner_r3_breaks_at_15(front: Path, tmp_path: Path) -> None:
    events = tmp_path / "events.yaml"
    events.write_text("- {at: 15, robot: r3, event: broken}\n")
    code, out, err = replan(
        str(HOSPITAL), str(front / "plan-1.json"), str(events), "--out", str(tmp_path / "out")
    )
    assert code == 0, err
    assert "replanned at 15" in out
    original = json.loads((front / "plan-1.json").read_text())
    summary = json.loads((tmp_path / "out" / "replan.json").read_text())
    assert summary["broken"] == ["r3"]
    problem = parse_file(HOSPITAL)
    for path in sorted((tmp_path / "out" / "plans").glob("plan-*.json")):
        plan = json.loads(path.read_text())
        assert plan_violations(problem, plan) == [], path
        # r3 did m3/0 (13-14); its floor job in progress at 15 is not done
        assert [s["instance"] for s in plan["robots"]["r3"]] == ["m3/0"]
        assert all(s["end"] <= 15 for s in plan["robots"]["r3"])
        # everything else that started before 15 is as it was
        for r, steps in kept_steps(original, 15).items():
            if r != "r3":
                assert plan["robots"][r][: len(steps)] == steps
        new = [s for seq in plan["robots"].values() for s in seq if s["start"] >= 15]
        assert {s["instance"] for s in new} == set(summary["left"])


@pytest.mark.parametrize("k", [1, 2])
def test_an_event_that_changes_nothing_keeps_the_plan(front: Path, tmp_path: Path, k: int) -> None:
    """A delay of 0: some replanned plan is as good as the original on idle and travel (the
    hospital's two front plans: the same), and its rest fails no more often."""
    original = json.loads((front / f"plan-{k}.json").read_text())
    m1 = original["robots"]["r1"][0]
    events = tmp_path / "events.yaml"
    events.write_text(f"- {{at: {m1['end']}, robot: r1, instance: m1, event: delayed, by: 0}}\n")
    code, _, err = replan(
        str(HOSPITAL), str(front / f"plan-{k}.json"), str(events), "--out", str(tmp_path / "out")
    )
    assert code == 0, err
    o = original["objectives"]
    plans = [json.loads(p.read_text()) for p in (tmp_path / "out" / "plans").glob("*.json")]
    best = [
        p["objectives"]
        for p in plans
        if p["objectives"]["idle"] <= o["idle"] and p["objectives"]["travel"] <= o["travel"]
    ]
    assert best and all(b["failure_probability"] <= o["failure_probability"] for b in best)
    assert any((b["idle"], b["travel"]) == (o["idle"], o["travel"]) for b in best)


BAD = [
    ("- {at: 15, robot: r9, event: broken}", "robot 'r9' has no step in the plan"),
    ("- {at: -1, robot: r3, event: broken}", "'at' must be a time, a whole number >= 0"),
    ("- {at: 500, robot: r3, event: broken}", "time 500 is outside the plan (0 to 37)"),
    ("- {at: 5, robot: r3, instance: m9, event: failed}", "r3 has no step 'm9' in the plan"),
    ("- {at: 5, robot: r3, instance: m5/0, event: failed}", "r3 has no step 'm5/0'"),
    ("- {at: 30, robot: r3, instance: m3/0, event: delayed, by: 2}", "m3/0 of r3 was done at 14"),
    ("- {at: 5, robot: r3, event: exploded}", "unknown event 'exploded'"),
    ("- {at: 5, robot: r3, event: delayed, instance: m3/0}", "a delayed event needs 'by'"),
    ("- {at: 5, robot: r3, event: broken, colour: red}", "unknown key 'colour'"),
    ("[", "YAML syntax error"),
]


@pytest.mark.parametrize(("text", "message"), BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_events_are_one_line_and_nothing_is_written(
    front: Path, tmp_path: Path, text: str, message: str
) -> None:
    events = tmp_path / "events.yaml"
    events.write_text(text + "\n")
    code, _, err = replan(
        str(HOSPITAL), str(front / "plan-1.json"), str(events), "--out", str(tmp_path / "out")
    )
    assert code == 2 and err.count("\n") == 1, err
    assert message in err and str(events) in err, err
    assert not (tmp_path / "out").exists()


def _late_start(plan: dict) -> None:
    step = plan["robots"]["r3"][0]
    step["start"] += 1
    step["end"] += 1


def _swapped(plan: dict) -> None:
    steps = plan["robots"]["r3"]
    steps[0], steps[1] = steps[1], steps[0]


BAD_PLANS = [
    (_late_start, "r3's step 1 (m3/0) departs, arrives, starts and ends at"),
    (lambda p: p["robots"].update(r9=p["robots"].pop("r3")), "robot 'r9' of the plan"),
    (lambda p: p["robots"]["r3"][0].update(instance="m9"), "'m9' is not an instance"),
    (lambda p: p["robots"]["r3"][0].update(type="move"), "is a move at"),
    (_swapped, "the plan's orders break the"),
]


@pytest.mark.parametrize(
    ("edit", "message"), BAD_PLANS, ids=[str(i) for i in range(len(BAD_PLANS))]
)
def test_a_plan_that_is_not_the_problems_is_refused_in_one_line(
    front: Path, tmp_path: Path, edit, message: str
) -> None:
    plan = json.loads((front / "plan-1.json").read_text())
    edit(plan)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    events = tmp_path / "events.yaml"
    events.write_text("- {at: 15, robot: r1, event: broken}\n")
    code, _, err = replan(str(HOSPITAL), str(path), str(events), "--out", str(tmp_path / "out"))
    assert code == 2 and err.count("\n") == 1, err
    assert "not a plan of the problem" in err and message in err and str(path) in err, err
    assert not (tmp_path / "out").exists()


@st.composite
def replannable_problems(draw: st.DrawFn) -> Problem:
    """A small problem without time bounds, of mostly 3 robots that can do most atomic types
    (a broken one can then be replaced), with a mission task more (with a single instance,
    what stands at the replanning time is mostly all of it: nothing left to plan); task
    times often fractional (steps take them rounded up), some mission tasks in a time window
    (spec §7), now and then a person's help for robots that fail a joint task, each robot's
    taking its own time (spec §8); and global rules that leave some allocation."""
    fleet = draw(st.sampled_from([3, 3, 2, 1]))
    problem = draw(small_problems(max_robots=3, max_mission=2, areas=False, min_robots=fleet))
    types = [t.name for t in problem.tasks if isinstance(t, AtomicTask)]
    joint = {t.name for t in problem.tasks if isinstance(t, AtomicTask) and t.robots_needed > 1}
    helped = draw(st.booleans()) and draw(st.booleans())
    robots = []
    for r in problem.robots:
        own = tuple(
            dataclasses.replace(
                c,
                time=c.time + draw(st.sampled_from([0.5, 0.0])),
                recovery=Recovery("help", draw(st.integers(1, 4)))
                if helped and c.task in joint
                else c.recovery,
            )
            for c in r.capabilities
        )
        left_out = draw(st.lists(st.sampled_from(types), unique=True, max_size=len(types) - 1))
        added = tuple(
            Capability(t, 2.0, 0.9) for t in types if t not in left_out and not r.can_do(t)
        )
        robots.append(dataclasses.replace(r, capabilities=own + added))
    again = draw(st.sampled_from(problem.mission))
    mission = (*problem.mission, dataclasses.replace(again, name=f"m{len(problem.mission)}"))
    # a window opens late enough to make a robot wait, and closes late enough for a plan
    mission = tuple(
        dataclasses.replace(m, window=(opens, opens + draw(st.integers(20, 60))))
        if (opens := draw(st.sampled_from([None, None, 0, 3, 8]))) is not None
        else m
        for m in mission
    )
    c = dataclasses.replace(problem.constraints, time_available=None, max_idle=None)
    problem = dataclasses.replace(problem, robots=tuple(robots), mission=mission, constraints=c)
    if count_allocations(problem) == 0:  # the limits, `allocate` lines or deployment rule out all
        c = dataclasses.replace(c, all_deployed=False, task_limits=(), assignments=())
        problem = dataclasses.replace(problem, constraints=c)
    return problem


@st.composite
def plans_and_events(draw: st.DrawFn) -> tuple[Problem, dict, list[Event]]:
    problem = draw(replannable_problems())
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    seed = draw(st.integers(0, 50))
    try:
        allocation = allocations(problem, 1, seed)[0]
    except ProblemError:  # no valid allocation
        assume(False)
    orders = random_orders(mission, allocation, 1, seed=seed)[0]
    ev = evaluate(problem, mission, table, allocation, orders, KANOA, plan=True)
    assume(ev.feasible and ev.plan is not None)
    plan = ev.plan
    steps = [(r, s) for r, seq in plan.robots for s in seq]
    assume(steps)
    end = max(s.end for _, s in steps)
    # a robot breaks only where two others have each of its skills: most of the rest can
    # then be allocated, and the property reaches the replanned plan (not "no allocation")
    replaceable = {
        r.name
        for r in problem.robots
        if all(sum(o.can_do(t) for o in problem.robots if o is not r) >= 2 for t in r.skills)
    }
    events: list[Event] = []
    broken: list[Event] = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["broken", "delayed", "failed"]))
        r, s = draw(st.sampled_from(steps))
        # a robot breaks once (twice, the events are refused before anything is checked)
        if kind == "broken" and (r not in replaceable or any(e.robot == r for e in broken)):
            kind = "delayed"
        if kind == "broken":
            broken.append(Event(draw(st.integers(0, end)), r, "broken"))
            events.append(broken[-1])
        elif kind == "delayed":
            events.append(
                Event(
                    draw(st.integers(0, s.end)), r, "delayed", s.instance, draw(st.integers(0, 5))
                )
            )
        else:
            events.append(Event(draw(st.integers(s.start, s.end)), r, "failed", s.instance))
    return problem, plan, events


# what the property checks most: the merged plan of what stood and what was planned again
BRANCH = "a replanned plan checked"


# 100 examples, four in five of which replan: the replanning's search is what the time goes to
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(plans_and_events())
def test_replanned_plans_keep_the_past_and_the_rules(case) -> None:
    from kanoa.pipeline import merged
    from kanoa.search import Settings, search

    problem, plan, events = case
    if sum(e.kind == "broken" for e in events) > len(
        {e.robot for e in events if e.kind == "broken"}
    ):
        reached(False, BRANCH)
        return
    mission = expand_mission(problem)
    # every plan kanoa makes is one check_plan accepts (the earliest schedule of its orders)
    check_plan(problem, mission, distances(problem, needed_pairs(problem, mission.sites)), plan)
    try:
        state = underway(problem, mission, plan, events)
    except ReplanError as e:
        event(f"refused: {str(e).split(':')[0][:30]}")
        reached(False, BRANCH)
        return
    rest_mission = expand_mission(state.problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    original = dict(plan.robots)
    for r, kept in state.kept.items():
        for k, step in zip(kept, original[r], strict=False):
            # what stands is the plan's step, its end moved by a delay or cut by a failure
            assert (k.step.instance, k.step.start) == (step.instance, step.start)
        if r in state.broken:
            when = next(e.at for e in events if e.kind == "broken" and e.robot == r)
            assert all(k.step.end <= when for k in kept)
    if not rest_mission.instances:
        event("nothing left")
        reached(False, BRANCH)
        return
    try:
        result = search(
            state.problem, rest_mission, table, KANOA, Settings(seed=1, population=8, generations=5)
        )
    except ProblemError as e:  # no allocation for the rest (a broken robot was needed)
        event(f"no allocation: {type(e).__name__}")
        reached(False, BRANCH)
        return
    if not result.front:
        event("no plan for the rest")
        reached(False, BRANCH)
        return
    c = result.front[0]
    new = evaluate(
        state.problem, rest_mission, table, c.allocation, c.orders, KANOA, plan=True
    ).plan
    body = merged(state, new)
    whole = {
        "format": "kanoa-plan/1",
        "problem": problem.name,
        "semantics": "kanoa",
        "feasible": True,
        **body,
    }
    # a broken robot's `allocate` lines and `all robot deployed` cannot hold any more
    c = problem.constraints
    judged = dataclasses.replace(
        problem,
        constraints=dataclasses.replace(
            c,
            assignments=tuple(a for a in c.assignments if a.robot not in state.broken),
            all_deployed=c.all_deployed and not state.broken,
        ),
    )
    violations = [v for v in plan_violations(judged, whole) if not v.startswith("objectives")]
    assert violations == [], (violations, body, events)
    for r in state.broken:
        when = next(e.at for e in events if e.kind == "broken" and e.robot == r)
        assert all(s["end"] <= when for s in body["robots"].get(r, []))
    event(f"replanned: {len(rest_mission.instances)} left")
    reached(True, BRANCH)


def test_a_broken_mover_leaves_no_plan_until_the_moves_are_dropped(
    front: Path, tmp_path: Path
) -> None:
    events = tmp_path / "events.yaml"
    events.write_text("- {at: 5, robot: r1, event: broken}\n")
    args = [str(HOSPITAL), str(front / "plan-1.json"), str(events)]
    code, _, err = replan(*args, "--out", str(tmp_path / "plain"))
    assert code == 3 and "no feasible plan for the rest of the mission" in err
    code, out, _ = replan(*args, "--relax", "--out", str(tmp_path / "relaxed"))
    assert code == 0
    assert "relaxed: mission task m2 dropped" in out and "relaxed: mission task m1 dropped" in out
    summary = json.loads((tmp_path / "relaxed" / "replan.json").read_text())
    assert summary["relaxation"] == [
        {"constraint": "mission task", "from": "m2", "to": None},
        {"constraint": "mission task", "from": "m1", "to": None},
    ]
    plan = json.loads((tmp_path / "relaxed" / "plans" / "plan-1.json").read_text())
    assert "r1" not in plan["robots"] and "r2" not in plan["robots"]
    assert (tmp_path / "relaxed" / "gantt.png").stat().st_size > 0


def test_a_critical_move_is_dropped_only_with_drop_critical(front: Path, tmp_path: Path) -> None:
    """The same broken mover, the bed's move critical (`- criticality "high"`): --relax
    drops the trolley's move but may not drop the bed's, and says so in one line; --relax
    drop-critical drops both."""
    text = HOSPITAL.read_text().replace('("move the bed in storage")', '- criticality "high"')
    (tmp_path / "critical").mkdir()
    problem = tmp_path / "critical" / "hospital.mydsl"
    problem.write_text(text)
    events = tmp_path / "events.yaml"
    events.write_text("- {at: 5, robot: r1, event: broken}\n")
    args = [str(problem), str(front / "plan-1.json"), str(events)]
    code, _, err = replan(*args, "--relax", "--out", str(tmp_path / "kept"))
    assert code == 2 and (
        "no plan exists even with every constraint relaxed and every non-critical mission task "
        "dropped"
    ) in " ".join(err.split())
    code, out, err = replan(*args, "--relax", "drop-critical", "--out", str(tmp_path / "out"))
    assert code == 0, err
    assert "relaxed: mission task m2 dropped" in out and "relaxed: mission task m1 dropped" in out
    summary = json.loads((tmp_path / "out" / "replan.json").read_text())
    assert summary["relaxation"] == [
        {"constraint": "mission task", "from": "m2", "to": None},
        {"constraint": "mission task", "from": "m1", "to": None},
    ]


def test_a_replanned_plan_with_recovery_has_its_expected_objectives(tmp_path: Path) -> None:
    """The hospital whose cleaners retry: the failure of what is still to come is the expected
    one under recovery (far below the plan's own 0.2526 without retries), the plan says so."""
    from runner.cli import main

    problem = PROBLEMS / "hospital-retry.mydsl"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["solve", str(problem), "--out", str(tmp_path / "solve")]) == 0
    events = tmp_path / "events.yaml"
    events.write_text("- {at: 15, robot: r3, event: broken}\n")
    plan = tmp_path / "solve" / "plans" / "plan-1.json"
    code, _, err = replan(str(problem), str(plan), str(events), "--out", str(tmp_path / "out"))
    assert code == 0, err
    written = json.loads((tmp_path / "out" / "plans" / "plan-1.json").read_text())
    assert written["recovery"] is True
    assert 0 < written["objectives"]["failure_probability"] < 0.1
    rules = [v for v in plan_violations(parse_file(problem), written) if "objectives" not in v]
    assert rules == [], rules


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, "not a kanoa plan file (format 'kanoa-plan/9', expected 'kanoa-plan/1')"),
        ("[" * 100_000 + "]" * 100_000, "not a kanoa plan file (nested too deeply to read)"),
        ('{"problem": "hospital", "objectives": []}', "not a kanoa plan file ("),
    ],
    ids=["format", "nesting", "shape"],
)
def test_a_file_that_is_no_kanoa_plan_is_one_line(
    front: Path, tmp_path: Path, text: str | None, message: str
) -> None:
    if text is None:  # a real plan of another format version
        plan = json.loads((front / "plan-1.json").read_text())
        text = json.dumps({**plan, "format": "kanoa-plan/9"})
    path = tmp_path / "plan.json"
    path.write_text(text)
    events = tmp_path / "events.yaml"
    events.write_text("- {at: 15, robot: r1, event: broken}\n")
    code, _, err = replan(str(HOSPITAL), str(path), str(events), "--out", str(tmp_path / "out"))
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"error: {path}: {message}"), err
    assert not (tmp_path / "out").exists()
