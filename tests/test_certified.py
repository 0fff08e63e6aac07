"""The exact front by constraint programming (kanoa/exact/certified.py,
kanoa/exact/constraint_model.py) against the enumeration (kanoa/exact/exhaustive.py) and a plain
brute force (tests/test_exhaustive.py): the same objective vectors, proven complete, every point a
valid plan checked by Storm; what the model refuses, and what a time limit leaves proven. At the
end, three faults found on the way: distances of more than six decimals, a minimum success just
above what a plan reaches, and a presolve bug of OR-Tools 9.15.6755."""

from __future__ import annotations

import dataclasses
import math

import pytest
from branches import reached
from conftest import PROBLEMS
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from lone_robot import lone
from plan_rules import plan_violations
from strategies import small_problems, trade_off_problems
from test_exhaustive import _same, brute_force
from test_windows import in_time, windowed_problems

from kanoa.exact import (
    OBJECTIVES,
    CertifiedFront,
    ConstraintModel,
    NotModelled,
    Outcome,
    TooManyCandidates,
    certified_front,
    exact_front,
)
from kanoa.language import parse, parse_file
from kanoa.mdp import evaluate
from kanoa.model import Distances, Mission, Problem, distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA, KANOA_2022, all_allocations, check_orders, count_allocations


def _setup(problem: Problem) -> tuple[Mission, Distances]:
    mission = expand_mission(problem)
    return mission, distances(problem, needed_pairs(problem, mission.sites))


HOSPITAL_FRONT = [(1 - 0.581557114, 1.0, 57.0), (1 - 0.581557114, 2.0, 56.0)]


@pytest.fixture(scope="module")
def hospital():
    p = parse_file(PROBLEMS / "hospital.mydsl")
    return (p, *_setup(p))


def _order_sets(problem: Problem) -> int:
    """How many order sets the brute force tries: every permutation of every robot's list."""
    return sum(
        math.prod(math.factorial(len(t)) for t in a.tasks.values())
        for a in all_allocations(problem)
    )


def _check_points(
    problem: Problem, mission: Mission, table: Distances, front: CertifiedFront
) -> None:
    """Every point: valid orders (kanoa.schedule.orders), a plan that breaks no rule of spec §4-§5
    (tests/plan_rules.py), and Storm's objectives as the point says."""
    for pt in front.points:
        verdict = check_orders(mission, pt.allocation, pt.orders)
        assert verdict, (verdict, pt.allocation, pt.orders)
        ev = evaluate(problem, mission, table, pt.allocation, pt.orders, KANOA, plan=True)
        assert ev.feasible and ev.plan is not None, ev.reason
        assert plan_violations(problem, ev.plan.to_json(), mission=mission, distances=table) == []
        o = ev.objectives
        assert _same([pt.vector], [(o.failure_probability, o.idle, o.travel)]), (pt, o)


def _certified_is_exact(problem: Problem, max_candidates: int, max_order_sets: int) -> None:
    """The certified front, complete and proven, against the enumeration's and the brute
    force's (the brute force only up to `max_order_sets`)."""
    orders = _order_sets(problem)
    event(f"{'over' if orders > max_order_sets else 'at most'} {max_order_sets:,} order sets")
    assume(orders <= max_order_sets)
    mission, table = _setup(problem)
    try:
        exact = exact_front(problem, mission, table, KANOA, max_candidates=max_candidates)
    except TooManyCandidates:
        event("too many candidates")
        reached(False, "a non-empty front")
        return
    front = certified_front(problem, mission, table, KANOA, workers=1)
    assert front.complete and front.stopped is None, front
    assert all(pt.proven for pt in front.points)
    got = [pt.vector for pt in front.points]
    want = [pt.vector for pt in exact.points]
    assert _same(got, want), (got, want)
    assert len(got) == len(want), (got, want)  # one point per vector
    brute = brute_force(problem, KANOA)
    assert _same(got, brute), (got, brute)
    _check_points(problem, mission, table, front)
    n = len(got)
    event(
        "empty front" if n == 0 else "1 point" if n == 1 else f"{min(n, 3)}{'+' * (n >= 3)} points"
    )
    reached(n > 0, "a non-empty front")  # an empty front on every side checks little


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    in_time(
        small_problems(max_robots=3, max_mission=2, areas=False),
        st.integers(8, 40),
        st.one_of(st.none(), st.integers(0, 4)),
    ),
    st.one_of(st.none(), st.sampled_from([0.5, 0.6, 0.75])),
)
def test_the_certified_front_is_the_enumerations_and_the_brute_forces(
    problem: Problem, min_success: float | None
) -> None:
    c = dataclasses.replace(problem.constraints, min_success=min_success)
    _certified_is_exact(dataclasses.replace(problem, constraints=c), 5_000, 5_000)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trade_off_problems(max_robots=3, max_mission=3))
