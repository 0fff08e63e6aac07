"""Disjoint copies of a problem (kanoa/model/copies.py): each copy is the problem again, far away,
so the front of the copies is known from the problem's own."""

from __future__ import annotations

import dataclasses
import math

import pytest

from kanoa.language import parse, parse_file, validate
from kanoa.model import disjoint_copies, distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA
from kanoa.search import Settings, search

HOSPITAL_FRONT = [(0.418442886, 1, 57), (0.418442886, 2, 56)]


def test_copies_have_their_own_world_robots_and_mission(hospital_file) -> None:
    p = parse_file(hospital_file)
    q = disjoint_copies(p, 3)
    validate(q)
    m, mq = expand_mission(p), expand_mission(q)
    assert (len(q.robots), len(mq.instances)) == (3 * len(p.robots), 3 * len(m.instances))
    assert [r.name for r in q.robots[5:10]] == ["r1_2", "r2_2", "r3_2", "r4_2", "r5_2"]
    assert q.location["room1_3"].x == p.location["room1"].x + 600
    assert q.robot["r3_2"].start == "dock3_2"
    assert {c.task for c in q.robot["r3_2"].capabilities} == {"floor_2", "sanitise_2", "notify_2"}
    # within a copy every distance is the original's; the copies lie far apart
    d, dq = distances(p, needed_pairs(p, m.sites)), distances(q, needed_pairs(q, mq.sites))
    for a, b in needed_pairs(p, m.sites):
        assert dq(f"{a}_2", f"{b}_2") == d(a, b)
    assert dq("dock1", "room1_2") > 250
    assert disjoint_copies(p, 1) == p


def test_constraints_that_name_things_are_copied() -> None:
    text = """ProblemSpecification {
WorldModel:
    a : (x 1.0 y 1.0)
    b : (x 4.0 y 1.0)
TasksModel:
    t : 1 robots needed
RobotsModel:
    robots:
    r: at initial location a has velocity 1.0
        can do (t - time required: 1.0, success probability: 0.9)
    s: at initial location a has velocity 1.0
        can do (t - time required: 1.0, success probability: 0.9)
Mission:
    m: atomic task t at b
    time available: 50
    all robots work between x [0.0, 5.0]
    robot r work in y leq 3.0
    allocate task m to robot s
    limit max number of tasks in robot r to 1
}"""
    p = parse(text, "tiny.mydsl")
    q = disjoint_copies(p, 2, shift=100)
    validate(q)
    c = q.constraints
    assert {(a.robot, a.axis, a.low, a.high) for a in c.areas} == {
        ("r", "x", 0.0, 5.0),
        ("s", "x", 0.0, 5.0),
        ("r_2", "x", 100.0, 105.0),
        ("s_2", "x", 100.0, 105.0),
        ("r", "y", -math.inf, 3.0),
        ("r_2", "y", -math.inf, 3.0),
    }
    assert {(a.task, a.robot) for a in c.assignments} == {("m", "s"), ("m_2", "s_2")}
    assert {(t.robot, t.limit) for t in c.task_limits} == {("r", 1), ("r_2", 1)}
    with pytest.raises(ValueError, match="minimum success"):
        p2 = dataclasses.replace(p, constraints=dataclasses.replace(c, min_success=0.5))
        disjoint_copies(p2, 2)


def test_the_search_finds_the_known_front_of_two_hospital_copies(hospital_file) -> None:
    """Failure 1 - (1 - f)^2, idle and travel the sums of one point of each copy's front."""
    q = disjoint_copies(parse_file(hospital_file), 2)
    m = expand_mission(q)
    r = search(q, m, distances(q, needed_pairs(q, m.sites)), KANOA, Settings(seed=1))
    f = 1 - (1 - HOSPITAL_FRONT[0][0]) ** 2
    expected = sorted({(i + j, t + u) for _, i, t in HOSPITAL_FRONT for _, j, u in HOSPITAL_FRONT})
    found = sorted((c.vector[1], c.vector[2]) for c in r.front)
    assert found == expected
    assert all(math.isclose(c.vector[0], f, abs_tol=1e-8) for c in r.front)
