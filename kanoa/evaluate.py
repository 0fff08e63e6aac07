"""Evaluating robot orders: one MDP per cluster, checked by Storm, combined into objectives.

Failure probability = 1 - product of the clusters' success probabilities; idle and travel
add up. Plans come from Storm's minimum-idle policy, and their objectives, recomputed from the
steps (spec §5), must equal Storm's values. A plan is feasible when every cluster can finish
within the time limits and, under `minimum success probability`, it succeeds often enough.

Every Storm call goes through `run_check`; with a `Cache`, each distinct model (and limits) is
checked once, whatever its result, and each infeasible cluster model is diagnosed once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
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
    # How far from feasible, so that a search can rank infeasible plans: 0 when feasible; in
    # (0, 1) the limits' relative excess e as e / (1 + e), or the relative shortfall of the
    # success probability; 1 when the model checker stopped at a limit or an error.
    violation: float = 0.0


@dataclass(frozen=True)
class Diagnosis:
    reason: str  # which constraint makes the cluster infeasible, and by how much
    excess: float  # how far the schedule exceeds the limits, relative to them (> 0)


# A model's key: a hash of its text (determined by the cluster, its robots' orders and the
# semantics) and whether a plan was asked for.
Key = tuple[str, bool]


class Cache:
    """Check results per model key and diagnoses per infeasible model, with the counts of the
    hit rate. Results of every status are kept: for the same model text and limits Storm would
    give the same answer again (and a model over a limit would cost its whole limit again).
    Every Storm call is one lookup that missed, so hits / lookups = 1 - calls / lookups."""

    def __init__(self) -> None:
        self.results: dict[Key, tuple[CheckResult, Limits]] = {}
        self.diagnoses: dict[tuple[Key, Limits], Diagnosis] = {}
        # Checked ahead of their lookup (a batch in parallel): that lookup counts the miss.
        self.ahead: set[Key] = set()
        self.hits = 0
        self.lookups = 0

    def __len__(self) -> int:
        return len(self.results)

    def holds(self, key: Key, limits: Limits) -> bool:
        """Whether a lookup would find a result (not counted)."""
        found = self.results.get(key)
        # A result within limits holds under any limits; one that hit a limit only under the
        # same limits.
        return found is not None and (found[0].status == "ok" or found[1] == limits)

    def lookup(self, key: Key, limits: Limits) -> tuple[CheckResult | None, bool]:
        """The result stored for a model, if any, and whether this lookup was a hit."""
        self.lookups += 1
        if not self.holds(key, limits):
            return None, False
        if key in self.ahead:
            self.ahead.discard(key)
            return self.results[key][0], False
        self.hits += 1
        return self.results[key][0], True

    def store(self, key: Key, result: CheckResult, limits: Limits, *, ahead: bool = False) -> None:
        self.results[key] = (result, limits)
        if ahead:
            self.ahead.add(key)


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


def cache_key(model: PrismModel, plan: bool = False) -> Key:
    return (hashlib.sha256(model.text.encode()).hexdigest(), plan)


def run_check(
    text: str, state_bound: int | None, limits: Limits, plan: bool = False
) -> CheckResult:
    """The one way a cluster model reaches Storm (a module-level function: pool workers get
    it by name)."""
    return check_cluster(
        text,
        state_bound=state_bound,
        max_states=limits.max_states,
        time_limit=limits.time_limit,
        scheduler=plan,
    )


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
    return combine(
        problem, tuple(results), semantics, plan=plan, reduced=reduced, limits=limits, cache=cache
    )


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
    if cache is not None:
        found, hit = cache.lookup(key, limits)
        if found is not None:
            return ClusterResult(_cluster_of(job), job, model, found, cached=hit)
    result = run_check(model.text, model.state_bound, limits, plan)
    if cache is not None:
        cache.store(key, result, limits)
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
    cache: Cache | None = None,
) -> Evaluation:
    for c in clusters:
        if c.result.status != "ok":
            who = ", ".join(c.cluster.robots)
            reason = f"cluster {who}: {c.result.message}"
            return Evaluation(c.result.status, False, None, clusters, reason, violation=1.0)
    infeasible = [c for c in clusters if not c.result.is_feasible]
    if infeasible:
        # The first infeasible cluster names the reason; every one adds to the violation (the
        # rest only by their earliest schedule: one check each, not a full diagnosis).
        first = diagnosis(
            infeasible[0].job,
            reduced=reduced,
            limits=limits,
            cache=cache,
            model=infeasible[0].model,
        )
        excess = first.excess + sum(_excess(c.job, reduced, limits, cache) for c in infeasible[1:])
        return Evaluation(
            "ok", False, None, clusters, first.reason, violation=excess / (1.0 + excess)
        )
    success = math.prod(c.result.success for c in clusters)
    min_success = problem.constraints.min_success
    if min_success is not None and success < min_success - 1e-12:
        reason = f"success probability below the minimum {min_success:g} (found {success:.9f})"
        shortfall = (min_success - success) / min_success
        return Evaluation("ok", False, None, clusters, reason, violation=shortfall)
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


def diagnose(
    job: Job, *, reduced: bool = True, limits: Limits = Limits(), cache: Cache | None = None
) -> str:
    """Which constraint makes a cluster infeasible (relax the limits and check again)."""
    return diagnosis(job, reduced=reduced, limits=limits, cache=cache).reason


def diagnosis(
    job: Job,
    *,
    reduced: bool = True,
    limits: Limits = Limits(),
    cache: Cache | None = None,
    model: PrismModel | None = None,
) -> Diagnosis:
    """Which constraint makes a cluster infeasible and by how much; with a cache, each
    infeasible model (`model`: the job's, if already built) is diagnosed once."""
    if cache is None:
        return _diagnosis(job, reduced, limits, None)
    key = (cache_key(model or build_mdp(job, reduced=reduced)), limits)
    found = cache.diagnoses.get(key)
    if found is None:
        found = cache.diagnoses[key] = _diagnosis(job, reduced, limits, cache)
    return found


def _loose_time(job: Job) -> int:
    """A time available that no schedule following the orders needs more of."""
    horizon = sum(s.travel + s.duration for r in job.robots for s in r.steps) + 1
    return max(horizon, job.time_available)


def _earliest(
    job: Job, reduced: bool, limits: Limits, cache: Cache | None
) -> tuple[int, int] | None:
    """The end and the largest robot idle of the least-idle schedule with the time limits
    lifted (under `kanoa`, the earliest schedule), or None when there is none."""
    loose = dataclasses.replace(job, time_available=_loose_time(job), max_idle=None)
    c = check_job(loose, reduced=reduced, plan=True, limits=limits, cache=cache)
    if not c.result.is_feasible:
        return None
    ends = steps_from_path(c.job, c.result.path)
    latest = max((s[-1].end for s in ends.values() if s), default=0)
    idle = max(sum(s.start - s.arrive for s in steps) for steps in ends.values())
    return latest, idle


def _excess(job: Job, reduced: bool, limits: Limits, cache: Cache | None) -> float:
    """How far the earliest schedule exceeds the time available and max idle, relative to
    them (1 when no schedule exists)."""
    found = _earliest(job, reduced, limits, cache)
    return 1.0 if found is None else _relative_excess(job, *found)


def _relative_excess(job: Job, latest: int, idle: int) -> float:
    late = max(latest - job.time_available, 0) / max(job.time_available, 1)
    over = 0.0 if job.max_idle is None else max(idle - job.max_idle, 0) / max(job.max_idle, 1)
    # An infeasible cluster is never 0 away (a quirk of kanoa-2022 could make it look so).
    return max(late + over, 1e-6)


def _diagnosis(job: Job, reduced: bool, limits: Limits, cache: Cache | None) -> Diagnosis:
    who = ", ".join(r.robot for r in job.robots)

    def feasible(j: Job) -> bool:
        return check_job(j, reduced=reduced, limits=limits, cache=cache).result.is_feasible

    found = _earliest(job, reduced, limits, cache)
    if found is None:
        return Diagnosis(f"cluster {who}: no schedule follows these orders", 1.0)
    latest, idle = found
    excess = _relative_excess(job, latest, idle)
    too_short = (
        f"time available {job.time_available} is too short (the earliest schedule ends at {latest})"
    )
    too_idle = f"max idle {job.max_idle} is too small (the earliest schedule idles {idle})"
    if job.max_idle is not None and feasible(dataclasses.replace(job, max_idle=None)):
        return Diagnosis(f"cluster {who}: {too_idle}", excess)
    if feasible(dataclasses.replace(job, time_available=_loose_time(job))):
        return Diagnosis(f"cluster {who}: {too_short}", excess)
    return Diagnosis(f"cluster {who}: {too_short}; {too_idle}", excess)