def test_the_certified_front_of_trade_offs(problem: Problem) -> None:
    """Robots that may all do everything, with their own successes, speeds and starts:
    fronts of several points, each round cutting more of the plans away."""
    _certified_is_exact(problem, 20_000, 2_000)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(windowed_problems().filter(lambda p: count_allocations(p) > 0))
def test_the_certified_front_of_windowed_problems(problem: Problem) -> None:
    """Time windows (spec §7): a start no earlier than the window opens, an end no later than
    it closes, and the wait for it idle (tests/test_windows.py's problems)."""
    _certified_is_exact(problem, 2_000, 5_000)


def test_the_hospitals_certified_front(hospital) -> None:
    """The enumeration's front (tests/test_exhaustive.py), complete, found in lexicographic
    order: least failure, then least idle."""
    p, mission, table = hospital
    front = certified_front(p, mission, table, KANOA, workers=1)
    exact = exact_front(p, mission, table, KANOA)
    assert front.complete and front.stopped is None
    assert [pt.proven for pt in front.points] == [True, True]
    assert _same([pt.vector for pt in front.points], [pt.vector for pt in exact.points])
    assert _same([pt.vector for pt in front.points], HOSPITAL_FRONT)
    assert [pt.vector[1] for pt in front.points] == [1.0, 2.0]
    _check_points(p, mission, table, front)


# ---- what the model refuses


def _retry_only(text: str) -> str:
    """hospital-retry.mydsl with only r5's `on failure: retry 2`."""
    text = text.replace(", on failure: help 5", "").replace(", on failure: retry 1", "")
    assert text.count("on failure:") == 2 and "retry 2" in text
    return text


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda text: text, r"^'on failure: help' of r1 doing move: recovery after failure"),
        (_retry_only, r"^'on failure: retry' of r5 doing floor: recovery after failure"),
    ],
    ids=["help", "retry 2"],
)
def test_recovery_after_failure_is_not_modelled(edit, message) -> None:
    """Spec §8 makes the objectives expected values over the attempts' outcomes: refused in
    one line, by the model and so by the front."""
    p = parse(edit((PROBLEMS / "hospital-retry.mydsl").read_text()), "hospital-retry.mydsl")
    mission, table = _setup(p)
    for attempt in (
        lambda: ConstraintModel(p, mission, table, KANOA),
        lambda: certified_front(p, mission, table, KANOA, workers=1),
    ):
        with pytest.raises(NotModelled, match=message) as e:
            attempt()
        assert "\n" not in str(e.value)


def test_kanoa_2022_is_not_modelled(hospital_file) -> None:
    p = parse_file(hospital_file)
    mission, table = _setup(p)
    for attempt in (
        lambda: ConstraintModel(p, mission, table, KANOA_2022),
        lambda: certified_front(p, mission, table, KANOA_2022, workers=1),
    ):
        with pytest.raises(
            NotModelled,
            match=r"^the constraint model has the kanoa semantics only, not kanoa-2022 \(",
        ) as e:
            attempt()
        assert "\n" not in str(e.value)


