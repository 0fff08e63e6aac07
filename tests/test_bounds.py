"""Proven lower bounds of the objectives (kanoa/exact/bounds.py) against exact fronts: the
combinatorial bounds and the ideal point are never above an objective's least value over every
plan (the enumeration's front, kanoa/exact/exhaustive.py), and a bound said to be optimal is
reached; no spanning-tree bound where the given paths break the triangle inequality; the hospital's
ideal point and its front's gaps; how a gap reads. At the end, faults found on the way."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from branches import reached
from conftest import PROBLEMS
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from lone_robot import lone
from strategies import small_problems, trade_off_problems
from test_windows import in_time

from kanoa.exact import (
    OBJECTIVES,
    Bound,
    Gap,
    IdealPoint,
    TooManyCandidates,
    exact_front,
    failure_bound,
    ideal_point,
    route_bound,
    shortcuts,
    travel_bound,
)
from kanoa.language import parse, parse_file
from kanoa.model import Distances, Mission, Problem, distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA, reachable_rules

TOLERANCE = 1e-9
HOSPITAL_FAILURE = 0.4184428856670477  # 1 - 0.9^4 * 0.99^12: the movers and r3, r4 cleaning
HOSPITAL_FRONT = [(HOSPITAL_FAILURE, 1.0, 57.0), (HOSPITAL_FAILURE, 2.0, 56.0)]


def _setup(problem: Problem) -> tuple[Mission, Distances]:
    mission = expand_mission(problem)
    return mission, distances(problem, needed_pairs(problem, mission.sites))


def _least(front: list[tuple[float, float, float]]) -> dict[str, float]:
    """Each objective's least value over the front: its least over every plan."""
    return {name: min(p[k] for p in front) for k, name in enumerate(OBJECTIVES)}


def _bounds_hold(problem: Problem, max_candidates: int) -> None:
    """Every bound at most the exact minimum; an `optimal` bound is the exact minimum, and
    the plan found for it is a plan (never below the minimum)."""
    mission, table = _setup(problem)
    try:
        exact = exact_front(problem, mission, table, KANOA, max_candidates=max_candidates)
    except TooManyCandidates:
        event("too many candidates")
        reached(False, "a non-empty front")
        return
    front = [pt.vector for pt in exact.points]
    rules = reachable_rules(problem, mission, table, KANOA)
    failure = failure_bound(problem, mission, rules)
    travel = travel_bound(problem, mission, table, rules)
    event("travel_bound given" if travel is not None else "travel_bound None")
    if not front:
        event("empty front")
        # the constraint model proves it too: no bound to give
        with pytest.raises(ValueError, match="the problem has no plan"):
            ideal_point(problem, mission, table, KANOA, time_limit=3, workers=1)
        reached(False, "a non-empty front")  # no least value to bound
        return
    event("non-empty front")
    reached(True, "a non-empty front")
    least = _least(front)
    assert 0.0 <= failure <= least["failure"] + TOLERANCE, (failure, front)
    event(f"failure_bound {'tight' if failure >= least['failure'] - TOLERANCE else 'below'}")
    if travel is not None:
        assert 0.0 <= travel <= least["travel"] + TOLERANCE, (travel, front)
        event(f"travel_bound {'tight' if travel >= least['travel'] - TOLERANCE else 'below'}")
        routes = route_bound(problem, mission, table, rules, time_limit=5, workers=1)
        assert 0.0 <= routes.travel <= least["travel"] + TOLERANCE, (routes, front)
        tight = routes.travel >= least["travel"] - 1e-3  # hops rounded down to 1/1000
        event(f"route_bound {'tight' if tight else 'below'}")
    ideal = ideal_point(problem, mission, table, KANOA, time_limit=3, workers=1)
    assert set(ideal.bounds) == set(OBJECTIVES)
    assert ideal.vector == tuple(ideal.bounds[name].lower for name in OBJECTIVES)
    # never weaker than the combinatorial bounds it takes in
    assert ideal.bounds["failure"].lower >= failure - TOLERANCE
    assert travel is None or ideal.bounds["travel"].lower >= travel - TOLERANCE
    for name in OBJECTIVES:
        b = ideal.bounds[name]
        assert b.objective == name
        assert 0.0 <= b.lower <= least[name] + TOLERANCE, (name, b, front)
        tight = b.lower >= least[name] - TOLERANCE
        event(f"ideal {name} {'tight' if tight else 'below'} ({b.source})")
        if b.best is not None:
            assert b.best >= least[name] - TOLERANCE, (name, b, front)  # a plan's value
        if b.optimal:
            assert b.best is not None and tight, (name, b, front)
            assert abs(b.best - least[name]) <= TOLERANCE, (name, b, front)
        # the front's own gaps: reached bounds read as optimal
        gap = ideal.gaps(front)[name]
        assert gap.best == least[name] and gap.lower == b.lower and gap.optimal == b.optimal
        assert (str(gap) == "optimal (proven)") == tight, (name, gap)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    in_time(
        small_problems(max_robots=3, max_mission=2, areas=False),
        st.integers(8, 60),
        st.one_of(st.none(), st.integers(0, 4)),
    ),
    st.one_of(st.none(), st.sampled_from([0.5, 0.6, 0.75])),
)
def test_the_bounds_are_below_the_exact_minima(problem: Problem, min_success: float | None) -> None:
    c = dataclasses.replace(problem.constraints, min_success=min_success)
    _bounds_hold(dataclasses.replace(problem, constraints=c), 5_000)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trade_off_problems(max_robots=3, max_mission=3))
