"""The problem language: every construct parses into the expected model."""

from __future__ import annotations

import math

import pytest
from conftest import reference

from kanoa.language import parse, parse_file
from kanoa.model import AtomicTask, CompoundTask, ProblemError

ALL_CONSTRUCTS = """\
/* A block comment
   over two lines. */
ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0 description "start area")   // line comment
    b : (x 3.0 y 4.0)
    c : (x 6.0 y 8.0 description plain_word)
    d : (x .5 y -1.5e0)
    a to b, distance 5.0
    b to c, distance 7
    obstacle wall : rectangle (x 1.0 y 5.0) to (x -1.0 y 6.0)
TasksModel:
    lift : 2 robots needed at location c with criticality : true (description: "lift it")
    scan : 1 robots needed at location b
    wipe : 1 robots needed
    dry  : 1 robots needed (description: dry_floor)
    wash : subtasks [wipe, dry] at a consecutive: true
    job  : subtasks [scan, wash] with criticality: false ordered: true consecutive: false
           (description: "scan then wash")
RobotsModel:
    robots:
    r1: at initial location a has velocity 1.5
        can do (lift - time required: 2.0, success probability: 0.9,
                scan -time required: 1.0, success probability: 1.0)
    r2: at initial location b has velocity 2
        can do (lift - time required: 3.5, success probability: 0.8,
                wipe - time required: 1.0, success probability: 0.95,
                dry - time required: 1.0, success probability: 0.99)
    r3: at initial location c has velocity 0.5
        can do (scan - time required: 0.0, success probability: 0.0,
                wipe - time required: 2.0, success probability: 0.9,
                dry - time required: 2.0, success probability: 0.9,
                lift - time required: 1.0, success probability: 0.7)
Mission:
    m1: lift                                       ("own location")
    m2: atomic task scan at a - criticality "high"
    m3: compound task job
    m4: compound task job at b
    m5: compound task job at [c, a]
    m6: compound task job at b but [-, c]
    m7: compound task job as specified but [a, -] - criticality "low" ("mixed")
    time available: 60
    max idle: 12
    all robots work between x [-1.0, 10.0]
    all robots work in y greater than -5.0
    robot r1 work between y [-2.0, 9.0]
    robot r2 work in x lower than 8.0
    robot r3 work in x geq 0.0
    robot r3 work in y leq 9.0
    robot r1 work in x qeg -1.0
    all robot deployed
    allocate task m1 to robot r1
    allocate task scan to robot r3
    limit max number of tasks per robot to 6
    limit max number of tasks in robot r2 to 4
    minimum success probability: 0.25
    system: get 30 number of allocations
    system: evochecker population 40
    system: evochecker evaluations 400
}
"""


def test_every_construct_parses() -> None:
    p = parse(ALL_CONSTRUCTS, "all.mydsl")
    assert [loc.name for loc in p.locations] == ["a", "b", "c", "d"]
    assert p.location["a"].description == "start area"
    assert p.location["c"].description == "plain_word"
    assert (p.location["d"].x, p.location["d"].y) == (0.5, -1.5)
    assert p.path == {("a", "b"): 5.0, ("b", "c"): 7.0}
    (wall,) = p.obstacles
    assert (wall.x0, wall.y0, wall.x1, wall.y1) == (-1.0, 5.0, 1.0, 6.0)

    lift, scan, wipe, dry, wash, job = p.tasks
    assert lift == AtomicTask("lift", 2, "c", True, "lift it")
    assert scan == AtomicTask("scan", 1, "b")
    assert dry.description == "dry_floor" and wipe.location is None
    assert wash == CompoundTask("wash", ("wipe", "dry"), "a", consecutive=True)
    assert job == CompoundTask(
        "job", ("scan", "wash"), critical=False, ordered=True, description="scan then wash"
    )

    r1, r2, r3 = p.robots
    assert (r1.start, r1.velocity, r2.velocity) == ("a", 1.5, 2.0)
    assert r1.skills["scan"].time == 1.0 and r1.skills["scan"].success == 1.0
    assert r3.skills["scan"].success == 0.0 and not r1.can_do("wipe")

    forms = [m.form for m in p.mission]
    assert forms == [
        "atomic",
        "atomic_at",
        "compound",
        "compound_at",
        "compound_at_list",
        "compound_at_but",
        "compound_as_specified_but",
    ]
    m = {x.name: x for x in p.mission}
    assert m["m1"].description == "own location"
    assert m["m2"].criticality == "high" and m["m2"].location == "a"
    assert m["m5"].locations == ("c", "a")
    assert m["m6"].location == "b" and m["m6"].locations == (None, "c")
    assert m["m7"].locations == ("a", None) and m["m7"].criticality == "low"
    assert m["m7"].description == "mixed"

    c = p.constraints
    assert (c.time_available, c.max_idle, c.all_deployed) == (60, 12, True)
    assert (c.min_success, c.allocations, c.population, c.evaluations) == (0.25, 30, 40, 400)
    assert [(a.task, a.robot) for a in c.assignments] == [("m1", "r1"), ("scan", "r3")]
    assert c.task_limit("r2") == 4 and c.task_limit("r1") == 6
    areas = c.areas
    assert (areas[0].robot, areas[0].axis, areas[0].low, areas[0].high) == (None, "x", -1, 10)
    assert areas[1].low == -5.0 and areas[1].low_strict and areas[1].high == math.inf
    assert areas[3].robot == "r2" and areas[3].high == 8.0 and areas[3].high_strict
    assert areas[4].low == 0.0 and not areas[4].low_strict
    assert areas[5].high == 9.0 and not areas[5].high_strict
    assert areas[6].low == -1.0 and not areas[6].low_strict  # the original's 'qeg' spelling
    assert areas[1].contains(0, -4.9) and not areas[1].contains(0, -5.0)
    assert areas[4].contains(0.0, 0) and not areas[3].contains(8.0, 0)


