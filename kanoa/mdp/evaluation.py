"""Evaluating robot orders: one MDP per cluster, checked by Storm, combined into objectives.

Failure probability = 1 - product of the clusters' success probabilities; idle and travel
add up. Plans come from Storm's minimum-idle policy, and their objectives, recomputed from the
steps (spec §5), must equal Storm's values. A plan is feasible when every cluster can finish
within the time limits and, under `minimum success probability`, it succeeds often enough.

Builders: `explicit` (the default) generates each cluster's MDP directly (kanoa/mdp/explicit.py)
and gives it to Storm's sparse engine; `prism` has Storm parse and build the PRISM text. Both
give the same model and values; the PRISM text stays the record, generated only when a caller
asks for it (`ClusterModel.text`: to log, write or replay a model), once per distinct model.
The unreduced, paper-style models are PRISM only.

Every Storm call goes through `run_check`; with a `Cache`, each distinct cluster job (and
limits) is checked once, whatever its result, keyed by the job itself (a hit costs no model
text), and each infeasible cluster is diagnosed once. Under `kanoa` a diagnosis is read off the
earliest schedule, without a Storm call of its own.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import time
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

from kanoa.mdp.check import (
    DEFAULT_MAX_STATES,
    DEFAULT_TIME_LIMIT,
    CheckResult,
    check_cluster,
    check_explicit,
    done_by,
)
from kanoa.mdp.explicit import ModelLimit, explicit_model
from kanoa.mdp.prism import build_mdp, robot_ids, steps_from_path
from kanoa.mdp.prism_names import PrismModel
from kanoa.model import Distances, Mission, Problem
from kanoa.schedule import (
    Allocation,
    Cluster,
    Job,
    Objectives,
    Orders,
    Plan,
    PlanStep,
    Semantics,
    Timing,
    cluster_robots,
    earliest_schedule,
    lateness,
    make_job,
    missed_window,
    objectives_of,
)

BUILDERS = ("explicit", "prism")
DEFAULT_BUILDER = BUILDERS[0]  # every signature's default: the models generated directly


EXPLICIT_RECOVERY_STATES = 10_000  # recovery models beyond: Storm builds them from PRISM text


@dataclass(frozen=True)
class Limits:
    max_states: int = DEFAULT_MAX_STATES
    check_seconds: float = DEFAULT_TIME_LIMIT  # one model check's


class ClusterModel:
    """The model of one cluster job. Its PRISM text (the record) is generated when first asked
    for and kept: a cache hands the same ClusterModel to every result of the same job."""

    def __init__(self, job: Job, reduced: bool = True) -> None:
        self.job = job
        self.reduced = reduced

    @cached_property
    def prism(self) -> PrismModel:
        return build_mdp(self.job, reduced=self.reduced)

    @property
    def text(self) -> str:
        return self.prism.text

    @property
    def state_bound(self) -> int | None:
        return self.prism.state_bound

    @cached_property
    def hash(self) -> str:
        return model_hash(self.text)


@dataclass(frozen=True)
class ClusterResult:
    cluster: Cluster
    job: Job
    model: ClusterModel
    result: CheckResult
    cached: bool = False

    @property
    def model_hash(self) -> str:
        return self.model.hash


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


# A model's key: the job's key (everything the model is made of, see `job_key`) and whether a
# plan was asked for.
Key = tuple[Hashable, bool]


class Cache:
    """Check results per model key and diagnoses per infeasible model, with the counts of the
    hit rate. Results of every status are kept: for the same model text and limits Storm would
    give the same answer again (and a model over a limit would cost its whole limit again).
    Every Storm call is one lookup that missed, so hits / lookups = 1 - calls / lookups."""

    def __init__(self) -> None:
        self.models: dict[Hashable, ClusterModel] = {}  # by job key: one text per model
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

    def model(self, job: Job, reduced: bool, key: Hashable | None = None) -> ClusterModel:
        """The one ClusterModel of the job (`key`: its job_key, if known)."""
        key = job_key(job, reduced) if key is None else key
        found = self.models.get(key)
        if found is None:
            found = self.models[key] = ClusterModel(job, reduced)
        return found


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


def job_key(job: Job, reduced: bool = True) -> Hashable:
    """Everything a job's model is made of (its text follows from it, names included): robots
    and their steps, the cluster's constraints, the limits, the semantics and encoding."""
    return (
        job.semantics,
        reduced,
        job.time_available,
        job.max_idle,
        tuple((r.robot, r.start, r.available, r.steps) for r in job.robots),
        tuple(sorted(job.partners.items())),
        tuple(sorted((i, tuple(sorted(p))) for i, p in job.predecessors.items())),
        tuple(sorted(job.windows.items())),
    )


