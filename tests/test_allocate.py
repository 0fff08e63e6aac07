"""Allocations: exact counts, uniform distinct samples, validity with reasons."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
from branches import reached
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import small_problems

from kanoa.language import parse, parse_file
from kanoa.model import AtomicTask, Capability, Problem, ProblemError, expand_mission
from kanoa.schedule import (
    Allocation,
    allocation_rules,
    allocations,
    count_allocations,
    is_valid_allocation,
    sub_problem,
)


def hospital(hospital_file) -> Problem:
    return parse_file(hospital_file)


def test_hospital_count(hospital_file) -> None:
    # The moves need both r1 and r2; each of 12 cleaning instances goes to r3, r4 or r5.
    assert count_allocations(parse_file(hospital_file)) == 3**12 == 531441


def test_hospital_samples_are_valid_distinct_and_reproducible(hospital_file) -> None:
    p = parse_file(hospital_file)
    first = allocations(p, 1000, seed=7)  # its speed is measured by `make bench`
    assert len(first) == len(set(first)) == 1000
    assert all(is_valid_allocation(p, a) for a in first)
    assert allocations(p, 1000, seed=7) == first
    assert allocations(p, 1000, seed=8) != first
    # spread: every cleaner gets each room's notify task in some sample
    assert {a.of["m4/0"] for a in first} == {("r3",), ("r4",), ("r5",)}
    assert all(a.of["m1"] == ("r1", "r2") for a in first)


def test_global_rules_are_counted_exactly(hospital_file) -> None:
    p = parse_file(hospital_file)
    rules = allocation_rules(p)
    deployed = dataclasses.replace(rules, all_deployed=True)
    # inclusion-exclusion over the three cleaners
    assert count_allocations(p, deployed) == 3**12 - 3 * 2**12 + 3
    limited = dataclasses.replace(rules, limits={"r3": 2, "r4": 2})
    expected = sum(
        __import__("math").comb(12, a) * __import__("math").comb(12 - a, b)
        for a in range(3)
        for b in range(3)
    )
    assert count_allocations(p, limited) == expected == 4579
    sample = allocations(p, 500, seed=1, rules=limited)
    assert len(set(sample)) == 500
    assert all(is_valid_allocation(p, a, limited) for a in sample)


def _constrained(path, extra: str) -> str:
    return path.read_text().replace("time available: 100", f"time available: 100\n{extra}")


def _with_constraints(path, extra: str) -> Problem:
    return parse(_constrained(path, extra), "hospital.mydsl")


def test_constraint_lines_shape_the_space(hospital_file) -> None:
    p = _with_constraints(hospital_file, "allocate task m3 to robot r5")
    assert count_allocations(p) == 3**9
    assert all("r5" in a.of["m3/1/0"] for a in allocations(p, 50, seed=1))
    p = _with_constraints(
        hospital_file, "allocate task at4_notify to robot r3".replace("at4_notify", "notify")
    )
    assert count_allocations(p) == 3**8
    # r5 works only right of x = 14.5: rooms 3 and 4 (x 15) but not rooms 2 and 5 (x 14)
    p = _with_constraints(hospital_file, "robot r5 work in x greater than 14.5")
    assert count_allocations(p) == 3**6 * 2**6
    p = _with_constraints(hospital_file, "limit max number of tasks per robot to 4")
    assert count_allocations(p) == 34650  # 12! / (4! 4! 4!)


def test_small_space_is_returned_whole(hospital_file) -> None:
    p = _with_constraints(hospital_file, "all robots work in y greater than 6.0")
    # rooms 4, 5 and 6 are now out of reach: the move in room6 has no robot
    with pytest.raises(ProblemError, match=r"no allocation satisfies .* m2 needs 2 robot") as e:
        allocations(p, 10)
    assert (e.value.line, e.value.pos.token) == (_line_of(hospital_file, "", "m2:"), "m2")
    text = hospital_file.read_text()
    for room in ("m4", "m5", "m6"):
        text = "\n".join(x for x in text.splitlines() if not x.strip().startswith(f"{room}:"))
    p = parse(text, "small.mydsl")
    assert count_allocations(p) == 27
    got = allocations(p, 100, seed=3)
    assert len(set(got)) == 27


def test_over_constrained_problems_name_the_rule(hospital_file) -> None:
    p = _with_constraints(hospital_file, "limit max number of tasks per robot to 3")
    with pytest.raises(ProblemError, match="task limits") as e:
        allocations(p, 5)
    extra = "limit max number of tasks per robot to 3"
    assert (e.value.line, e.value.pos.token) == (_line_of(hospital_file, extra, "limit"), "3")
    extra = (
        "allocate task m1 to robot r1\nall robot deployed\n"
        "limit max number of tasks in robot r3 to 0"
    )
    with pytest.raises(ProblemError, match="all robot deployed") as e:
        allocations(_with_constraints(hospital_file, extra), 5)
    assert e.value.line == _line_of(hospital_file, extra, "all robot")


def _line_of(path, extra: str, start: str) -> int:
    """The 1-based line, in the file with `extra` constraints, that starts with `start`."""
    lines = _constrained(path, extra).splitlines()
    return next(n for n, x in enumerate(lines, 1) if x.strip().startswith(start))


def test_is_valid_allocation_explains(hospital_file) -> None:
    p = parse_file(hospital_file)
    good = allocations(p, 1, seed=0)[0]
    pairs = dict(good.robots)
    cases = {
        "robots needed": {**pairs, "m1": ("r1",)},
        "capability": {**pairs, "m3/0": ("r1",)},
        "instances": {k: v for k, v in pairs.items() if k != "m2"},
    }
    for rule, of in cases.items():
        verdict = is_valid_allocation(p, Allocation(tuple(of.items())))
        assert not verdict and verdict.rule == rule, verdict
        assert verdict.reason
    limited = _with_constraints(hospital_file, "limit max number of tasks in robot r5 to 1")
    all_r5 = Allocation(tuple((k, v if k in ("m1", "m2") else ("r5",)) for k, v in pairs.items()))
    verdict = is_valid_allocation(limited, all_r5)
    assert verdict.rule == "task limit" and "r5 has 12" in verdict.reason


def brute_force(problem: Problem) -> list[Allocation]:
    mission = expand_mission(problem)
    robots = [r.name for r in problem.robots]
    per_instance = [
        list(itertools.combinations(robots, i.robots_needed)) for i in mission.instances
    ]
    rules = allocation_rules(problem, mission)
    out = []
    for choice in itertools.product(*per_instance):
        a = Allocation(tuple(zip([i.id for i in mission.instances], choice, strict=True)))
        if is_valid_allocation(problem, a, rules):
            out.append(a)
    return out


# the brute force tries every robot set for every instance: at most this many allocations
BRUTE_FORCE_SIZE = 729


@st.composite
def capable_problems(draw: st.DrawFn) -> Problem:
    """A small problem of 3 robots, or 2, that can do most atomic types (most small problems
    leave one allocation or none, nothing to count or to sample from), its mission cut to
    what the brute force enumerates quickly."""
    # mostly 3 robots: 2 leave a joint instance one robot set
    fleet = draw(st.sampled_from([3, 3, 2]))
    problem = draw(small_problems(max_robots=3, max_mission=3, min_robots=fleet))
    types = [t.name for t in problem.tasks if isinstance(t, AtomicTask)]
    robots = []
    for r in problem.robots:
        left_out = draw(st.lists(st.sampled_from(types), unique=True, max_size=len(types) - 1))
        added = tuple(
            Capability(t, 2.0, 0.9) for t in types if t not in left_out and not r.can_do(t)
        )
        robots.append(dataclasses.replace(r, capabilities=r.capabilities + added))
    # one more mission task or two, copies of drawn ones (hypothesis draws one task mostly)
    again = draw(st.lists(st.sampled_from(problem.mission), min_size=1, max_size=2))
    copies = tuple(
        dataclasses.replace(m, name=f"m{len(problem.mission) + k}") for k, m in enumerate(again)
    )
    problem = dataclasses.replace(problem, robots=tuple(robots), mission=problem.mission + copies)
    n = len(problem.robots)
    for k in range(len(problem.mission), 1, -1):
        part = sub_problem(problem, [m.name for m in problem.mission[:k]], None)
        sets = [math.comb(n, i.robots_needed) for i in expand_mission(part).instances]
        if math.prod(sets) <= BRUTE_FORCE_SIZE:
            return part
    return sub_problem(problem, [problem.mission[0].name], None)


@settings(max_examples=60, deadline=None)
@given(capable_problems())
def test_count_agrees_with_brute_force(problem: Problem) -> None:
    everything = brute_force(problem)
    # one allocation or none: nothing to sample from, and a count of one proves little
    reached(len(everything) > 1, "several allocations")
    assert count_allocations(problem) == len(everything)
    if everything:
        got = allocations(problem, 5, seed=11)
        assert len(got) == len(set(got)) == min(5, len(everything))
        assert set(got) <= set(everything)
        assert allocations(problem, 5, seed=11) == got
        assert set(allocations(problem, len(everything) + 1)) == set(everything)
    else:
        with pytest.raises(ProblemError, match="no allocation satisfies"):
            allocations(problem, 5)


# a hang is the failure looked for: enumerating the 12! allocations would take hours
@pytest.mark.timeout(300)
def test_deployment_of_many_robots_is_counted_quickly(hospital_file) -> None:
    # 12 cleaners for the 12 cleaning instances, each deployed: every cleaner gets exactly one.
    cleaner = (
        "    c{k}: at initial location dock3 has velocity 1.0\n"
        "        can do (floor - time required: 5.0, success probability: 0.99,\n"
        "                sanitise - time required: 4.0, success probability: 0.99,\n"
        "                notify - time required: 1.0, success probability: 0.99)\n"
    )
    text = _constrained(hospital_file, "all robot deployed")
    text = text.replace("\nMission:", "".join(cleaner.format(k=k) for k in range(9)) + "\nMission:")
    p = parse(text, "clones.mydsl")
    assert len(p.robots) == 14
    assert count_allocations(p) == math.factorial(12)
    got = allocations(p, 50, seed=2)
    assert len(set(got)) == 50 and all(is_valid_allocation(p, a) for a in got)


def test_thousands_of_instances_need_no_deep_recursion(hospital_file) -> None:
    rooms = "\n".join(f"    x{i}: compound task patient at room{2 + i % 4}" for i in range(400))
    text = _constrained(hospital_file, "limit max number of tasks in robot r3 to 10")
    p = parse(text.replace("    time available: 100", f"{rooms}\n    time available: 100"), "x")
    assert len(expand_mission(p).instances) > 800
    assert count_allocations(p) > 2**800
    assert all(is_valid_allocation(p, a) for a in allocations(p, 3, seed=1))
