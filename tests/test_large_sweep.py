"""sweeps/large.yaml and its problems (sweeps/large/): what make.py writes is what is committed,
each floor is one connected mission within every robot's reach, and the sweep scores each
variant against the best-known front committed beside it."""

from __future__ import annotations

import importlib.util
import sys

import pytest
from conftest import ROOT

from kanoa.language import parse_file
from kanoa.model import distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA, allocation_rules, earliest_arrivals, independent_parts
from runner.files.fronts import read_front
from runner.sweep import expand, load_sweep

LARGE = ROOT / "sweeps" / "large"
SIZES = {
    "floor6": (6, 16),
    "floor12": (6, 28),
    "floor24": (10, 64),
    "floor36": (16, 96),
    "floor48": (20, 128),
}
EXACT = {"floor6"}  # references proven complete (make.py exact)


def _make():
    spec = importlib.util.spec_from_file_location("make_large", LARGE / "make.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_the_committed_problems_are_what_make_writes() -> None:
    make = _make()
    assert set(make.FLOORS) == set(SIZES)
    for name, floor in make.FLOORS.items():
        assert (LARGE / f"{name}.mydsl").read_text() == make.problem_text(name, floor), name


@pytest.mark.parametrize("name", sorted(SIZES))
def test_a_floor_is_one_part_within_every_robots_reach(name: str) -> None:
    problem = parse_file(LARGE / f"{name}.mydsl")
    mission = expand_mission(problem)
    assert (len(problem.robots), len(mission.instances)) == SIZES[name]
    joint = {6: 1, 12: 4, 24: 4, 36: 6, 48: 8}[int(name[5:])]
    assert sum(i.joint for i in mission.instances) == joint
    parts = independent_parts(problem, mission, allocation_rules(problem, mission))
    assert len(parts) == 1
    table = distances(problem, needed_pairs(problem, mission.sites))
    limit = problem.constraints.time_available
    for robot in problem.robots:
        arrive = earliest_arrivals(problem, table, KANOA, robot.name)
        for inst in mission.instances:
            skill = robot.skills.get(inst.type)
            if skill is not None:
                assert arrive[inst.location] + KANOA.duration(skill.time) <= limit


def test_the_sweep_scores_each_floor_against_its_best_known_front() -> None:
    sweep = load_sweep(ROOT / "sweeps" / "large.yaml")
    variants = expand(sweep)
    assert sorted(v.name for v in variants) == sorted(f"{n}-s{s}" for n in SIZES for s in (1, 2, 3))
    for v in variants:
        name = v.name.rsplit("-", 1)[0]
        assert v.reference == str(LARGE / f"{name}-front.csv")
        assert v.settings.local_search and v.settings.stall == 8
        # sized from the mission: 32 up to 32 instances, 48, 64 and 80 for 64, 96 and 128
        assert v.settings.population == {16: 32, 28: 32, 64: 48, 96: 64, 128: 80}[SIZES[name][1]]
        front = read_front(v.reference)
        assert front and all(0 < f < 1 and i >= 0 and t > 0 for f, i, t in front)
        first = (LARGE / f"{name}-front.csv").read_text().splitlines()[0]
        kind = "exact front of" if name in EXACT else "best-known front of"
        assert first.startswith(f"# {kind} {name}: "), first
