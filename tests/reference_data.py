"""Readers for the original tool's hospital files in ../shared/reference/kanoa/hospital."""

from __future__ import annotations

import ast
import csv

from conftest import reference

from kanoa.language import parse_file
from kanoa.model import Mission, Problem, expand_mission
from kanoa.schedule import Allocation, Orders
from runner.reference import read_allocations, read_permutations


def hospital() -> tuple[Problem, Mission]:
    problem = parse_file(reference("hospital", "hospital.mydsl"))
    return problem, expand_mission(problem)


def allocations(mission: Mission) -> dict[str, Allocation]:
    return read_allocations(reference("hospital", "Allocations.csv"), mission)


def clusters(allocation_id: str) -> set[frozenset[str]]:
    text = reference("hospital", "clusters", f"{allocation_id}TransClosure.txt").read_text()
    return {frozenset(ast.literal_eval(x)) for x in text.splitlines() if x.strip()}


def permutations(mission: Mission) -> dict[tuple[str, int], Orders]:
    return read_permutations(reference("hospital", "permutations.csv"), mission)


def rows(*parts: str) -> list[dict[str, str]]:
    with reference(*parts).open() as f:
        return list(csv.DictReader(f))