def test_the_bounds_of_trade_offs(problem: Problem) -> None:
    """Robots that may all do everything with their own successes, speeds and starts: the
    least failure, idle and travel are those of different plans."""
    _bounds_hold(problem, 20_000)


# ---- the triangle inequality

TRIANGLE = """ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
    b : (x 0.0 y 1.0)
    c : (x 0.0 y 2.0)
    a to b, distance 1.0
    b to c, distance 1.0
    a to c, distance AC
    c to b, distance 1.0
TasksModel:
    t : 1 robots needed
RobotsModel:
  robots:
    r1: at initial location a has velocity 1.0
        can do (t - time required: 1.0, success probability: 0.9)
    r2: at initial location a has velocity 1.0
        can do (t - time required: 1.0, success probability: 0.8)
Mission:
    m1: atomic task t at b
    m2: atomic task t at c
    time available: 50
}"""


@pytest.mark.parametrize(("ac", "metric"), [("5.0", False), ("2.0", True), ("1.5", True)])
def test_no_spanning_tree_bound_where_a_path_is_no_shortcut(ac: str, metric: bool) -> None:
    """a -> c given as 5 is longer than a -> b -> c (2): a path skipping b may be longer, so
    the spanning tree is no bound (None), and the ideal point still holds by the model."""
    p = parse(TRIANGLE.replace("AC", ac), "triangle.mydsl")
    mission, table = _setup(p)
    starts = [r.start for r in p.robots]
    sites = [mission.instance[i].location for i in mission.instance]
    assert shortcuts(table, starts, sites) is metric
    assert shortcuts(table, starts, []) is True  # no site, nothing to skip
    rules = reachable_rules(p, mission, table, KANOA)
    travel = travel_bound(p, mission, table, rules)
    exact = [pt.vector for pt in exact_front(p, mission, table, KANOA).points]
    least = _least(exact)
    assert least["travel"] == 2.0  # one robot a -> b -> c
    if not metric:
        assert travel is None
    else:
        # one spanning tree over {a, b, c}: a-b and b-c, 2; not the a-c hop of 1.5
        assert travel == 2.0
    ideal = ideal_point(p, mission, table, KANOA, time_limit=3, workers=1)
    assert ideal.bounds["travel"].lower <= least["travel"] + TOLERANCE
    if not metric:
        assert ideal.bounds["travel"].source in ("constraint model", "zero")


# ---- time: the model's failure bound above the most reliable robots'

PAIR = """ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
    b : (x 0.0 y 1.0)
TasksModel:
    t : 1 robots needed
RobotsModel:
  robots:
    r1: at initial location a has velocity 1.0
        can do (t - time required: 3.0, success probability: 0.9)
    r2: at initial location a has velocity 1.0
        can do (t - time required: 3.0, success probability: 0.8)
Mission:
    m1: atomic task t at b
    m2: atomic task t at b
    time available: TIME
}"""


