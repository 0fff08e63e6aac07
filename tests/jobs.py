"""Scheduling jobs for tests: random small problems -> allocation -> orders -> cluster jobs."""

from __future__ import annotations

from hypothesis import strategies as st

from kanoa.model import Problem, distances, expand_mission, needed_pairs
from kanoa.schedule import (
    KANOA,
    KANOA_2022,
    Job,
    RobotSteps,
    Semantics,
    Step,
    allocations,
    cluster_robots,
    make_job,
    random_orders,
)


def jobs_of(problem: Problem, seed: int, semantics: Semantics = KANOA) -> list[Job]:
    """The cluster jobs of one random allocation and one random set of orders."""
    mission = expand_mission(problem)
    allocation = allocations(problem, 1, seed=seed)[0]
    orders = random_orders(mission, allocation, 1, seed=seed)[0]
    table = distances(problem, needed_pairs(problem, mission.sites))
    robot_order = tuple(r.name for r in problem.robots)
    return [
        make_job(problem, mission, table, allocation, c, orders.restrict(c.robots), semantics)
        for c in cluster_robots(mission, allocation, robot_order)
    ]


@st.composite
def ordered_jobs(draw: st.DrawFn, semantics: Semantics = KANOA_2022) -> Job:
    """Random jobs of 2-3 robots rich in what makes kanoa-2022 order-sensitive: predecessors
    of other robots (the guard on their current clock), joint steps, joint predecessors, tight
    time and idle limits. Instances are placed in one global order and each robot's order is
    that order restricted to it; predecessors come from earlier instances."""
    robots = [f"r{k}" for k in range(draw(st.integers(2, 3)))]
    n = draw(st.integers(3, 7))
    orders: dict[str, list[tuple[str, int, int]]] = {r: [] for r in robots}
    preds: dict[str, set[str]] = {}
    for i in range(n):
        inst = f"i{i}"
        first = draw(st.sampled_from(robots))
        mine = [first]
        if draw(st.integers(0, 3)) == 0:  # joint, one instance in four
            mine.append(draw(st.sampled_from([r for r in robots if r != first])))
        for r in mine:
            orders[r].append((inst, draw(st.integers(0, 4)), draw(st.integers(1, 4))))
        if i:
            preds[inst] = set(
                draw(st.lists(st.sampled_from([f"i{k}" for k in range(i)]), max_size=2))
            )
    work = max(sum(t + d for _, t, d in v) for v in orders.values())
    return hand_job(
        {r: v for r, v in orders.items() if v},
        preds,
        time_available=work + draw(st.integers(0, 20)),
        max_idle=draw(st.sampled_from([1, 3, 6, 10, 30])),
        success=draw(st.sampled_from([0.8, 0.95, 1.0])),
        semantics=semantics,
    )


def hand_job(
    orders: dict[str, list[tuple[str, int, int]]],
    preds: dict[str, set[str]],
    time_available: int = 100,
    max_idle: int = 30,
    success: float = 0.9,
    semantics: Semantics = KANOA_2022,
) -> Job:
    """Robot -> [(instance, travel, duration)]; an instance listed by two robots is joint."""
    robots, partners = [], {}
    for r, steps in orders.items():
        out = []
        for inst, travel, duration in steps:
            out.append(Step(inst, "t", "l", "l", float(travel), travel, duration, success))
            partners.setdefault(inst, []).append(r)
        robots.append(RobotSteps(r, "l", tuple(out)))
    return Job(
        semantics,
        tuple(robots),
        {i: frozenset(preds.get(i, ())) for i in partners},
        {i: tuple(v) for i, v in partners.items()},
        time_available,
        max_idle,
    )
