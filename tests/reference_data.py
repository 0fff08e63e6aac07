"""Readers for the original tool's hospital files in ../shared/reference/kanoa/hospital."""

from __future__ import annotations

import ast
import collections
import csv

from conftest import reference

from kanoa.allocate import Allocation
from kanoa.instances import Mission, expand_mission
from kanoa.language import parse_file
from kanoa.orders import Orders
from kanoa.problem import Problem


def hospital() -> tuple[Problem, Mission]:
    problem = parse_file(reference("hospital", "hospital.mydsl"))
    return problem, expand_mission(problem)


def original_names(mission: Mission) -> dict[str, str]:
    """The original tool numbered instances depth first in mission order: at1_move_0, ..."""
    return {f"{i.type}_{n}": i.id for n, i in enumerate(mission.instances)}


def allocations(mission: Mission) -> dict[str, Allocation]:
    """Allocations.csv: `|`-separated; the fifth field is `robot:[instances]::...`."""
    name = original_names(mission)
    out = {}
    for line in reference("hospital", "Allocations.csv").read_text().splitlines():
        fields = line.strip().split("|")
        robots_of: dict[str, list[str]] = collections.defaultdict(list)
        for part in fields[4].split("::"):
            part = part.strip(":")
            if part:
                robot, listed = part.split(":", 1)
                for inst in ast.literal_eval(listed):
                    robots_of[name[inst]].append(robot)
        out[fields[1]] = Allocation(
            tuple((i.id, tuple(sorted(robots_of[i.id]))) for i in mission.instances)
        )
    return out


def clusters(allocation_id: str) -> set[frozenset[str]]:
    text = reference("hospital", "clusters", f"{allocation_id}TransClosure.txt").read_text()
    return {frozenset(ast.literal_eval(x)) for x in text.splitlines() if x.strip()}


def permutations(mission: Mission) -> dict[tuple[str, int], Orders]:
    """permutations.csv: allocation,,number,,robot,,"['r4_at4_notify_8', ...]"."""
    name = original_names(mission)
    per: dict[tuple[str, int], dict[str, tuple[str, ...]]] = collections.defaultdict(dict)
    lines = reference("hospital", "permutations.csv").read_text().splitlines()[1:]
    for line in lines:
        alloc, number, robot, listed = line.split(",,")
        items = ast.literal_eval(ast.literal_eval(listed))
        per[alloc, int(number)][robot] = tuple(name[x.split("_", 1)[1]] for x in items)
    return {key: Orders.of_mapping(v) for key, v in per.items()}


def rows(*parts: str) -> list[dict[str, str]]:
    with reference(*parts).open() as f:
        return list(csv.DictReader(f))
