"""Evaluating robot orders: one MDP per cluster, checked by Storm, combined into objectives.

Failure probability = 1 - product of the clusters' success probabilities; idle and travel
add up. Plans come from Storm's minimum-idle policy, and their objectives, recomputed from the
steps (spec §5), must equal Storm's values.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import MutableMapping
from dataclasses import dataclass

from kanoa.allocate import Allocation
from kanoa.check import DEFAULT_MAX_STATES, DEFAULT_TIME_LIMIT, CheckResult, check_cluster
from kanoa.cluster import Cluster, cluster_robots
from kanoa.instances import Mission
from kanoa.mdp import PrismModel, build_mdp
from kanoa.orders import Orders
from kanoa.plan import Objectives, Plan, objectives_of, steps_from_path
from kanoa.problem import Problem
from kanoa.semantics import Job, Semantics, make_job
from kanoa.world import Distances


@dataclass(frozen=True)
class Limits:
    max_states: int = DEFAULT_MAX_STATES
    time_limit: float = DEFAULT_TIME_LIMIT


@dataclass(frozen=True)
class ClusterResult:
    cluster: Cluster
    job: Job
    model: PrismModel
    result: CheckResult
    cached: bool = False

    @property
    def model_hash(self) -> str:
        return model_hash(self.model.text)


def model_hash(text: str) -> str:
    """The name a PRISM model is cached, logged and replayed under."""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Evaluation:
    status: str  # "ok" (every cluster checked), "limit" or "error"
    feasible: bool
    objectives: Objectives | None  # None unless feasible
    clusters: tuple[ClusterResult, ...]
    reason: str | None = None  # why not feasible (the constraint that fails), or the limit
    plan: Plan | None = None


# Keyed by the model text (a hash of it) and whether a plan was asked for: the text is
# determined by the cluster, its robots' orders and the semantics.
Cache = MutableMapping[tuple[str, bool], CheckResult]


def cluster_jobs(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    allocation: Allocation,
    orders: Orders,
    semantics: Semantics,
) -> list[Job]:
    """The scheduling job of every cluster of an allocation, for the given orders."""
    robot_order = tuple(r.name for r in problem.robots)
    return [
        make_job(problem, mission, distances, allocation, c, orders.restrict(c.robots), semantics)
        for c in cluster_robots(mission, allocation, robot_order)
    ]


def cache_key(model: PrismModel, plan: bool = False) -> tuple[str, bool]:
    return (hashlib.sha256(model.text.encode()).hexdigest(), plan)


def evaluate(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    allocation: Allocation,
    orders: Orders,
    semantics: Semantics,
    *,
    reduced: bool = True,
    plan: bool = False,
    limits: Limits = Limits(),
    cache: Cache | None = None,
) -> Evaluation:
    """Check every cluster of the orders; with `plan`, also follow the min-idle policy."""
    results = [
        check_job(job, reduced=reduced, plan=plan, limits=limits, cache=cache)
        for job in cluster_jobs(problem, mission, distances, allocation, orders, semantics)
    ]
    return combine(problem, tuple(results), semantics, plan=plan, reduced=reduced, limits=limits)


def check_job(
    job: Job,
    *,
    reduced: bool = True,
    plan: bool = False,
    limits: Limits = Limits(),
    cache: Cache | None = None,
) -> ClusterResult:
    model = build_mdp(job, reduced=reduced)
    key = cache_key(model, plan)
    if cache is not None and key in cache:
        return ClusterResult(_cluster_of(job), job, model, cache[key], cached=True)
    result = check_cluster(
        model.text,
        state_bound=model.state_bound,
        max_states=limits.max_states,
        time_limit=limits.time_limit,
        scheduler=plan,
    )
    if cache is not None and result.status == "ok":
        cache[key] = result
    return ClusterResult(_cluster_of(job), job, model, result)


def _cluster_of(job: Job) -> Cluster:
    return Cluster(tuple(r.robot for r in job.robots), job.instances)


def combine(
    problem: Problem,
    clusters: tuple[ClusterResult, ...],
    semantics: Semantics,
    *,
    plan: bool = False,
    reduced: bool = True,
    limits: Limits = Limits(),
) -> Evaluation:
    for c in clusters:
        if c.result.status != "ok":
            who = ", ".join(c.cluster.robots)
            return Evaluation(
                c.result.status, False, None, clusters, f"cluster {who}: {c.result.message}"
            )
    for c in clusters:
        if not c.result.is_feasible:
            reason = diagnose(c.job, reduced=reduced, limits=limits)
            return Evaluation("ok", False, None, clusters, reason)
    success = math.prod(c.result.success for c in clusters)
    objectives = Objectives(
        1.0 - success,
        sum(c.result.idle or 0.0 for c in clusters),
        sum(c.result.travel or 0.0 for c in clusters) + semantics.travel_offset,
    )
    the_plan = None
    if plan:
        steps = {}
        for c in clusters:
            steps.update(steps_from_path(c.job, c.result.path))
        recomputed = objectives_of([c.job for c in clusters], steps)
        if not recomputed.close_to(objectives):
            raise AssertionError(f"plan objectives {recomputed} differ from Storm's {objectives}")
        robots = tuple((r.name, steps[r.name]) for r in problem.robots if r.name in steps)
        the_plan = Plan(problem.name, semantics.name, objectives, robots)
    return Evaluation("ok", True, objectives, clusters, None, the_plan)


def diagnose(job: Job, *, reduced: bool = True, limits: Limits = Limits()) -> str:
    """Which constraint makes a cluster infeasible: relax the limits and check again."""
    who = ", ".join(r.robot for r in job.robots)
    horizon = sum(s.travel + s.duration for r in job.robots for s in r.steps) + 1
    loose_time = max(horizon, job.time_available)

    def feasible(j: Job, plan: bool = False) -> ClusterResult | None:
        c = check_job(j, reduced=reduced, plan=plan, limits=limits)
        return c if c.result.is_feasible else None

    relaxed = feasible(dataclasses.replace(job, time_available=loose_time, max_idle=None), True)
    if relaxed is None:
        return f"cluster {who}: no schedule follows these orders"
    ends = steps_from_path(relaxed.job, relaxed.result.path)
    latest = max((s[-1].end for s in ends.values() if s), default=0)
    idle = max(sum(s.start - s.arrive for s in steps) for steps in ends.values())
    too_short = (
        f"time available {job.time_available} is too short (the earliest schedule ends at {latest})"
    )
    too_idle = f"max idle {job.max_idle} is too small (the earliest schedule idles {idle})"
    if job.max_idle is not None and feasible(dataclasses.replace(job, max_idle=None)):
        return f"cluster {who}: {too_idle}"
    if feasible(dataclasses.replace(job, time_available=loose_time)):
        return f"cluster {who}: {too_short}"
    return f"cluster {who}: {too_short}; {too_idle}"
