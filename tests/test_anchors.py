"""The constraint model's plans inside the search (kanoa/search/anchors.py): the anchor's size from
the mission, the boxes' plans (inside their bounds, shorter than what they started from, and
what Storm says of them), the repeat of a replay, and a solve in a thread that stop() ends.
That the default search finds floor6's exact front with them: tests/test_search.py."""

from __future__ import annotations

import pytest
from conftest import PROBLEMS
from ortools.sat.python import cp_model

from kanoa.exact import ConstraintModel, lexicographic_minimum
from kanoa.exact.constraint_model import solve_interruptibly
from kanoa.language import parse_file
from kanoa.mdp import evaluate
from kanoa.model import distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA
from kanoa.search import ANCHOR_ORDER, Beside, anchor_seconds, box_solutions, model_plans

LARGE = PROBLEMS.parent / "large"


def _model(name: str) -> ConstraintModel:
    problem = parse_file(LARGE / f"{name}.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    return ConstraintModel(problem, mission, table, KANOA)


@pytest.fixture(scope="module")
def floor6() -> ConstraintModel:
    return _model("floor6")


def test_the_anchor_is_sized_from_the_mission(floor6: ConstraintModel) -> None:
    """0.25 units per instance on floor6 (16), none below 16 instances (the hospital) or
    where no robot can ever wait."""
    assert anchor_seconds(floor6.mission) == pytest.approx(4.0)
    hospital = expand_mission(parse_file(PROBLEMS / "hospital.mydsl"))
    assert len(hospital.instances) < 16 and anchor_seconds(hospital) == 0.0


def test_boxes_find_shorter_plans_inside_their_bounds_and_storm_agrees(
    floor6: ConstraintModel,
) -> None:
    """From the least-travel plan (idle 13) and the least-idle one (idle 0) alone, the box of
    idle <= 12 holds a plan shorter than the idle-0 one; every plan a box returns keeps its
    bounds, is shorter than its hint, and evaluates (Storm) to the values the model gave."""
    shortest = floor6.solve("travel", work_limit=1.0, workers=1).solution
    least_idle, _, _, _ = lexicographic_minimum(floor6, ANCHOR_ORDER, work_limit=2.0)
    assert shortest is not None and least_idle is not None
    assert least_idle.values[1] < shortest.values[1]
    known = [shortest, least_idle]
    found = box_solutions(floor6, known, 1.6)
    assert found, "no box found anything"
    top = max(h.values[1] for h in known)
    for s in found:
        assert s.values[1] < top, s.values
        assert s.values[2] < least_idle.values[2], s.values
        ev = evaluate(
            floor6.problem, floor6.mission, floor6.distances, s.allocation, s.orders, KANOA
        )
        assert ev.feasible, ev.reason
        o = ev.objectives
        # failure by the allocation's costs (a sum of rounded logs), idle and travel exactly
        assert floor6.failure_probability(s.allocation) == pytest.approx(o.failure_probability)
        assert floor6.values_of(o.failure_probability, o.idle, o.travel)[1:] == s.values[1:]


def test_the_time_allows_one_box_per_two_least_box_solves() -> None:
    """The lab's plans at idle 13, 8 and 1 leave two gaps: 1.6 s allows two boxes of two
    0.4 s (BOX_LEAST_SECONDS) solves, and the second gap's box (idle <= 12) finds the plan of
    idle 12 as short as the idle-13 one (travel 31); below 1.6 s only the lowest gap's box
    runs, which has nothing better."""
    problem = parse_file(PROBLEMS / "lab.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    lab = ConstraintModel(problem, mission, table, KANOA)
    known = [lab.solve("travel", work_limit=0.3, workers=1).solution] + [
        lab.solve("travel", at_most={"idle": cap}, work_limit=0.3, workers=1, then="idle").solution
        for cap in (11, 7)
    ]
    plans = [k for k in known if k is not None]
    assert [k.values[1:] for k in plans] == [(13, 31), (8, 33), (1, 35)]
    assert box_solutions(lab, plans, 1.59) == []
    assert [s.values[1:] for s in box_solutions(lab, plans, 1.6)] == [(12, 31)]


def test_the_model_plans_repeat_exactly(floor6: ConstraintModel) -> None:
    """One worker within deterministic time: a replay gets the same plans."""
    runs = [model_plans(floor6, [], 0.5, 0.5) for _ in range(2)]
    assert runs[0] and runs[0] == runs[1]


def test_stop_ends_a_solve_in_a_thread_and_refuses_the_next() -> None:
    """A proof that would take minutes, stopped at once: result() returns what the solve had
    (nothing proven), and every later solve of the model returns at once, unknown."""
    model = _model("floor12")
    beside = Beside(model, model.solve, "travel", work_limit=600.0, workers=1)
    beside.stop()
    outcome = beside.result()
    assert not outcome.proven, outcome
    later = model.solve("idle", work_limit=600.0, workers=1)
    assert later.status == "unknown" and later.solution is None and later.seconds == 0.0


def test_a_stop_asked_for_before_the_search_began_still_ends_it() -> None:
    """CP-SAT forgets a stop_search() that comes before its solve has started (the model's
    stop() can fall just there, between its last check and the solve): the waiting loop
    repeats it while the stop holds. A proof of minutes, stopped from the first wait."""
    model = _model("floor12")
    m = model.model.clone()
    m.minimize(model.objective("travel"))
    solver = cp_model.CpSolver()
    solver.parameters.num_workers = 1
    solver.parameters.max_deterministic_time = 600.0
    status = solve_interruptibly(solver, m, lambda: True)
    assert solver.status_name(status) != "OPTIMAL"
    assert solver.deterministic_time < 60.0  # stopped, not run out (a measure of work)


def test_a_failure_in_the_thread_is_raised_in_the_caller(floor6: ConstraintModel) -> None:
    def broken() -> None:
        raise ValueError("no such objective")

    with pytest.raises(ValueError, match="no such objective"):
        Beside(floor6, broken).result()
