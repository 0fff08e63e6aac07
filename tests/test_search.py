"""Pareto search: the hospital front, the pool strategy, the archive and the front filter."""

from __future__ import annotations

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.search import Settings, non_dominated, pareto_front, search
from kanoa.semantics import KANOA, KANOA_2022
from kanoa.world import distances, needed_pairs

FRONT = [(0.418442886, 1.0, 57.0), (0.418442886, 2.0, 56.0)]


def setup(path):
    p = parse_file(path)
    m = expand_mission(p)
    return p, m, distances(p, needed_pairs(p, m.sites))


def rounded(front):
    return [(round(c.vector[0], 9), c.vector[1], c.vector[2]) for c in front]


def test_hospital_front_with_default_settings(hospital_file) -> None:
    p, m, d = setup(hospital_file)
    start = time.perf_counter()
    result = search(p, m, d, KANOA, Settings(seed=3))
    elapsed = time.perf_counter() - start
    assert rounded(result.front) == FRONT
    # each point dominates all ten points of the paper's Table 1 (failure >= 0.4184, idle >= 1,
    # travel >= 80)
    assert all(c.feasible for c in result.front)
    assert 0 < result.cache_hit_rate < 1 and result.hypervolume > 0.47
    assert result.generations[-1].front_size == 2
    assert elapsed < 60  # the 10 s figure is measured by `make bench`


def test_front_is_the_exact_non_dominated_subset_of_the_archive(hospital_file) -> None:
    p, m, d = setup(hospital_file)
    result = search(p, m, d, KANOA, Settings(population=12, generations=3, stall=0, jobs=1))
    feasible = [c for c in result.archive if c.feasible]
    vectors = sorted({(round(c.vector[0], 9), c.vector[1], c.vector[2]) for c in feasible})
    expected = [vectors[i] for i in non_dominated(vectors)]
    assert sorted(rounded(result.front)) == sorted(expected)
    assert len(result.generations) == 3
    assert [g.generation for g in result.generations] == [1, 2, 3]


def test_pool_strategy_front_and_direct_dominates_it(hospital_file) -> None:
    pytest.importorskip("kanoa.mdp_2022")
    p, m, d = setup(hospital_file)
    pool = search(
        p,
        m,
        d,
        KANOA_2022,
        Settings(strategy="pool", allocations=30, orders=10, population=20, generations=5, stall=0),
    )
    assert len(pool.archive) <= 300
    feasible = [c for c in pool.archive if c.feasible]
    vectors = sorted({(round(c.vector[0], 9), c.vector[1], c.vector[2]) for c in feasible})
    assert sorted(rounded(pool.front)) == sorted(vectors[i] for i in non_dominated(vectors))
    direct = search(p, m, d, KANOA_2022, Settings(seed=1, population=20, generations=15, stall=5))
    for q in pool.front:
        assert any(
            all(a <= b + 1e-9 for a, b in zip(c.vector, q.vector, strict=True))
            for c in direct.front
        ), q.vector


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 5), st.integers(0, 5), st.integers(0, 5)), min_size=1, max_size=12
    )
)
def test_non_dominated_filter(points) -> None:
    keep = set(non_dominated(points))
    for i, p in enumerate(points):
        dominated = any(all(a <= b for a, b in zip(q, p, strict=True)) and q != p for q in points)
        assert (i in keep) == (not dominated)


def test_pareto_front_dedupes_equal_vectors(hospital_file) -> None:
    p, m, d = setup(hospital_file)
    result = search(p, m, d, KANOA, Settings(population=8, generations=2, stall=0, jobs=1))
    again = pareto_front([*result.archive, *result.archive])
    assert rounded(again) == rounded(result.front)
