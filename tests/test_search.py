"""Pareto search: the hospital front, the pool strategy, the archive and the front filter; the
evaluation cache, the direct strategy's repair and graded violations, minimum success, and the
hypervolume."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest
from branches import reached
from conftest import PROBLEMS, reference
from hypothesis import given, settings
from hypothesis import strategies as st

from kanoa.language import parse_file
from kanoa.mdp import Cache, Limits, evaluate
from kanoa.model import Location, disjoint_copies, distances, expand_mission, needed_pairs
from kanoa.pareto import (
    Candidate,
    hypervolume,
    non_dominated_indices,
    pareto_front,
    reference_point,
)
from kanoa.schedule import (
    KANOA,
    KANOA_2022,
    Allocation,
    Objectives,
    Orders,
    Rules,
    allocation_rules,
    allocations,
    canonical_orders,
    check_orders,
    count_allocations,
    is_valid_allocation,
    reachable_rules,
)
from kanoa.search import (
    AllocationRepair,
    DirectEncoding,
    InstanceCrossover,
    InstanceMutation,
    PlanSearch,
    Settings,
    repair_choice,
    search,
)

FRONT = [(0.418442886, 1.0, 57.0), (0.418442886, 2.0, 56.0)]


def setup(path):
    p = parse_file(path)
    m = expand_mission(p)
    return p, m, distances(p, needed_pairs(p, m.sites))


def rounded(front):
    return [(round(c.vector[0], 9), c.vector[1], c.vector[2]) for c in front]


def test_hospital_front_with_default_settings(hospital_file) -> None:
    p, m, d = setup(hospital_file)
    result = search(p, m, d, KANOA, Settings(seed=3))
    assert rounded(result.front) == FRONT
    assert all(c.feasible for c in result.front)
    assert 0 < result.cache_hit_rate < 1 and result.hypervolume > 0.47
    assert result.generations[-1].front_size == 2  # its time: `make bench`


@pytest.mark.parametrize(("name", "seed"), [("hospital", 1), ("hospital", 2), ("warehouse", 1)])
def test_with_no_greedy_seeds_the_search_finds_the_exact_front(name: str, seed: int) -> None:
    """The first population all random (no greedy construction, which on the hospital lands
    on a front point by itself): the default search still ends at the exact front, which the
    exhaustive strategy enumerates independently (2 points for the hospital, 4 for the
    warehouse, whose distances go around racks)."""
    from kanoa.exact import exact_front

    p, m, d = setup(PROBLEMS / f"{name}.mydsl")
    exact = sorted(
        (round(x.vector[0], 9), x.vector[1], x.vector[2])
        for x in exact_front(p, m, d, KANOA).points
    )
    assert len(exact) == {"hospital": 2, "warehouse": 4}[name]
    result = search(p, m, d, KANOA, Settings(seed=seed, greedy_seeds=False))
    assert sorted(rounded(result.front)) == exact


def _dominates(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all(x <= y + 1e-9 for x, y in zip(a, b, strict=True)) and a != b


def test_the_front_dominates_the_papers_table_1() -> None:
    """The paper's own problem under its semantics (kanoa-2022), searched at default settings:
    the front found is the exact one of that semantics, and each of its points dominates
    every plan of the paper's Table 1 (its published front, which never bred a generation)
    but one."""
    import csv

    with reference("hospital", "optimalData.csv").open() as f:
        table_1 = [
            (float(r["prob"]), float(r["idle"]), float(r["travel"])) for r in csv.DictReader(f)
        ]
    assert len(table_1) == 10
    p, m, d = setup(reference("hospital", "hospital.mydsl"))
    result = search(p, m, d, KANOA_2022, Settings(seed=1))
    assert rounded(result.front) == [(0.418442886, 1.0, 58.0), (0.418442886, 2.0, 57.0)]
    least_idle, least_travel = (c.vector for c in result.front)
    assert all(_dominates(least_idle, t) for t in table_1)
    beaten = [t for t in table_1 if _dominates(least_travel, t)]
    assert len(beaten) == 9
    [left] = set(table_1) - set(beaten)
    assert left[1] < least_travel[1]  # the only one with less idle than the second point


def test_front_is_the_exact_non_dominated_subset_of_the_archive(hospital_file) -> None:
    p, m, d = setup(hospital_file)
    result = search(p, m, d, KANOA, Settings(population=12, generations=3, stall=0, jobs=1))
    feasible = [c for c in result.archive if c.feasible]
    vectors = sorted({(round(c.vector[0], 9), c.vector[1], c.vector[2]) for c in feasible})
    expected = [vectors[i] for i in non_dominated_indices(vectors)]
    assert sorted(rounded(result.front)) == sorted(expected)
    assert len(result.generations) == 3
    assert [g.generation for g in result.generations] == [1, 2, 3]


def test_pool_strategy_front_and_direct_dominates_it(hospital_file) -> None:
    import kanoa.mdp.prism_2022  # noqa: F401  (an import error is a failure, not a skip)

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
    assert sorted(rounded(pool.front)) == sorted(vectors[i] for i in non_dominated_indices(vectors))
    direct = search(p, m, d, KANOA_2022, Settings(seed=1, population=20, generations=15, stall=5))
    for q in pool.front:
        assert any(
            all(a <= b + 1e-9 for a, b in zip(c.vector, q.vector, strict=True))
            for c in direct.front
        ), q.vector


POINTS = st.tuples(st.integers(0, 5), st.integers(0, 5), st.integers(0, 5))


# half the lists of four points or more: of fewer, often none dominates another
@settings(max_examples=100, deadline=None)
@given(st.lists(POINTS, min_size=1, max_size=12) | st.lists(POINTS, min_size=4, max_size=12))
def test_non_dominated_filter(points) -> None:
    keep = set(non_dominated_indices(points))
    reached(len(keep) < len(points), "a point filtered out")  # keeping all checks little
    for i, p in enumerate(points):
        dominated = any(all(a <= b for a, b in zip(q, p, strict=True)) and q != p for q in points)
        assert (i in keep) == (not dominated)


def test_pareto_front_dedupes_equal_vectors(hospital_file) -> None:
    p, m, d = setup(hospital_file)
    result = search(p, m, d, KANOA, Settings(population=8, generations=2, stall=0, jobs=1))
    again = pareto_front([*result.archive, *result.archive])
    assert rounded(again) == rounded(result.front)


# ---- the evaluation cache: every model is checked by Storm once


def variant(tmp_path, hospital_file, name, replace_with):
    """The hospital with its `time available: 100` line replaced."""
    text = hospital_file.read_text()
    assert "time available: 100" in text
    path = tmp_path / f"{name}.mydsl"
    path.write_text(text.replace("time available: 100", replace_with))
    return setup(path)


CONSTRAINED = (
    "time available: 100\n    all robot deployed\n    limit max number of tasks per robot to 4"
)
# ... and a work area and an `allocate` line, so that single moves can get stuck (r5 may not go
# to rooms 2 and 3; r3 must do all of m3).
RESTRICTED = (
    CONSTRAINED + "\n    robot r5 work in y lower than 6.0\n    allocate task m3 to robot r3"
)


@pytest.fixture
def storm_calls(monkeypatch):
    """Every model sent to Storm, as (its job's key, plan wanted); the real check still runs
    (with either builder: every check goes through run_check)."""
    import kanoa.mdp.evaluation

    calls = []
    real = kanoa.mdp.evaluation.run_check

    def counted(job, limits, plan=False, **kwargs):
        calls.append((kanoa.mdp.evaluation.job_key(job, kwargs.get("reduced", True)), plan))
        return real(job, limits, plan, **kwargs)

    monkeypatch.setattr(kanoa.mdp.evaluation, "run_check", counted)
    return calls


def assert_checked_once(result, calls) -> None:
    assert calls, "no model was checked"
    repeated = [k for k, n in Counter(calls).items() if n > 1]
    assert not repeated, f"{len(repeated)} models checked more than once"
    assert result.cache_lookups - result.cache_hits == len(calls)
    assert result.cache_hit_rate == pytest.approx(1 - len(calls) / result.cache_lookups)


def test_infeasible_problem_checks_each_model_once(tmp_path, hospital_file, storm_calls) -> None:
    p, m, d = variant(tmp_path, hospital_file, "short", "time available: 25")
    result = search(p, m, d, KANOA, Settings(population=12, generations=3, stall=0))
    assert result.archive and not any(c.feasible for c in result.archive)
    assert all("time available 25 is too short" in c.reason for c in result.archive)
    assert_checked_once(result, storm_calls)
    assert result.cache_hits > 0  # candidates share infeasible clusters


def test_normal_run_checks_each_model_once(hospital_file, storm_calls) -> None:
    p, m, d = setup(hospital_file)
    result = search(p, m, d, KANOA, Settings(population=12, generations=3, stall=0))
    assert any(c.feasible for c in result.archive)
    assert_checked_once(result, storm_calls)


def test_limit_results_are_cached(hospital_file, storm_calls) -> None:
    """A model over a limit is not checked again (it would cost its whole limit again)."""
    p, m, d = setup(hospital_file)
    rules = allocation_rules(p, m)
    allocation = allocations(p, 1, 0, rules)[0]
    orders = canonical_orders(m, allocation)
    tiny = Limits(max_states=1)
    cache = Cache()
    first = evaluate(p, m, d, allocation, orders, KANOA, limits=tiny, cache=cache)
    again = evaluate(p, m, d, allocation, orders, KANOA, limits=tiny, cache=cache)
    assert first.status == again.status == "limit" and first.violation == 1.0
    assert len(storm_calls) == len(first.clusters) > 0
    assert all(c.cached for c in again.clusters)
    # the same model under other limits is checked again
    roomy = evaluate(p, m, d, allocation, orders, KANOA, cache=cache)
    assert roomy.status == "ok" and len(storm_calls) > 1


# ---- the direct strategy's operators keep allocations valid


@pytest.mark.parametrize("constraints", ["time available: 100", CONSTRAINED, RESTRICTED])
def test_children_are_valid_allocations_and_orders(tmp_path, hospital_file, constraints) -> None:
    p, m, _ = variant(tmp_path, hospital_file, "ops", constraints)
    rules = allocation_rules(p, m)
    assert count_allocations(p, rules) > 0
    enc = DirectEncoding(m, rules)
    crossover, mutation, repair = (
        InstanceCrossover(enc.n),
        InstanceMutation(enc),
        AllocationRepair(enc),
    )
    genes = st.lists(st.floats(-0.2, 1.2), min_size=enc.n_var, max_size=enc.n_var)
    # three pairs of parents in four from a generator's uniform genes: hypothesis's own lists
    # repeat a value often, and two like parents have children like them, that the repair
    # leaves alone
    uniform = st.integers(0, 2**32 - 1).map(
        lambda s: tuple(np.random.default_rng(s).uniform(-0.2, 1.2, (2, enc.n_var)))
    )
    # (sampled_from, not one_of: one_of counts a strategy repeated once)
    pairs = st.sampled_from([uniform, uniform, uniform, st.tuples(genes, genes)])

    @settings(max_examples=60, deadline=None)
    @given(pairs.flatmap(lambda pair: pair), st.integers(0, 2**32 - 1))
    def children_are_valid(pair, seed) -> None:
        a, b = pair
        rng = np.random.default_rng(seed)
        drawn = np.array([a, b])
        parents = repair._do(None, drawn)
        for x in parents:
            assert is_valid_allocation(p, enc.decode(x)[0], rules)
        children = crossover._do(None, parents.reshape(2, 1, -1), random_state=rng).reshape(2, -1)
        mutated = mutation._do(None, children, random_state=rng)
        children = repair._do(None, mutated)
        if rules.global_rules:  # else the repair only clips genes into range
            # the parents' random genes break the rules nearly always; the children of two
            # repaired parents less often
            moved = [
                enc.choice(np.clip(x, 0.0, 1.0 - 1e-9)) != enc.choice(y)
                for x, y in zip(mutated, children, strict=True)
            ]
            reached(any(moved), "the repair moved a child's instance")
        for x in children:
            assert np.all((x >= 0) & (x < 1))
            allocation, orders = enc.decode(x)
            assert is_valid_allocation(p, allocation, rules), allocation
            assert check_orders(m, allocation, orders), orders

    children_are_valid()


def test_repair_moves_along_a_chain() -> None:
    """r3 over its limit can give only to r4, who is full; r4 gives to r5, who has room."""
    rules = Rules(
        robots=("r3", "r4", "r5"),
        instances=("a", "b", "c"),
        needed=(1, 1, 1),
        eligible=(("r3", "r4"), ("r3", "r4"), ("r4", "r5")),
        required=(frozenset(), frozenset(), frozenset()),
        limits={"r3": 1, "r4": 1, "r5": 1},
        all_deployed=True,
        why_not={},
    )
    choice = repair_choice(rules, [0, 0, 0], [0, 1, 2])  # a, b on r3; c on r4
    got = [rules.options[k][j] for k, j in enumerate(choice)]
    assert sorted(got[:2]) == [("r3",), ("r4",)] and got[2] == ("r5",)


def test_constrained_search_finds_feasible_plans(tmp_path, hospital_file) -> None:
    p, m, d = variant(tmp_path, hospital_file, "constrained", CONSTRAINED)
    result = search(p, m, d, KANOA, Settings(population=16, generations=4, stall=0))
    feasible = sum(c.feasible for c in result.archive)
    # Without the repair, about 15% of the candidates met the task limit (most had 5 or 6
    # instances on one cleaner); with it, every candidate is a valid allocation.
    assert result.front and feasible == len(result.archive)
    assert all(c.reason is None or "limit" not in c.reason for c in result.archive)


def best_orders(problem, mission):
    """sweeps/orders/hospital-best.yaml: ends at 37 (r1, r2), 35 (r3) and 29 (r4)."""
    orders = Orders.of_mapping(
        {
            "r1": ["m1", "m2"],
            "r2": ["m1", "m2"],
            "r3": ["m3/0", "m3/1/0", "m3/1/1", "m4/0", "m4/1/0", "m4/1/1"],
            "r4": ["m6/0", "m6/1/0", "m6/1/1", "m5/0", "m5/1/0", "m5/1/1"],
        }
    )
    order = [r.name for r in problem.robots]
    allocation = Allocation(
        tuple(
            (i.id, tuple(r for r in order if i.id in orders.of.get(r, ())))
            for i in mission.instances
        )
    )
    return allocation, orders


@pytest.mark.parametrize(
    ("time_available", "violation"),
    [
        (37, 0.0),
        (36, 1 / 37),  # the movers end 1/36 late: e / (1 + e) = 1/37
        (30, 2 / 7),  # movers 7/30 and r3 5/30 late: e = 0.4
        (25, 26 / 51),  # movers 12/25, r3 10/25, r4 4/25 late
    ],
)
def test_violation_grows_with_the_lateness(tmp_path, hospital_file, time_available, violation):
    p, m, d = variant(tmp_path, hospital_file, "t", f"time available: {time_available}")
    allocation, orders = best_orders(p, m)
    ev = evaluate(p, m, d, allocation, orders, KANOA, cache=Cache())
    assert ev.feasible == (violation == 0.0)
    assert ev.violation == pytest.approx(violation, abs=1e-12)


def test_broken_allocations_rank_after_infeasible_plans(tmp_path, hospital_file) -> None:
    p, m, d = variant(tmp_path, hospital_file, "c", CONSTRAINED.replace("100", "36"))
    rules = allocation_rules(p, m)
    enc = DirectEncoding(m, rules)
    target = PlanSearch(p, m, d, KANOA, enc, rules, Limits())
    allocation, _ = best_orders(p, m)  # r5 undeployed, r3 and r4 2 over the limit of 4
    x = enc.encode(allocation)
    fixed = AllocationRepair(enc)._do(None, x[None, :].copy())[0]
    out: dict = {}
    target._evaluate(np.array([x, fixed]), out)
    broken, repaired = target.archive
    assert not broken.feasible and broken.evaluation is None
    assert repaired.evaluation is not None and is_valid_allocation(p, repaired.allocation, rules)
    # 2 + 2 instances over limits + 1 undeployed robot, of 16 robot slots + 5 robots
    assert out["G"][0, 0] == pytest.approx(1 + 5 / 21)
    assert out["G"][1, 0] == (-1.0 if repaired.feasible else repaired.evaluation.violation)
    assert out["G"][1, 0] < 1


# ---- minimum success probability: every caller of kanoa.mdp.evaluation gets it


def test_minimum_success_makes_evaluate_infeasible(tmp_path, hospital_file) -> None:
    p, m, d = variant(
        tmp_path, hospital_file, "sure", "time available: 100\n    minimum success probability: 0.9"
    )
    allocation, orders = best_orders(p, m)
    ev = evaluate(p, m, d, allocation, orders, KANOA, plan=True)
    assert ev.status == "ok" and not ev.feasible and ev.objectives is None
    assert "success probability below the minimum 0.9" in ev.reason
    assert "0.581557114" in ev.reason  # the success found
    assert ev.violation == pytest.approx((0.9 - 0.581557114) / 0.9)
    lax = variant(
        tmp_path, hospital_file, "lax", "time available: 100\n    minimum success probability: 0.58"
    )
    assert evaluate(*lax, allocation, orders, KANOA).feasible


def test_search_applies_the_minimum_success(tmp_path, hospital_file) -> None:
    p, m, d = variant(
        tmp_path,
        hospital_file,
        "sure",
        "time available: 100\n    minimum success probability: 0.59",
    )
    result = search(p, m, d, KANOA, Settings(population=8, generations=2, stall=0))
    assert not result.front
    assert any(
        "success probability below the minimum 0.59" in (c.reason or "") for c in result.archive
    )


# ---- hypervolume


def candidate(vector):
    return Candidate(
        0, 0, (), Allocation(()), Orders(()), True, Objectives(*vector), None, 0, 0, 0.0
    )


def test_hypervolume_exact_value() -> None:
    """From the front's ideal (0, 0, 0) to (2, 2, 2), scaled to the unit box: (0, 0, 0.5) and
    (0.5, 0.5, 0). Their boxes: 1 * 1 * 0.5 = 0.5 and 0.5 * 0.5 * 1 = 0.25, overlapping in
    0.5 * 0.5 * 0.5: 0.625. A point on the reference box adds nothing."""
    front = [candidate((0.0, 0, 1)), candidate((1.0, 1, 0)), candidate((0.5, 2, 0))]
    assert hypervolume(front, (2.0, 2.0, 2.0)) == pytest.approx(0.625, abs=1e-12)
    assert hypervolume(front[:1], (2.0, 2.0, 2.0)) == pytest.approx(1.0, abs=1e-12)


def test_reference_point_follows_the_points_evaluated(tmp_path, hospital_file) -> None:
    """The nadir of the feasible points evaluated plus a tenth of each range (of 1 where all
    agree): not the size of the world."""
    assert reference_point([(0.2, 1, 50), (0.4, 3, 40)]) == pytest.approx((0.42, 3.2, 51.0))
    assert reference_point([(0.2, 1, 50)]) == pytest.approx((0.3, 1.1, 50.1))
    p, m, d = setup(hospital_file)
    settings = Settings(population=8, generations=2, stall=0, seed=3)
    result = search(p, m, d, KANOA, settings)
    feasible = [c.vector for c in result.archive if c.feasible]
    assert result.reference_point == reference_point(feasible)
    assert all(all(v < r for v, r in zip(x, result.reference_point, strict=True)) for x in feasible)
    # a far corner of the world, which no plan visits, changes nothing
    far = dataclasses.replace(p, locations=(*p.locations, Location("far", 5000.0, 5000.0)))
    again = search(far, m, distances(far, needed_pairs(far, m.sites)), KANOA, settings)
    assert again.reference_point == result.reference_point
    assert again.hypervolume == result.hypervolume


def test_independent_parts_planned_well_apart_are_put_together(hospital_file) -> None:
    """Four far-apart hospitals: eight parts (each copy's movers and cleaners). Candidates
    that plan different copies well are recombined part by part into the exact front (five
    points: idle + travel = 232), each new candidate decoding from its genes to its plan."""
    p = disjoint_copies(parse_file(hospital_file), 4)
    m = expand_mission(p)
    d = distances(p, needed_pairs(p, m.sites))
    seen = []
    result = search(p, m, d, KANOA, Settings(seed=5), on_candidate=seen.append)
    got = sorted((c.vector[1], c.vector[2]) for c in result.front)
    assert got == [(4.0 + j, 228.0 - j) for j in range(5)], got
    assert all(abs(c.vector[0] - (1 - 0.581557114**4)) < 1e-9 for c in result.front)
    assert len(seen) == len(result.archive)  # the recombined ones were reported too
    direct = DirectEncoding(m, reachable_rules(p, m, d, KANOA))
    for c in result.front:
        assert direct.decode(np.array(c.genes)) == (c.allocation, c.orders)


@pytest.mark.slow
def test_the_scaling_sweeps_largest_variants_get_a_front() -> None:
    """48 instances: two cleaners over two rooms' chains of eight patient jobs (time 120),
    and eight wings (time 40 and 100). Each has a feasible plan (for the chains: each cleaner
    one room's whole chain, failure 0.383, idle 0, travel 30); the search must find one at the
    sweep's own modest settings, and for the chains one at least as good as that plan."""
    from conftest import ROOT

    from runner.sweep import expand, load_sweep

    wanted = {
        "chains-depth8-t120-s1",
        "wings-tasks8-robots8-t40-s1",
        "wings-tasks8-robots8-t100-s1",
    }
    variants = [v for v in expand(load_sweep(ROOT / "sweeps" / "scaling.yaml")) if v.name in wanted]
    assert {v.name for v in variants} == wanted
    for v in variants:
        p = v.problem
        m = expand_mission(p)
        result = search(p, m, distances(p, needed_pairs(p, m.sites)), KANOA, v.settings)
        assert result.front, v.name
        if v.name.startswith("chains"):
            obvious = (1 - 0.99**48, 0.0, 30.0)  # 48 instances by careful cleaners (p 0.99)
            assert any(
                all(a <= b + 1e-9 for a, b in zip(c.vector, obvious, strict=True))
                for c in result.front
            ), [c.vector for c in result.front]


def test_the_stall_rule_waits_while_the_feasible_share_rises() -> None:
    """_Progress: generations in a row with the same front and no new best feasible share."""
    from types import SimpleNamespace

    from kanoa.search.nsga import _Progress

    def pop(feasible: int, n: int = 4) -> list[SimpleNamespace]:
        return [SimpleNamespace(CV=np.array([0.0 if k < feasible else 0.5])) for k in range(n)]

    front = [SimpleNamespace(vector=(0.5, 1.0, 10.0))]
    progress = _Progress()
    seen = [progress.stalled(front, pop(share), stall=2) for share in (1, 1, 2, 2, 3, 3, 3, 2)]
    # the front never changes; the share rises at generations 3 and 5 and resets the count
    assert seen == [False, False, False, False, False, False, True, True]
    moved = [SimpleNamespace(vector=(0.4, 1.0, 10.0))]
    assert progress.stalled(moved, pop(1), stall=2) is False  # a new front is progress


def test_default_settings_grow_with_the_largest_part(hospital_file) -> None:
    from conftest import ROOT

    from kanoa.search import sized_settings

    hospital = parse_file(hospital_file)
    for p, expected in (
        (hospital, (32, 100)),
        (disjoint_copies(hospital, 16), (32, 100)),  # 16 parts of 14 instances or fewer
        (parse_file(ROOT / "sweeps" / "large" / "floor24.mydsl"), (48, 100)),
        (parse_file(ROOT / "sweeps" / "large" / "floor48.mydsl"), (80, 128)),
    ):
        assert sized_settings(p, expand_mission(p)) == expected, p.name


def test_the_local_search_gives_the_same_candidates_again() -> None:
    """Two searches with one seed make the same candidates, whatever numpy's global generator
    holds: the local search's survival breaks crowding ties with the algorithm's own random
    state (a replay depends on it)."""
    from conftest import ROOT

    from kanoa.language import parse_file
    from kanoa.model import disjoint_copies

    p = disjoint_copies(parse_file(ROOT / "sweeps" / "problems" / "lab.mydsl"), 2)
    m = expand_mission(p)
    d = distances(p, needed_pairs(p, m.sites))
    runs = []
    for noise in (1, 2):
        np.random.seed(noise)
        result = search(p, m, d, KANOA, Settings(seed=3, generations=12, stall=0))
        runs.append([(c.allocation, c.orders, c.vector) for c in result.archive])
    assert runs[0] == runs[1]


FLOOR6 = PROBLEMS.parent / "large" / "floor6.mydsl"


def test_the_default_search_finds_the_exact_front_of_a_connected_floor() -> None:
    """The default search on floor6 never went below idle 5 (4 of the 7 exact points, every
    seed); with the constraint model's anchor and boxes (kanoa/search/anchors.py) it finds all 7
    (sweeps/large/floor6-front.csv, proven complete), and they repeat exactly: CP-SAT runs on
    one worker within deterministic time."""
    from kanoa.exact import ConstraintModel, lexicographic_minimum
    from kanoa.search import ANCHOR_ORDER
    from runner.files.fronts import read_front

    problem = parse_file(FLOOR6)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    result = search(problem, mission, table, KANOA, Settings(seed=1))
    vectors = sorted(c.vector for c in result.front)
    exact = sorted(read_front(FLOOR6.with_name("floor6-front.csv")))
    assert len(vectors) == len(exact) == 7, vectors
    for got, want in zip(vectors, exact, strict=True):
        assert all(abs(g - w) < 1e-9 for g, w in zip(got, want, strict=True)), (got, want)
    model = ConstraintModel(problem, mission, table, KANOA)
    runs = [lexicographic_minimum(model, ANCHOR_ORDER, work_limit=0.6)[0] for _ in range(2)]
    assert runs[0] is not None and runs[0] == runs[1]


def test_the_anchor_keeps_to_the_time_it_is_given() -> None:
    """floor6's anchor (kanoa/search/anchors.py) takes about 3 s to solve unbounded; given 0.01 s of
    deterministic time it finds nothing, and the search gets no plans from it, at once."""
    from types import SimpleNamespace

    from kanoa.exact import ConstraintModel
    from kanoa.search.nsga import _model_plans

    model = ConstraintModel(*setup(FLOOR6), KANOA)
    no_front = SimpleNamespace(archive=[])  # what _model_plans reads of the search
    assert _model_plans(no_front, model, 0.01).result() == []  # type: ignore[arg-type]


def test_the_exact_strategys_candidates_are_numbered_as_found() -> None:
    """exact_search numbers each certified point as it is found (0, 1, ...), as the
    candidates it passes on and records; the lone robot's front is its one plan a -> b -> c
    (tests/lone_robot.py)."""
    from lone_robot import lone, lone_setup

    from kanoa.search import exact_search

    p = lone()
    m, d = lone_setup(p)
    seen: list[Candidate] = []
    result = exact_search(
        p, m, d, KANOA, Settings(search_seconds=30, jobs=2), on_candidate=seen.append
    )
    assert [c.index for c in seen] == list(range(len(seen))) and seen
    assert list(result.archive) == seen
    assert [c.vector for c in result.front] == [(pytest.approx(1 - 0.9**2), 0.0, 6.0)]
    assert result.certificate is not None and result.certificate["complete"]