def cache_key(job: Job, plan: bool = False, reduced: bool = True) -> Key:
    return (job_key(job, reduced), plan)


def run_check(
    job: Job,
    limits: Limits,
    plan: bool = False,
    *,
    reduced: bool = True,
    builder: str = DEFAULT_BUILDER,
    model: ClusterModel | None = None,
) -> CheckResult:
    """The one way a cluster model reaches Storm (a module-level function: pool workers get
    it by name). `model`: the job's, when its PRISM text may already be there."""
    if builder not in BUILDERS:
        raise ValueError(f"unknown builder {builder!r}; choose one of {', '.join(BUILDERS)}")
    # A recovery model's path is not the plan, which is its failure-free run: the earliest
    # schedule (combine() reads it there).
    plan = plan and not job.recovers
    if builder == "explicit" and (reduced or job.recovers):
        start = time.perf_counter()
        # Past some 10^4 states Storm's own builder explores a recovery model faster than
        # Python does (make bench): a larger one goes to it as PRISM text.
        cap = min(limits.max_states, EXPLICIT_RECOVERY_STATES) if job.recovers else None
        try:
            explicit = explicit_model(
                job, max_states=cap or limits.max_states, time_limit=limits.check_seconds
            )
        except ModelLimit as e:
            if cap is None or cap == limits.max_states or "states" not in str(e):
                return CheckResult("limit", message=str(e), build_time=time.perf_counter() - start)
        else:
            ids = list(robot_ids(job).values()) if plan else None
            return check_explicit(explicit, scheduler=ids, build_time=time.perf_counter() - start)
    prism = (model or ClusterModel(job, reduced)).prism
    return check_cluster(
        prism.text,
        state_bound=prism.state_bound,
        max_states=limits.max_states,
        time_limit=limits.check_seconds,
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
    builder: str = DEFAULT_BUILDER,
) -> Evaluation:
    """Check every cluster of the orders; with `plan`, also follow the min-idle policy."""
    how = _How(reduced, limits, cache, builder)
    results = [
        how.check(job, plan)
        for job in cluster_jobs(problem, mission, distances, allocation, orders, semantics)
    ]
    return combine(problem, tuple(results), semantics, plan=plan, how=how)


@dataclass(frozen=True)
class _How:
    """How clusters are checked: the encoding, limits, cache and builder of one evaluation."""

    reduced: bool = True
    limits: Limits = Limits()
    cache: Cache | None = None
    builder: str = DEFAULT_BUILDER

    def check(self, job: Job, plan: bool = False) -> ClusterResult:
        return check_job(
            job,
            reduced=self.reduced,
            plan=plan,
            limits=self.limits,
            cache=self.cache,
            builder=self.builder,
        )


