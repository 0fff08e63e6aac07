"""Earlier dialects of the KANOA language (kanoa/language/dialects.py): the original tool's example
of each dialect read into the same problem model, what each construct means, the notes, and the
one-line errors of what is really wrong."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import PROBLEMS, reference

from kanoa.language import parse, parse_file, parse_tree
from kanoa.model import AtomicTask, CompoundTask, ProblemError, expand_mission

# Per example of ../shared/reference/kanoa/dialects/examples: its summary (locations, robots,
# task types, instances), and what `kanoa check` then says (None: ok; else the error's start).
EXAMPLES = {
    "capabilities-example1.mydsl": (
        ["room3", "room5", "l1", "l2"],
        ["r1", "r5"],
        ["ct1_clean", "ct2_patient", "at1_move", "at2_floor", "at3_sanit", "at4_notify"],
        ["m3/0", "m3/1/0", "m3/1/1", "m5/0", "m5/1/0", "m5/1/1"],
        # the original ignored velocity; here a robot that cannot move is a defect
        ":38:44: velocity of robot 'r5' must be positive, not 0",
    ),
    "preallocated-1.mydsl": (["room6"], ["r6"], ["at6", "ct6"], ["m11/0"], None),
    "thesis-newhospital.mydsl": (
        ["l1", "l2"],
        ["r1"],
        ["at1", "at2", "at3", "ct1", "ct2", "ct3"],
        ["m1", "m2/0", "m2/1", "m3", "m4/0", "m4/1"],
        ":8:9: 'at1' needs 2 robots but only 1 can do it (r1)",
    ),
}


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_each_dialect_example_is_read_into_the_problem_model(name: str) -> None:
    path = reference("dialects", "examples", name)
    locations, robots, tasks, instances, problem_with_it = EXAMPLES[name]
    notes: list[str] = []
    problem = parse_file(path, notes=notes, check=False)
    assert [loc.name for loc in problem.locations] == locations
    assert [r.name for r in problem.robots] == robots
    assert [t.name for t in problem.tasks] == tasks
    assert [i.id for i in expand_mission(problem).instances] == instances
    assert notes[0].startswith("read in an earlier dialect of the KANOA language (")
    done = subprocess.run(
        [sys.executable, "-m", "runner.cli", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = done.stderr.strip().splitlines()
    assert lines[0] == f"note: {path}: {notes[0]}"
    if problem_with_it is None:
        assert done.returncode == 0 and len(lines) == len(notes)
    else:
        assert done.returncode == 2
        assert lines[-1] == f"error: {path}{problem_with_it}"


def test_the_thesis_dialects_constraints_mean_what_they_say() -> None:
    path = reference("dialects", "examples", "thesis-newhospital.mydsl")
    notes: list[str] = []
    problem = parse_file(path, notes=notes, check=False)
    c = problem.constraints
    assert (c.time_available, c.evaluations, c.min_success) == (1, 200, 0.9)
    assert [(a.robot, a.axis, a.low, a.high) for a in c.areas] == [
        ("r1", "x", 3.0, float("inf")),
        (None, "y", float("-inf"), 2.0),
    ]
    assignments = [(a.task, a.robot) for a in c.assignments]
    assert assignments == [("at1", "r1"), ("m1", "r1"), ("at1", "r1")]
    assert [(t.robot, t.limit) for t in c.task_limits] == [(None, 2), ("r1", 2)]
    [r1] = problem.robots
    assert [(s.task, s.time, s.success) for s in r1.capabilities] == [
        ("at1", 1.0, 0.95),
        ("at2", 1.0, 0.999),  # 99.9%, exactly
    ]
    at1, ct2, ct3 = problem.task["at1"], problem.task["ct2"], problem.task["ct3"]
    assert isinstance(at1, AtomicTask) and (at1.robots_needed, at1.location) == (2, "l1")
    assert isinstance(ct2, CompoundTask) and (ct2.consecutive, ct2.ordered) == (True, False)
    assert isinstance(ct3, CompoundTask) and (ct3.ordered, ct3.consecutive) == (True, False)
    assert [(p.source, p.target, p.distance) for p in problem.paths] == [("l1", "l2", 3.5)]
    ignored = [n for n in notes if "ignored" in n]
    assert len(ignored) == 3  # two task times, the closest-robot heuristic
    why = "is ignored: task times (windows, spec §7) are not yet part of the language"
    assert ignored[:2] == [
        f"line 34: the start time of at1 {why}",
        f"line 35: the end time of m1 {why}",
    ]
    assert any(n.startswith("line 40: 'allocate all tasks to closest robot'") for n in ignored)


# A small problem in the position-and-rate dialect, written here (no ../shared needed).
RATE = """ProblemSpecification{
    WorldModel:
     a : (x 0.0 y 0.0),
     b : (x 3.0 y 4.0),
    TasksModel:
     wipe : 1 robot needed at location b,
     lift : 2 robots needed at location a,
     job : subtasks [wipe] constraint: ordered
    RobotsModel:
     r1 : at initial position a has velocity 1.0 with capabilities
        (wipe -required time: 2.0, success rate: 90.0%,
         lift -required time: 1.0, success rate: 80.0%)
     r2 : at initial position a has velocity 2.0 with capabilities
        (lift -required time: 1.0, success rate: 50.0%)
    Mission :
        m1 : compound task job,
        m2 : atomic task lift
        objectives:
            minimiseTravel
        constraints:
            rate of success greater than 30.0,
            allocate atomic task wipe to robot r1,
        parameters:
            time: 60
}"""


def test_a_problem_in_the_rate_dialect_is_solvable_as_today() -> None:
    """Percentages become probabilities, a one-subtask compound task is one instance, and the
    problem validates and expands like one written today."""
    notes: list[str] = []
    problem = parse(RATE, "rate.mydsl", notes=notes)
    assert [(r.name, [(c.task, c.success) for c in r.capabilities]) for r in problem.robots] == [
        ("r1", [("wipe", 0.9), ("lift", 0.8)]),
        ("r2", [("lift", 0.5)]),
    ]
    assert (problem.constraints.time_available, problem.constraints.min_success) == (60, 0.3)
    assert [i.id for i in expand_mission(problem).instances] == ["m1/0", "m2"]
    assert notes[1].startswith("objectives minimiseTravel: kanoa always minimises")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "rate of success greater than",
            "rate of success lower than",
            "rate.mydsl:21:29: a rate of success lower than a bound is no requirement",
        ),
        ("minimiseTravel", "minimiseCost", "rate.mydsl:19:13: unknown objective 'minimiseCost'"),
        (
            "success rate: 90.0%,",
            "success rate: 90.0,",
            "rate.mydsl:11:54: unexpected ','; expected '%'",
        ),
    ],
)
def test_what_is_really_wrong_in_a_dialect_is_one_error_at_its_token(
    old: str, new: str, message: str
) -> None:
    with pytest.raises(ProblemError) as e:
        parse(RATE.replace(old, new, 1), "rate.mydsl")
    assert str(e.value).startswith(message), str(e.value)


CAPABILITIES = """ProblemSpecification{
    WorldModel:
        a : ( x 0.0 y 0.0 )
    TasksModel:
        wipe : 1 robots needed
        lift : 1 robots needed
    RobotsModel:
      capabilities:
        c1: can do atomic tasks wipe
        c2: can do atomic tasks lift
      robots:
        r1: at initial location a has velocity 1.0
            with capabilities c1 can do
            (wipe - time required: 1.0, success probability: 0.9,
             lift - time required: 1.0, success probability: 0.9)
    Missions:
        m1: atomic task wipe at a
    QoS:
        time available: 10
}"""


def test_capabilities_sections_are_checked_against_what_robots_do() -> None:
    with pytest.raises(ProblemError) as e:
        parse(CAPABILITIES, "caps.mydsl")
    assert str(e.value) == (
        "caps.mydsl:15:14: robot r1 can do 'lift', which none of its capabilities includes"
    )
    notes: list[str] = []
    fixed = parse(
        CAPABILITIES.replace("with capabilities c1 can", "with capabilities c1, c2 can"),
        notes=notes,
    )
    assert [c.task for c in fixed.robots[0].capabilities] == ["wipe", "lift"]
    assert notes == [
        "read in an earlier dialect of the KANOA language (capabilities sections, "
        "with capabilities)"
    ]
    with pytest.raises(ProblemError) as e:
        parse(CAPABILITIES.replace("capabilities c1 can", "capabilities c9 can"), "caps.mydsl")
    assert str(e.value) == "caps.mydsl:13:31: unknown capability 'c9'"


def test_todays_files_are_read_as_before_with_todays_errors() -> None:
    """No file in today's language goes through the dialects, and a syntax error in one is
    still reported as today's grammar sees it (unless the dialects read further)."""
    for path in sorted(PROBLEMS.glob("*.mydsl")):
        notes: list[str] = []
        parse_file(path, notes=notes)
        assert notes == [], path
    text = (PROBLEMS / "hospital.mydsl").read_text()
    for old, new in (("RobotsModel:", "RobotModel:"), ("x 5.0", "x 5.0,"), ("0.99,", "0.99")):
        broken = text.replace(old, new, 1)
        with pytest.raises(ProblemError) as today:
            parse_tree(broken, "h.mydsl")  # today's grammar alone
        with pytest.raises(ProblemError) as e:
            parse(broken, "h.mydsl")
        assert str(e.value) == str(today.value)


def test_a_path_given_again_with_the_same_distance_is_accepted() -> None:
    """One of the original tool's files repeats its paths with the same distances: accepted;
    another distance for the same path stays an error (tests/test_language_errors.py)."""
    text = (PROBLEMS / "hospital.mydsl").read_text()
    line = next(x for x in text.splitlines() if x.strip().startswith("room1 to room2"))
    again = text.replace(line, f"{line}\n{line}", 1)
    problem = parse(again, "again.mydsl")
    assert [(p.source, p.target) for p in problem.paths].count(("room1", "room2")) == 2
