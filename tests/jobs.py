"""Scheduling jobs for tests: random small problems -> allocation -> orders -> cluster jobs."""

from __future__ import annotations

from kanoa.allocate import allocations
from kanoa.cluster import cluster_robots
from kanoa.instances import expand_mission
from kanoa.orders import random_orders
from kanoa.problem import Problem
from kanoa.semantics import KANOA, Job, Semantics, make_job
from kanoa.world import distances, needed_pairs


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