def check_job(
    job: Job,
    *,
    reduced: bool = True,
    plan: bool = False,
    limits: Limits = Limits(),
    cache: Cache | None = None,
    builder: str = DEFAULT_BUILDER,
) -> ClusterResult:
    jk = job_key(job, reduced)
    model = cache.model(job, reduced, jk) if cache is not None else ClusterModel(job, reduced)
    key = (jk, plan)
    if cache is not None:
        found, hit = cache.lookup(key, limits)
        if found is not None:
            return ClusterResult(_cluster_of(job), job, model, found, cached=hit)
    result = run_check(job, limits, plan, reduced=reduced, builder=builder, model=model)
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
    how: _How = _How(),
) -> Evaluation:
    for c in clusters:
        if c.result.status != "ok":
            who = ", ".join(c.cluster.robots)
            reason = f"cluster {who}: {c.result.message}"
            return Evaluation(c.result.status, False, None, clusters, reason, violation=1.0)
    infeasible = [c for c in clusters if not c.result.is_feasible]
    if infeasible:
        # The first infeasible cluster names the reason; every one adds to the violation (the
        # rest only by their earliest schedule, not a full diagnosis).
        first = _diagnosed(infeasible[0].job, how)
        excess = first.excess + sum(_excess(c.job, how) for c in infeasible[1:])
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
            steps.update(_plan_steps(c))
        recomputed = objectives_of([c.job for c in clusters], steps)
        recovers = any(c.job.recovers for c in clusters)
        # With recovery the objectives are expected values (spec §8) and the steps the
        # failure-free run's: only travel is the same.
        same = recomputed.close_to(objectives) or (
            recovers and math.isclose(recomputed.travel, objectives.travel, abs_tol=1e-6)
        )
        if not same:
            raise AssertionError(f"plan objectives {recomputed} differ from Storm's {objectives}")
        robots = tuple((r.name, steps[r.name]) for r in problem.robots if r.name in steps)
        the_plan = Plan(problem.name, semantics.name, objectives, robots, recovery=recovers)
    return Evaluation("ok", True, objectives, clusters, None, the_plan)


def end_time_distribution(evaluation: Evaluation) -> list[tuple[int, float]]:
    """(t, probability that every robot is done by t) for t from 0 to the time available, of
    a feasible evaluation: clusters run independently, so the mission's is the product of
    theirs, each read off its model (kanoa.mdp.check.done_by)."""
    assert evaluation.feasible
    horizon = max(c.job.time_available for c in evaluation.clusters)
    times = list(range(horizon + 1))
    total = [1.0] * len(times)
    for c in evaluation.clusters:
        clocks = [f"{rid}_t" for rid in robot_ids(c.job).values()]
        for k, p in enumerate(done_by(c.model.text, clocks, times)):
            total[k] *= p
    return list(zip(times, total, strict=True))


def _plan_steps(c: ClusterResult) -> dict[str, tuple[PlanStep, ...]]:
    """Each robot's steps: the path of the min-idle policy; for a model with recovery, the
    failure-free run, which is the earliest schedule (the model's failure-free path)."""
    if not c.job.recovers:
        return steps_from_path(c.job, c.result.path)
    schedule = earliest_schedule(c.job)
    assert schedule is not None  # the cluster is feasible
    out = {}
    for r in c.job.robots:
        depart, steps = r.available, []
        for s, t in zip(r.steps, schedule[r.robot], strict=True):
            steps.append(PlanStep(s.instance, s.type, s.location, depart, t.arrive, t.start, t.end))
            depart = t.end
        out[r.robot] = tuple(steps)
    return out


def diagnose(
    job: Job,
    *,
    reduced: bool = True,
    limits: Limits = Limits(),
    cache: Cache | None = None,
    builder: str = DEFAULT_BUILDER,
) -> str:
    """Which constraint makes a cluster infeasible."""
    return diagnosis(job, reduced=reduced, limits=limits, cache=cache, builder=builder).reason


def diagnosis(
    job: Job,
    *,
    reduced: bool = True,
    limits: Limits = Limits(),
    cache: Cache | None = None,
    builder: str = DEFAULT_BUILDER,
) -> Diagnosis:
    """Which constraint makes a cluster infeasible and by how much; with a cache, each
    infeasible job is diagnosed once."""
    return _diagnosed(job, _How(reduced, limits, cache, builder))


def _diagnosed(job: Job, how: _How) -> Diagnosis:
    if how.cache is None:
        return _diagnosis(job, how)
    key = ((job_key(job, how.reduced), False), how.limits)
    found = how.cache.diagnoses.get(key)
    if found is None:
        found = how.cache.diagnoses[key] = _diagnosis(job, how)
    return found