MOVERS_FRONT = [(0.3439, 1.0, 33.0), (0.3439, 2.0, 32.0)]


def _movers(hospital_file, recovery: str = "") -> Problem:
    """The hospital's two movers and their two joint moves (a front of two points)."""
    text = hospital_file.read_text().replace("probability: 0.9)", f"probability: 0.9{recovery})")
    p = parse(text, "movers.mydsl")
    return dataclasses.replace(
        p,
        robots=tuple(r for r in p.robots if r.name in ("r1", "r2")),
        mission=tuple(m for m in p.mission if m.name in ("m1", "m2")),
    )


def test_retry_0_is_no_recovery(hospital_file) -> None:
    plain, none = _movers(hospital_file), _movers(hospital_file, ", on failure: retry 0")
    assert none.robot["r1"].capabilities[0].recovery.kind == "retry"
    fronts = []
    for p in (plain, none):
        mission, table = _setup(p)
        front = certified_front(p, mission, table, KANOA, workers=1)
        assert front.complete
        fronts.append([pt.vector for pt in front.points])
    assert fronts[0] == fronts[1]
    assert _same(fronts[0], MOVERS_FRONT)


# ---- time limits: what is proven, and only that


@dataclasses.dataclass(frozen=True)
class _Solve:
    objective: str
    at_most: tuple[tuple[str, int], ...]  # the bounds on the objectives
    round: int  # -1: the ideal point's solves; then the rounds of the boxes, from 0
    status: str
    plan: tuple | None  # (allocation, orders) of its solution
    values: tuple[int, int, int] | None