@pytest.mark.parametrize(("time", "least"), [(7, 1 - 0.9**2), (6, 1 - 0.9 * 0.8)])
def test_time_makes_the_model_bound_failure(time: int, least: float) -> None:
    """r1 (0.9) reaches b at 1 and does a job in 3: both by 7, one only by 6, when r2 (0.8)
    must do the other. The most reliable robots ignore time (0.19); the model does not."""
    p = parse(PAIR.replace("TIME", str(time)), "pair.mydsl")
    mission, table = _setup(p)
    exact = [pt.vector for pt in exact_front(p, mission, table, KANOA).points]
    assert _least(exact)["failure"] == pytest.approx(least, abs=1e-12)
    rules = reachable_rules(p, mission, table, KANOA)
    assert failure_bound(p, mission, rules) == pytest.approx(1 - 0.9**2, abs=1e-12)
    b = ideal_point(p, mission, table, KANOA, time_limit=3, workers=1).bounds["failure"]
    assert b.lower <= least + TOLERANCE and abs(b.lower - least) <= TOLERANCE, b
    assert b.optimal and b.best == pytest.approx(least, abs=1e-12)
    assert b.source == ("most reliable robots" if time == 7 else "constraint model")


# ---- the hospital


@pytest.fixture(scope="module")
def hospital():
    p = parse_file(PROBLEMS / "hospital.mydsl")
    return (p, *_setup(p))


def test_the_hospitals_ideal_point_and_its_fronts_gaps(hospital) -> None:
    """The least failure is the most reliable robots' (the movers and r3, r4 cleaning); its
    corridors break the triangle inequality (room1 -> room6 -> room2 is 10, room1 -> room2 17),
    so travel is bounded by the model alone; the exact front reaches failure and travel."""
    p, mission, table = hospital
    rules = reachable_rules(p, mission, table, KANOA)
    assert abs(failure_bound(p, mission, rules) - HOSPITAL_FAILURE) <= TOLERANCE
    assert travel_bound(p, mission, table, rules) is None
    ideal = ideal_point(p, mission, table, KANOA, time_limit=9, workers=1)
    failure, idle, travel = (ideal.bounds[name] for name in OBJECTIVES)
    assert abs(failure.lower - HOSPITAL_FAILURE) <= TOLERANCE
    assert failure.source == "most reliable robots"
    assert idle.lower <= 1.0 + TOLERANCE
    assert travel.lower <= 56.0 + TOLERANCE and travel.source == "constraint model"
    gaps = ideal.gaps(HOSPITAL_FRONT)
    assert set(gaps) == set(OBJECTIVES)
    for name in ("failure", "travel"):
        g = gaps[name]
        assert g.relative == 0 and g.absolute <= TOLERANCE and g.optimal, (name, g)
        assert str(g) == "optimal (proven)"
    assert gaps["failure"].best == HOSPITAL_FAILURE and gaps["travel"].best == 56.0
    assert gaps["idle"].best == 1.0
    assert ideal.gaps([]) == {}


def test_a_searched_fronts_gaps_are_proven_with_its_best_plans_as_hints(
    hospital, monkeypatch: pytest.MonkeyPatch
) -> None:
    """front_gaps, as `kanoa solve --bound` and a sweep's bound stage call it: the default
    search's hospital front reaches the least failure and travel (proven optimal), and no
    objective's best lies below its bound. The constraint model is built once, the hints' and
    the bounds' (not again within the bound's time)."""
    import kanoa.exact.bounds
    from kanoa.exact import ConstraintModel, front_gaps
    from kanoa.search import Settings, search

    built: list[ConstraintModel] = []

    class Counted(ConstraintModel):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            built.append(self)

    p, mission, table = hospital
    result = search(p, mission, table, KANOA, Settings(seed=1))
    monkeypatch.setattr(kanoa.exact.bounds, "ConstraintModel", Counted)
    gaps = front_gaps(p, mission, table, KANOA, result.front, 9)
    assert len(built) == 1
    assert gaps is not None and set(gaps) == set(OBJECTIVES)
    vectors = [c.vector for c in result.front if c.vector is not None]
    for k, name in enumerate(OBJECTIVES):
        assert gaps[name].best == min(v[k] for v in vectors) and not gaps[name].below
    for name in ("failure", "travel"):
        assert gaps[name].optimal and gaps[name].absolute <= TOLERANCE, (name, gaps[name])
    assert (gaps["failure"].best, gaps["travel"].best) == (HOSPITAL_FAILURE, 56.0)
    # a problem the constraint model does not take (the original semantics' travel) has none
    from kanoa.schedule import KANOA_2022

    assert front_gaps(p, mission, table, KANOA_2022, result.front, 9) is None


# ---- how a gap reads