def _loose_time(job: Job) -> int:
    """A time available that no schedule following the orders needs more of."""
    horizon = sum(s.travel + s.duration for r in job.robots for s in r.steps) + 1
    return max(horizon, job.time_available)


@dataclass(frozen=True)
class _Earliest:
    """The least-idle schedule with the time limits lifted, as far as a diagnosis needs it."""

    latest: int  # its last end
    idle: int  # the largest idle of a robot
    late: float  # how far it ends past its deadlines, relative to them (semantics.lateness)
    missed: tuple[str, int] | None  # the instance furthest past its window, and its end


def _earliest(job: Job, how: _How) -> _Earliest | None:
    """The least-idle schedule with the time limits lifted, or None when there is none. Under
    `kanoa` that is the earliest schedule (spec §4), computed directly; under `kanoa-2022`,
    whose schedules depend on the firing order, the model is checked with the limits lifted."""
    steps: Iterable[Sequence[Timing] | Sequence[PlanStep]]
    if not job.semantics.predecessor_clock:
        schedule = earliest_schedule(job)
        if schedule is None:
            return None
        steps = list(schedule.values())
        late, missed = lateness(job, schedule), missed_window(job, schedule)
    else:  # no windows under kanoa-2022 (semantics.make_job)
        loose = dataclasses.replace(job, time_available=_loose_time(job), max_idle=None)
        c = how.check(loose, plan=True)
        if not c.result.is_feasible:
            return None
        steps = list(steps_from_path(c.job, c.result.path).values())
        late, missed = None, None
    latest = max((s[-1].end for s in steps if s), default=0)
    idle = max(sum(s.start - s.arrive for s in robot) for robot in steps)
    if late is None:
        late = max(latest - job.time_available, 0) / max(job.time_available, 1)
    return _Earliest(latest, idle, late, missed)


def _excess(job: Job, how: _How) -> float:
    """How far the earliest schedule exceeds the time limits and max idle, relative to
    them (1 when no schedule exists)."""
    found = _earliest(job, how)
    return 1.0 if found is None else _relative_excess(job, found)


def _relative_excess(job: Job, found: _Earliest) -> float:
    idle = found.idle
    over = 0.0 if job.max_idle is None else max(idle - job.max_idle, 0) / max(job.max_idle, 1)
    # An infeasible cluster is never 0 away (a quirk of kanoa-2022 could make it look so).
    return max(found.late + over, 1e-6)


def _diagnosis(job: Job, how: _How) -> Diagnosis:
    who = ", ".join(r.robot for r in job.robots)
    found = _earliest(job, how)
    if found is None:
        return Diagnosis(f"cluster {who}: no schedule follows these orders", 1.0)
    latest, idle = found.latest, found.idle
    excess = _relative_excess(job, found)
    if latest > job.time_available or found.missed is None:
        too_short = (
            f"time available {job.time_available} is too short "
            f"(the earliest schedule ends at {latest})"
        )
    else:
        inst, end = found.missed
        opens, closes = job.windows[inst]
        too_short = (
            f"window [{opens}, {closes}] of {inst} is missed (the earliest schedule ends it "
            f"at {end})"
        )
    too_idle = f"max idle {job.max_idle} is too small (the earliest schedule idles {idle})"
    if not job.semantics.predecessor_clock:
        # The earliest schedule is the only one the compact model has: it is feasible without
        # the max idle exactly when it ends in time, and with more time exactly when it idles
        # within the max idle.
        def in_time() -> bool:
            return found.late == 0

        def idle_ok() -> bool:
            return job.max_idle is None or idle <= job.max_idle
    else:

        def in_time() -> bool:
            return how.check(dataclasses.replace(job, max_idle=None)).result.is_feasible

        def idle_ok() -> bool:
            loose = dataclasses.replace(job, time_available=_loose_time(job))
            return how.check(loose).result.is_feasible

    if job.max_idle is not None and in_time():
        return Diagnosis(f"cluster {who}: {too_idle}", excess)
    if idle_ok():
        return Diagnosis(f"cluster {who}: {too_short}", excess)
    return Diagnosis(f"cluster {who}: {too_short}; {too_idle}", excess)