class _Recording(ConstraintModel):
    """The model, with every solve kept. The first solves, one per objective and unbounded,
    are the ideal point's; after them each failure solve starts a round (a box's
    lexicographic minimum). `stop` = (round, objective, status) makes the time run out in
    that solve of that round: it ends with `status` ("feasible": its plan, not proven
    optimal; "unknown": nothing), and every later solve finds nothing ("unknown")."""

    def __init__(self, *args, stop: tuple[int, str, str] | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.stop = stop
        self.out_of_time = False
        self.log: list[_Solve] = []
        self.round = -1

    def solve(self, objective: str, **kwargs) -> Outcome:
        at_most = tuple(sorted((kwargs.get("at_most") or {}).items()))
        n = len(self.log)
        ideal = self.round == -1 and not at_most and n < 3 and objective == OBJECTIVES[n]
        if not ideal:
            self.round += objective == "failure" or self.round == -1
        out = super().solve(objective, **kwargs)
        if self.stop is not None and not self.out_of_time:
            if (self.round, objective) == self.stop[:2] and not ideal:
                self.out_of_time = True
                solution = None if self.stop[2] == "unknown" else out.solution
                out = dataclasses.replace(out, status=self.stop[2], solution=solution)
        elif self.out_of_time:
            out = dataclasses.replace(out, status="unknown", solution=None, bound=None)
        s = out.solution
        plan = None if s is None else (s.allocation, s.orders)
        values = None if s is None else s.values
        rnd = -1 if ideal else self.round
        self.log.append(_Solve(objective, at_most, rnd, out.status, plan, values))
        return out

    def proved(self, plan: tuple) -> bool:
        """Whether a round has its three solves, each optimal, the last with this plan: least
        failure in its box, least idle at that failure, least travel at both."""
        for k in {s.round for s in self.log if s.round >= 0}:
            mine = [s for s in self.log if s.round == k]
            if [s.objective for s in mine] != list(OBJECTIVES):
                continue
            if any(s.status != "optimal" for s in mine) or mine[-1].plan != plan:
                continue
            box = dict(mine[0].at_most)
            f, i = mine[0].values[0], mine[1].values[1]
            if dict(mine[1].at_most) == {**box, "failure": f} and dict(mine[2].at_most) == {
                **box,
                "failure": f,
                "idle": i,
            }:
                return True
        return False


def _proven_as_solved(model: _Recording, front: CertifiedFront, exact: list) -> None:
    """A point is proven exactly when its round's three solves were optimal, and the front is
    complete only when every solve finished (optimal, or proving its box empty); a proven
    point is on the exact front, and every point is a plan that Storm finds feasible."""
    for pt in front.points:
        assert pt.proven == model.proved((pt.allocation, pt.orders)), (pt, model.log)
        assert pt.evaluation.feasible
        if pt.proven:
            assert any(_same([pt.vector], [v]) for v in exact), pt.vector
    finished = all(s.status in ("optimal", "infeasible") for s in model.log)
    assert front.complete <= finished, model.log
    if front.complete:
        assert front.stopped is None and _same([pt.vector for pt in front.points], exact)
        assert all(pt.proven for pt in front.points)
    else:
        assert front.stopped == "time limit"
    assert front.solves == len(model.log)
    assert front.proven == sum(pt.proven for pt in front.points)


@pytest.mark.parametrize("limit", [0.0, 1e-3])
def test_no_time_no_points(hospital, limit: float) -> None:
    p, mission, table = hospital
    front = certified_front(p, mission, table, KANOA, time_limit=limit, workers=1)
    assert not front.complete and front.stopped == "time limit"
    assert front.proven == 0 and not any(pt.proven for pt in front.points)


@pytest.mark.parametrize(
    ("stop", "proven"),
    [
        ((0, "idle", "unknown"), [False]),  # the round's plan so far: its least failure
        ((0, "idle", "feasible"), [False]),
        ((0, "travel", "feasible"), [False]),  # least failure and idle, not the least travel
        ((1, "failure", "unknown"), [True]),  # the second round found nothing in time
        ((1, "failure", "feasible"), [True, False]),
        ((1, "idle", "unknown"), [True, False]),
        ((1, "travel", "feasible"), [True, False]),
        ((2, "failure", "unknown"), [True, True]),  # both points, not proven to be all
    ],
)
def test_a_stopped_solve_proves_nothing(hospital_file, stop, proven) -> None:
    """The movers' front is two points: the time running out in a solve leaves its round's
    point unproven (or finds none) and ends the run."""
    p = _movers(hospital_file)
    mission, table = _setup(p)
    model = _Recording(p, mission, table, KANOA, stop=stop)
    front = certified_front(p, mission, table, KANOA, workers=1, model=model)
    assert model.out_of_time
    assert [pt.proven for pt in front.points] == proven
    assert not front.complete and front.stopped == "time limit"
    _proven_as_solved(model, front, MOVERS_FRONT)


def test_out_of_time_from_the_first_solve(hospital_file) -> None:
    p = _movers(hospital_file)
    mission, table = _setup(p)
    model = _Recording(p, mission, table, KANOA)
    model.out_of_time = True
    front = certified_front(p, mission, table, KANOA, workers=1, model=model)
    assert front.points == () and not front.complete and front.stopped == "time limit"


@pytest.mark.parametrize("limit", [0.02, 0.3, 1.0])
def test_a_time_limit_leaves_only_finished_solves_proven(hospital, limit: float) -> None:
    """Real time limits: wherever the limit falls, the proofs are those of finished solves."""
    p, mission, table = hospital
    model = _Recording(p, mission, table, KANOA)
    front = certified_front(p, mission, table, KANOA, time_limit=limit, workers=1, model=model)
    _proven_as_solved(model, front, HOSPITAL_FRONT)


def test_the_movers_run_ends_in_a_proof(hospital_file) -> None:
    p = _movers(hospital_file)
    mission, table = _setup(p)
    model = _Recording(p, mission, table, KANOA)
    seen = []
    front = certified_front(p, mission, table, KANOA, workers=1, model=model, on_point=seen.append)
    assert seen == list(front.points) and front.proven == 2 and front.complete
    assert all(s.status == "optimal" for s in model.log[:-1])
    _proven_as_solved(model, front, MOVERS_FRONT)


# ---- faults of kanoa/exact/certified.py and kanoa/exact/constraint_model.py found on the way


def _stop_at_a_repeat(front: list):
    """on_point: Ctrl-C (the run ends "interrupted") when a vector comes a second time."""

    def on_point(pt) -> None:
        if any(_same([pt.vector], [q.vector]) for q in front):
            raise KeyboardInterrupt
        front.append(pt)

    return on_point


@pytest.mark.parametrize(
    "distance",
    [
        "3.0",
        "0.125",
        # seven decimals: the model rounds each hop to 1e-6 units (2 * 100000) where Storm's
        # sum rounds to 200001; an exclusion by the latter found the point again every round
        "0.1000004",
    ],
)
def test_fractional_distances(distance: str) -> None:
    """Given distances are whole in the model's travel units up to six decimals and rounded
    beyond; the front is m1 then m2 (travel twice the distance), once."""
    p = lone(distance)
    mission, table = _setup(p)
    seen: list = []
    front = certified_front(
        p, mission, table, KANOA, workers=1, on_point=_stop_at_a_repeat(seen), time_limit=30
    )
    assert front.complete and front.stopped is None, front.stopped
    assert _same([pt.vector for pt in front.points], [(0.19, 0.0, 2 * float(distance))])


@pytest.mark.parametrize(
    "minimum",
    [
        "0.81",
        "0.8100001",
        # the model's bound on the failure cost admits a success just below the minimum
        # (0.81 < 0.8100000002), which Storm refuses: the allocation is excluded
        "0.8100000002",
    ],
)
def test_a_minimum_success(minimum: str) -> None:
    """The only plans succeed with 0.81: the front is theirs at a minimum of 0.81, empty
    above it."""
    p = lone(minimum=f"minimum success probability: {minimum}")
    mission, table = _setup(p)
    front = certified_front(p, mission, table, KANOA, workers=1)
    exact = exact_front(p, mission, table, KANOA)
    assert front.complete
    got = [pt.vector for pt in front.points]
    assert _same(got, [pt.vector for pt in exact.points])
    assert _same(got, [(0.19, 0.0, 6.0)] if minimum == "0.81" else [])


THREE_JOBS = """ProblemSpecification {
WorldModel:
    l0 : (x 0.0 y 0.0)
    l1 : (x 0.0 y 1.0)
TasksModel:
    a0 : 1 robots needed
RobotsModel:
  robots:
    r0: at initial location l0 has velocity 1.0
        can do (a0 - time required: 1.0, success probability: 0.7)
    r1: at initial location l0 has velocity 1.0
        can do (a0 - time required: 1.0, success probability: 0.7)
    r2: at initial location l1 has velocity 1.0
        can do (a0 - time required: 1.0, success probability: 0.8)
Mission:
    m0: atomic task a0 at l0
    m1: atomic task a0 at l0
    m2: atomic task a0 at l0
    time available: 30
}"""


# OR-Tools 9.15.6755's presolve (ProcessSetPPC: 'setppc: removed infeasible linear constraint')
# found the second round infeasible although r0 and r1 doing the three jobs (travel 0) is better
# in travel than the first point (hypothesis, trade_off_problems); the model sets
# presolve_inclusion_work_limit = 0
def test_three_jobs_at_the_start_of_two_robots() -> None:
    """r2 (0.8) does the three jobs one away (failure 0.488, travel 1), or r0 and r1 (0.7)
    where they are (failure 0.657, travel 0)."""
    p = parse(THREE_JOBS, "three.mydsl")
    mission, table = _setup(p)
    want = [(1 - 0.8**3, 0.0, 1.0), (1 - 0.7**3, 0.0, 0.0)]
    assert _same([pt.vector for pt in exact_front(p, mission, table, KANOA).points], want)
    front = certified_front(p, mission, table, KANOA, workers=1)
    assert front.complete
    assert _same([pt.vector for pt in front.points], want), [pt.vector for pt in front.points]