@pytest.mark.parametrize(
    ("gap", "text"),
    [
        (Gap(56.0, 56.0, 0.0, True), "optimal (proven)"),
        (Gap(0.5, 0.5 - 1e-12, 0.0, False), "optimal (proven)"),  # within 1e-9
        (Gap(60.0, 50.0, 0.2, False), "within 20.0% of the proven bound (50)"),
        (Gap(60.0, 50.0, 0.2, True), "within 20.0% of the optimum (50)"),
        (
            Gap(0.45, HOSPITAL_FAILURE, 0.0754, False),
            "within 7.5% of the proven bound (0.418442886)",
        ),
        (Gap(3.0, 0.0, None, False), "3 above the proven bound 0"),
        (Gap(2.5, 0.0, None, True), "2.5 above the optimum 0"),
    ],
)
def test_a_gap_reads(gap: Gap, text: str) -> None:
    assert str(gap) == text


def test_a_gap_from_its_bound() -> None:
    """A bound's gap to a value: 0 at the bound (and within 1e-9), relative above it, none
    relative to a bound of 0 (the absolute gap then says it)."""
    assert Bound("travel", 50.0, "spanning trees").gap(50.0 + 1e-10) == 0.0
    assert Bound("travel", 50.0, "spanning trees").gap(60.0) == pytest.approx(0.2)
    assert Bound("idle", 0.0, "zero").gap(0.0) == 0.0
    assert Bound("idle", 0.0, "zero").gap(3.0) is None
    ideal = IdealPoint(
        {
            "failure": Bound("failure", 0.1, "most reliable robots", 0.1, True),
            "idle": Bound("idle", 0.0, "zero"),
            "travel": Bound("travel", 40.0, "constraint model", 44.0),
        }
    )
    gaps = ideal.gaps([(0.1, 3.0, 50.0), (0.2, 4.0, 48.0)])
    assert str(gaps["failure"]) == "optimal (proven)"
    assert str(gaps["idle"]) == "3 above the proven bound 0"
    assert gaps["idle"].relative is None and gaps["idle"].absolute == 3.0
    assert str(gaps["travel"]) == "within 20.0% of the proven bound (40)"
    assert gaps["travel"].to_json() == {
        "best": 48.0,
        "lower_bound": 40.0,
        "absolute": 8.0,
        "relative": pytest.approx(0.2),
        "bound_is_optimum": False,
        "below_bound": False,
    }


# ---- faults of kanoa/exact/bounds.py found on the way


# the model rounds each hop to 1e-6 travel units: its travel bound less half a unit per
# assignment, and the plan's travel unrounded (2 x 0.1000006 once counted 0.200002, above the
# only plan's 0.2000012)
@pytest.mark.parametrize("distance", ["0.1000006", "0.1000004"])
def test_seven_decimal_distances_keep_the_travel_bound_proven(distance: str) -> None:
    """r1 goes a -> b -> c (the only plan with less travel than 10): travel 2 x distance."""
    p = lone(distance)
    mission, table = _setup(p)
    least = _least([pt.vector for pt in exact_front(p, mission, table, KANOA).points])
    assert least["travel"] == pytest.approx(2 * float(distance), abs=1e-12)
    b = ideal_point(p, mission, table, KANOA, time_limit=3, workers=1).bounds["travel"]
    assert b.lower <= least["travel"] + TOLERANCE, b
    assert not b.optimal or abs(b.lower - least["travel"]) <= TOLERANCE, b
    # the model's optimum (two hops of round(distance * 1e6) units) less 1/2 unit for each of
    # its (2 + 1) rounded terms: 0.2000005 and 0.1999985
    hop = round(float(distance) * 10**6)
    assert b.source == "constraint model"
    assert b.lower == pytest.approx((2 * hop - 1.5) / 10**6, abs=1e-12), b


# the model's failure bound admits a success just below the minimum (each term rounded): such
# an allocation is excluded, as certified_front does
def test_a_minimum_success_no_plan_meets_has_no_ideal_point() -> None:
    """The only plans succeed with 0.81 < 0.8100000002: no plan (tests/test_certified.py's
    test_a_minimum_success), so no bound to give."""
    p = lone(minimum="minimum success probability: 0.8100000002")
    mission, table = _setup(p)
    assert exact_front(p, mission, table, KANOA).points == ()
    with pytest.raises(ValueError, match="the problem has no plan"):
        ideal_point(p, mission, table, KANOA, time_limit=3, workers=1)