def test_positions_point_at_tokens() -> None:
    p = parse(ALL_CONSTRUCTS, "all.mydsl")
    r2 = p.robot["r2"]
    line = ALL_CONSTRUCTS.splitlines()[r2.pos["velocity"].line - 1]
    assert line[r2.pos["velocity"].column - 1 :].startswith("2")
    m1_line = next(i for i, t in enumerate(ALL_CONSTRUCTS.splitlines(), 1) if "m1: lift" in t)
    assert (p.mission[0].pos["name"].line, p.mission[0].pos["name"].column) == (m1_line, 5)


@pytest.mark.parametrize(
    "parts", [("hospital", "hospital.mydsl"), ("hospital-var1", "hospital-var1.mydsl")]
)
def test_original_tool_files_parse_unchanged(parts: tuple[str, str]) -> None:
    p = parse_file(reference(*parts))
    assert p.constraints.time_available in (100, 150)
    assert all(isinstance(t, AtomicTask | CompoundTask) for t in p.tasks)


def test_reference_hospital_model() -> None:
    p = parse_file(reference("hospital", "hospital.mydsl"))
    assert len(p.locations) == 11 and len(p.robots) == 5 and len(p.mission) == 6
    assert len(p.paths) == 60
    assert p.path[("room3", "room1")] == 19.0 and p.path[("room1", "room3")] == 18.0
    assert p.robot["r5"].velocity == 2.0
    assert p.robot["r5"].skills["at3_sanit"].time == 3.0
    assert p.task["ct1_clean"].consecutive and not p.task["ct1_clean"].ordered
    assert p.task["ct2_patient"].ordered and not p.task["ct2_patient"].consecutive
    assert p.constraints.time_available == 100


def test_project_hospital_matches_the_paper(hospital_file) -> None:
    p = parse_file(hospital_file)
    assert len([x for x in p.locations if x.name.startswith("room")]) == 6
    assert len(p.robots) == 5 and len(p.mission) == 6
    assert p.constraints.time_available == 100


def test_deep_nesting_and_cycles_are_errors_not_crashes(hospital_file) -> None:
    base = hospital_file.read_text()
    chain = "".join(f"    c{i} : subtasks [c{i + 1}, floor]\n" for i in range(300))
    text = base.replace(
        "TasksModel:\n", "TasksModel:\n" + chain + "    c300 : subtasks [floor, notify]\n"
    )
    text = text.replace(
        "m6: compound task patient at room5",
        "m6: compound task patient at room5\n    m7: compound task c0 at room1",
    )
    with pytest.raises(ProblemError, match="nests more than 64 levels"):
        parse(text, "deep.mydsl")


def test_byte_order_mark_is_tolerated(tmp_path, hospital_file) -> None:
    path = tmp_path / "bom.mydsl"
    path.write_bytes(b"\xef\xbb\xbf" + hospital_file.read_bytes())
    assert parse_file(path).constraints.time_available == 100


def test_only_a_regular_file_of_bounded_size_is_read(tmp_path) -> None:
    """A FIFO would block its reader and a device never end: both are refused before they are
    opened, as is a file over the size cap, each in one line naming the file."""
    import os

    from cli_run import kanoa_process

    from kanoa.language import MAX_INPUT_BYTES, read_source

    fifo = tmp_path / "pipe.mydsl"
    os.mkfifo(fifo)
    for path, what in ((fifo, "problem file"), ("/dev/zero", "problem file")):
        with pytest.raises(ProblemError) as caught:
            parse_file(path)
        assert str(caught.value) == f"{path}: cannot read {what}: not a regular file"
    big = tmp_path / "big.yaml"
    big.write_text("x" * 11)
    with pytest.raises(ProblemError, match="larger than the 10 bytes an input file may have"):
        read_source(big, "sweep file", limit=10)
    assert read_source(big, "sweep file", limit=11) == "x" * 11
    assert MAX_INPUT_BYTES == 64 * 2**20
    # as a user meets them: one line, exit 2, at once (a process of its own, so that a reader
    # that blocked would fail the test at its timeout rather than hang the suite)
    for args in (("check", str(fifo)), ("sweep", "/dev/zero", "--dry-run")):
        done = kanoa_process(*args, timeout=120)
        assert done.returncode == 2 and done.stdout == "", done.stderr
        assert done.stderr.count("\n") == 1 and "not a regular file" in done.stderr
