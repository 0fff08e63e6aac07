"""The original tool's hospital evaluations, reproduced under kanoa-2022.

all_combinations_reference_semantics.csv lists all 290 (allocation, permutation) pairs of
Allocations.csv and permutations.csv. Every row: the feasible flag, travel (hop sum + 1, also
on infeasible rows) and failure probability (on infeasible rows the allocation's 1 - product of
success probabilities); feasible rows: idle exactly. `make test` runs a sample: the 10 rows of
optimalData.csv (Table 1) and 20 more, half of them infeasible; KANOA_FULL_REFERENCE=1 runs all
290 (about 10 s with the reduced models).
"""

from __future__ import annotations

import math
import os
import random

import pytest
import reference_data as ref
from conftest import REFERENCE

from kanoa.model import distances, needed_pairs
from runner.reference import (
    DIGITS,
    FAIL_TOLERANCE,
    Cache,
    Reference,
    evaluate_pair,
    load,
    mismatches,
)

FULL = os.environ.get("KANOA_FULL_REFERENCE") == "1"
HOSPITAL = REFERENCE / "hospital"


def _expected() -> dict[tuple[str, int], dict[str, str]]:
    if not HOSPITAL.is_dir():
        return {}
    return {
        (r["allocation"], int(r["permutation"])): r
        for r in ref.rows("hospital", "all_combinations_reference_semantics.csv")
    }


def _optimal() -> list[tuple[str, int, float, float, float]]:
    """optimalData.csv: its header names a `clusters` column that the rows lack."""
    if not HOSPITAL.is_dir():
        return []
    lines = ref.reference("hospital", "optimalData.csv").read_text().splitlines()[1:]
    out = []
    for line in lines:
        prob, idle, travel, _feasible, alloc, perm = line.split(",")
        out.append((alloc, int(perm), float(prob), float(idle), float(travel)))
    return out


EXPECTED = _expected()
OPTIMAL = _optimal()


def _pairs() -> list[tuple[str, int]]:
    if not EXPECTED:  # no ../shared beside the clone: the tests that need it skip
        return []
    if FULL:
        return sorted(EXPECTED)
    table1 = [(a, p) for a, p, *_ in OPTIMAL]
    rest = sorted(k for k in EXPECTED if k not in table1)
    rng = random.Random(2022)
    feasible = [k for k in rest if EXPECTED[k]["feasible"] == "1"]
    infeasible = [k for k in rest if EXPECTED[k]["feasible"] != "1"]
    return table1 + rng.sample(feasible, 10) + rng.sample(infeasible, 10)


@pytest.fixture(scope="module")
def hospital_reference() -> Reference:
    """The inputs read by the test helpers (reference_data), not by the runner's readers."""
    problem, mission = ref.hospital()
    table = distances(problem, needed_pairs(problem, mission.sites))
    return Reference(
        problem,
        mission,
        table,
        ref.allocations(mission),
        ref.permutations(mission),
        ref.reference("hospital"),
    )


@pytest.fixture(scope="module")
def cache() -> Cache:
    return {}


def test_the_sample_covers_table_1_and_infeasible_rows() -> None:
    if not EXPECTED:
        pytest.skip("reference data absent")
    pairs = _pairs()
    assert len(EXPECTED) == 290 and len(OPTIMAL) == 10
    assert all((a, p) in pairs for a, p, *_ in OPTIMAL)
    assert sum(EXPECTED[k]["feasible"] != "1" for k in pairs) >= 10


def test_runner_reads_the_reference_like_the_test_helpers(hospital_reference) -> None:
    loaded = load(hospital_reference.folder)
    assert loaded.allocations == hospital_reference.allocations
    assert loaded.permutations == hospital_reference.permutations
    assert loaded.expected() == EXPECTED
    assert loaded.optimal() == OPTIMAL


@pytest.mark.parametrize("pair", _pairs(), ids=lambda k: f"{k[0]}-{k[1]}")
def test_pair_reproduces_the_reference_row(hospital_reference, cache, pair) -> None:
    result = evaluate_pair(hospital_reference, *pair, cache=cache)
    assert result.status == "ok"
    assert mismatches(result, EXPECTED[pair]) == []
    assert result.states <= 1_000  # reduced models stay tiny


@pytest.mark.parametrize("row", OPTIMAL, ids=lambda r: f"{r[0]}-{r[1]}")
def test_table_1_row_is_reproduced(hospital_reference, cache, row) -> None:
    alloc, perm, prob, idle, travel = row
    result = evaluate_pair(hospital_reference, alloc, perm, cache=cache)
    assert result.feasible
    assert math.isclose(result.fail_prob, prob, abs_tol=FAIL_TOLERANCE)
    # the published idle 20.999999999899998 is PRISM's float noise on 21
    assert round(result.idle or 0.0, DIGITS) == round(idle, DIGITS)
    assert round(result.travel_plus1, DIGITS) == travel
