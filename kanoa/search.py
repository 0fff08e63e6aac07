"""Pareto search over allocations and robot orders with NSGA-II (pymoo).

The problem (what a candidate is and what it scores), the encodings and the operators are kept
apart, as pymoo does:

- ``PlanSearch`` is the pymoo problem: decode genes to (allocation, orders), evaluate every
  cluster with Storm (through a cache keyed by the cluster model), return the three objectives,
  and one constraint: <= 0 when the plan is feasible and obeys the global allocation rules,
  else graded (how far from feasible) so that NSGA-II can rank infeasible candidates.
- ``direct`` encoding (default): per instance one gene choosing its robot set among the valid
  ones, and one priority key; orders are decoded by placing, at every point, the placeable
  instance of least key, so every gene vector decodes to a valid allocation per instance and
  valid orders. Crossover and mutation work per instance; repair clips genes into range and
  moves instances between robots until the global rules (task limits, all robot deployed)
  hold.
- ``pool`` encoding (the paper's): N allocations drawn, P orders each, one integer gene
  indexing the pairs.

Every evaluation is kept in an archive; the result is the exact non-dominated subset of the
feasible candidates evaluated.
"""

from __future__ import annotations

import math
import random
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.crossover import Crossover
from pymoo.core.duplicate import DuplicateElimination
from pymoo.core.mutation import Mutation
from pymoo.core.population import Population
from pymoo.core.problem import Problem as PymooProblem
from pymoo.core.repair import Repair
from pymoo.core.sampling import Sampling
from pymoo.indicators.hv import HV
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.repair.rounding import RoundingRepair
from pymoo.operators.sampling.rnd import IntegerRandomSampling

from kanoa.allocate import Allocation, Rules, allocation_rules, allocations, is_valid_allocation
from kanoa.candidacy import reachable_rules
from kanoa.check import CheckResult
from kanoa.combine import Point, combine
from kanoa.combine import non_dominated as non_dominated_points
from kanoa.evaluate import (
    Cache,
    Evaluation,
    Key,
    Limits,
    cache_key,
    cluster_jobs,
    evaluate,
    run_check,
)
from kanoa.improve import order_priorities
from kanoa.instances import Mission
from kanoa.orders import OrderRules, Orders, order_rules, orders_by_priority, random_orders
from kanoa.pareto_local import FrontImprover, pareto_local_search, rounded
from kanoa.parts import independent_parts
from kanoa.plan import Objectives
from kanoa.problem import Problem
from kanoa.reassign import PlanImprover
from kanoa.semantics import Job, Semantics
from kanoa.world import Distances

STRATEGIES = ("direct", "pool")
_TOP = 1.0 - 1e-9  # genes live in [0, 1)
POLISH_BUDGET = 400  # neighbours a polish (Pareto local search) scores, per instance
MARGIN = 0.1  # of each objective's range, added to the nadir for the hypervolume reference


@dataclass(frozen=True)
class Settings:
    strategy: str = "direct"
    population: int = 32
    generations: int = 100
    seed: int = 1
    time_limit: float | None = None  # seconds of search, then stop with the best found
    allocations: int = 30  # pool: allocations drawn
    orders: int = 10  # pool: orders per allocation
    limits: Limits = field(default_factory=Limits)
    # Processes checking cluster models in parallel (1: in this process). With explicit models
    # (under a millisecond each) most of a search is Python outside the checks: eight hospital
    # copies took 11.4 s with 2 processes against 7.5-8.1 s with 1, so 1 is the default.
    jobs: int = 1
    stall: int = 8  # stop after this many generations without progress (see _Progress)
    # direct: local search after each generation (kanoa/improve.py, kanoa/reassign.py)
    local_search: bool = True
    # direct: most polishes of the front (polish_front) when the search would stop; after
    # one that moved the front the generations go on (besides the early polish, see _run)
    polishes: int = 1
    builder: str = "explicit"  # how cluster models reach Storm (kanoa.evaluate.BUILDERS)
    # direct: the greedy constructions in the first population (off: all of it random, to
    # see what the search does on its own)
    greedy_seeds: bool = True


@dataclass(frozen=True)
class Candidate:
    """One evaluated candidate."""

    index: int
    generation: int
    genes: tuple[float, ...]
    allocation: Allocation
    orders: Orders
    feasible: bool
    objectives: Objectives | None
    reason: str | None
    cached_clusters: int
    clusters: int
    seconds: float
    evaluation: Evaluation | None = field(default=None, repr=False, compare=False)

    @property
    def vector(self) -> tuple[float, float, float] | None:
        o = self.objectives
        return None if o is None else (o.failure_probability, o.idle, o.travel)


@dataclass(frozen=True)
class GenerationStats:
    generation: int
    evaluations: int
    feasible: int
    front_size: int
    hypervolume: float
    best: tuple[float, float, float] | None  # least failure, then idle, then travel
    cache_hits: int
    cache_lookups: int
    seconds: float
    front: tuple[tuple[float, float, float], ...] = ()  # the front's objective vectors


@dataclass(frozen=True)
class SearchResult:
    front: tuple[Candidate, ...]  # one candidate per distinct objective vector
    archive: tuple[Candidate, ...]
    generations: tuple[GenerationStats, ...]
    hypervolume: float
    reference_point: tuple[float, float, float]
    cache_hits: int
    cache_lookups: int
    seconds: float
    interrupted: bool
    # the independent parts with instances, as (robots, instances), when there are several
    parts: tuple[tuple[int, int], ...] = ()
    recombined: int = 0  # candidates made by putting parts of others together

    @property
    def cache_hit_rate(self) -> float:
        return self.cache_hits / self.cache_lookups if self.cache_lookups else 0.0


def sized_settings(problem: Problem, mission: Mission) -> tuple[int, int]:
    """The default population and most generations for a problem: from the size of its
    largest independent part (kanoa/parts.py; parts are searched side by side, and combined),
    32 and 100 up to 32 instances, then growing with the part: 48 at 64 instances, 80 at 128,
    at most 96; generations one per instance from 100 on. The stall rule (_Progress) usually
    ends a search well before."""
    rules = allocation_rules(problem, mission)
    n = max((len(p.instances) for p in independent_parts(problem, mission, rules)), default=0)
    population = 32 if n <= 32 else min(96, 32 + 4 * ((n - 32) // 8))
    return population, max(100, n)


def reference_point(points: Sequence[tuple[float, float, float]]) -> tuple[float, float, float]:
    """The hypervolume reference point of a search: the nadir of the feasible points it
    evaluated plus a tenth of each objective's range (of 1 where every point has the same
    value). It follows what the search saw, not the size of the world."""
    if not points:
        return (1.0, 1.0, 1.0)
    low = np.min(points, axis=0)
    high = np.max(points, axis=0)
    span = np.where(high > low, high - low, 1.0)
    return tuple(float(x) for x in high + MARGIN * span)  # type: ignore[return-value]


def evaluated_reference(candidates: Sequence[Candidate]) -> tuple[float, float, float]:
    return reference_point([c.vector for c in candidates if c.feasible and c.vector is not None])


def non_dominated(points: Sequence[tuple[float, ...]]) -> list[int]:
    """Indices of the points no other point dominates (all objectives minimised), in order.
    In lexicographic order a point's dominators come before it, and whatever dominates it
    is dominated by, or is, a point kept: so each point is compared with the kept ones only
    (the archive of a search holds thousands of candidates; its front, a few dozen)."""
    kept: list[tuple[float, ...]] = []
    keep = []
    for i in sorted(range(len(points)), key=lambda k: points[k]):
        p = points[i]
        if not any(q != p and all(a <= b for a, b in zip(q, p, strict=True)) for q in kept):
            kept.append(p)
            keep.append(i)
    return sorted(keep)


def pareto_front(candidates: Sequence[Candidate]) -> tuple[Candidate, ...]:
    """The non-dominated feasible candidates, one per distinct objective vector, by failure."""
    best: dict[tuple[float, float, float], Candidate] = {}
    for c in candidates:
        if c.feasible and c.vector is not None:
            best.setdefault(rounded(c.vector), c)
    keys = list(best)
    front = [best[keys[i]] for i in non_dominated(keys)]
    return tuple(sorted(front, key=lambda c: rounded(c.vector)))  # type: ignore[arg-type]


def hypervolume(front: Sequence[Candidate], ref: tuple[float, float, float]) -> float:
    """The hypervolume of the front in the box from its ideal point (the least value of each
    objective, which the front attains) to `ref`, scaled so that the box is 1: in [0, 1]."""
    vectors = [c.vector for c in front if c.vector is not None]
    if not vectors:
        return 0.0
    points = np.array(vectors, dtype=float)
    ideal = points.min(axis=0)
    span = np.array(ref) - ideal
    if np.any(span <= 0):
        return 0.0
    scaled = (points - ideal) / span
    scaled = scaled[np.all(scaled < 1.0, axis=1)]
    return float(HV(ref_point=np.ones(3))(scaled)) if len(scaled) else 0.0


# ---- encodings


class DirectEncoding:
    """Genes: per instance an option gene (which robot set) and a priority key (order)."""

    def __init__(self, mission: Mission, rules: Rules) -> None:
        self.mission = mission
        self.rules = rules
        self.ids = rules.instances
        self.options = rules.options
        self.n = len(self.ids)
        self.n_var = 2 * self.n
        self._memo: dict[bytes, tuple[Allocation, Orders]] = {}
        self._rules: dict[Allocation, OrderRules] = {}  # compiled once per allocation
        tasks = {
            t: n for n, t in enumerate(dict.fromkeys(i.mission_task for i in mission.instances))
        }
        self.groups = tuple(tasks[mission.instance[i].mission_task] for i in self.ids)

    def choice(self, x: np.ndarray) -> list[int]:
        """The option index each option gene selects."""
        return [min(int(x[k] * len(opts)), len(opts) - 1) for k, opts in enumerate(self.options)]

    def decode(self, x: np.ndarray) -> tuple[Allocation, Orders]:
        key = np.asarray(x, dtype=float).tobytes()
        found = self._memo.get(key)
        if found is None:
            choice = [opts[j] for opts, j in zip(self.options, self.choice(x), strict=True)]
            allocation = Allocation(tuple(zip(self.ids, choice, strict=True)))
            priority = {i: float(x[self.n + k]) for k, i in enumerate(self.ids)}
            rules = self._rules.get(allocation)
            if rules is None:
                rules = self._rules[allocation] = order_rules(self.mission, allocation)
            found = (allocation, orders_by_priority(self.mission, allocation, priority, rules))
            self._memo[key] = found
        return found

    def encode(
        self, allocation: Allocation, order_rank: dict[str, float] | None = None
    ) -> np.ndarray:
        x = np.empty(self.n_var)
        for k, (i, opts) in enumerate(zip(self.ids, self.options, strict=True)):
            x[k] = (opts.index(allocation.of[i]) + 0.5) / len(opts)
            x[self.n + k] = (order_rank or {}).get(i, (k + 0.5) / self.n)
        return x


class PoolEncoding:
    """One integer gene indexing N allocations x P orders (the paper's scheme)."""

    def __init__(self, pairs: list[tuple[Allocation, Orders]]) -> None:
        self.pairs = pairs
        self.n_var = 1

    def decode(self, x: np.ndarray) -> tuple[Allocation, Orders]:
        return self.pairs[min(max(round(float(x[0])), 0), len(self.pairs) - 1)]


# ---- the pymoo problem


class PlanSearch(PymooProblem):
    def __init__(
        self,
        problem: Problem,
        mission: Mission,
        distances: Distances,
        semantics: Semantics,
        encoding: DirectEncoding | PoolEncoding,
        rules: Rules,
        limits: Limits,
        on_candidate: Callable[[Candidate], None] | None = None,
        builder: str = "explicit",
    ) -> None:
        self.kanoa = problem
        self.mission = mission
        self.distances = distances
        self.semantics = semantics
        self.encoding = encoding
        self.rules = rules
        self.limits = limits
        self.builder = builder
        self.on_candidate = on_candidate
        self.cache = Cache()
        # Normalises the allocation part of the constraint violation: at most every robot slot
        # is over a limit and every robot undeployed.
        self.slots = sum(rules.needed) + len(rules.robots)
        self.archive: list[Candidate] = []
        self.generation = 0
        self.seen: dict[tuple[Allocation, Orders], Candidate] = {}
        self.pool: Any = None  # a joblib.Parallel, set by search() when jobs > 1
        pool = isinstance(encoding, PoolEncoding)
        super().__init__(
            n_var=encoding.n_var,
            n_obj=3,
            n_ieq_constr=1,
            xl=0.0,
            xu=(len(encoding.pairs) - 1) if pool else _TOP,  # type: ignore[union-attr]
            vtype=int if pool else float,
        )

    @property
    def cache_hits(self) -> int:
        return self.cache.hits

    @property
    def cache_lookups(self) -> int:
        return self.cache.lookups

    def prefill(self, X: np.ndarray) -> None:
        """Check, in one batch (in parallel when a pool is set), every cluster model of the
        new candidates that the cache does not hold yet. The evaluation that follows looks
        each one up, and that lookup counts the Storm call as its miss. Without a pool the
        evaluations check the same models in the same order themselves: nothing to gain from
        decoding and building every model twice."""
        if self.pool is None:
            return
        pending: dict[Key, Any] = {}
        for x in X:
            allocation, orders = self.encoding.decode(x)
            if (allocation, orders) in self.seen:
                continue
            if not is_valid_allocation(self.kanoa, allocation, self.rules):
                continue
            for job in cluster_jobs(
                self.kanoa, self.mission, self.distances, allocation, orders, self.semantics
            ):
                key = cache_key(job)
                if key not in pending and not self.cache.holds(key, self.limits):
                    pending[key] = job
        if not pending:
            return
        keys = list(pending)
        results = self.check_many([pending[k] for k in keys])
        for key, result in zip(keys, results, strict=True):
            self.cache.store(key, result, self.limits, ahead=True)

    def check_many(self, jobs: list[Job]) -> list[CheckResult]:
        limits, builder = self.limits, self.builder
        if self.pool is None or len(jobs) < 4:
            return [run_check(j, limits, builder=builder) for j in jobs]
        from joblib import delayed

        return list(self.pool(delayed(run_check)(j, limits, builder=builder) for j in jobs))

    def _evaluate(self, X: np.ndarray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        self.prefill(X)
        F = np.empty((len(X), 3))
        G = np.empty((len(X), 1))
        for row, x in enumerate(X):
            c = self.candidate(x)
            if c.feasible and c.vector is not None:
                F[row] = c.vector
                G[row] = -1.0
            else:
                # Infeasible: objectives that rank last, and a violation graded by how far
                # from feasible the candidate is, so that NSGA-II prefers the nearer ones.
                F[row] = (1.0, 1e9, 1e9)
                G[row] = self.violation(c)
        out["F"] = F
        out["G"] = G

    def violation(self, c: Candidate) -> float:
        """In (0, 1] for a valid allocation whose plan is infeasible (the evaluation's
        grade); in (1, 2] for a broken allocation: 1 + the instances over task limits and the
        undeployed robots, relative to the most there can be."""
        if c.evaluation is not None:
            return max(c.evaluation.violation, 1e-9)
        return 1.0 + max(allocation_excess(c.allocation, self.rules), 1) / self.slots

    def candidate(self, x: np.ndarray) -> Candidate:
        allocation, orders = self.encoding.decode(x)
        key = (allocation, orders)
        if key in self.seen:  # the same plan again: its values are known
            return self.seen[key]
        start = time.perf_counter()
        verdict = is_valid_allocation(self.kanoa, allocation, self.rules)
        if not verdict:
            c = self._record(x, allocation, orders, None, verdict.reason, 0, 0, start)
        else:
            ev = evaluate(
                self.kanoa,
                self.mission,
                self.distances,
                allocation,
                orders,
                self.semantics,
                limits=self.limits,
                cache=self.cache,
                builder=self.builder,
            )
            hits = sum(cl.cached for cl in ev.clusters)
            c = self._record(x, allocation, orders, ev, ev.reason, hits, len(ev.clusters), start)
        self.seen[key] = c
        return c

    def _record(
        self,
        x: np.ndarray,
        allocation: Allocation,
        orders: Orders,
        ev: Evaluation | None,
        reason: str | None,
        hits: int,
        clusters: int,
        start: float,
    ) -> Candidate:
        feasible = ev is not None and ev.feasible  # the evaluation applies every rule
        c = Candidate(
            len(self.archive),
            self.generation,
            tuple(float(v) for v in x),
            allocation,
            orders,
            feasible,
            ev.objectives if ev is not None and feasible else None,
            reason,
            hits,
            clusters,
            time.perf_counter() - start,
            ev,
        )
        self.archive.append(c)
        if self.on_candidate:
            self.on_candidate(c)
        return c


def allocation_excess(allocation: Allocation, rules: Rules) -> int:
    """How far an allocation is from the global rules: instances over task limits plus
    robots left undeployed under `all robot deployed`."""
    counts = {r: len(t) for r, t in allocation.tasks.items()}
    over = sum(max(counts.get(r, 0) - lim, 0) for r, lim in rules.limits.items())
    idle = sum(r not in counts for r in rules.robots) if rules.all_deployed else 0
    return over + idle


# ---- operators of the direct encoding


class _Seeded(Sampling):
    """Random genes, with the greedy constructions in the first rows."""

    def __init__(self, seeds: list[np.ndarray]) -> None:
        super().__init__()
        self.seeds = seeds

    def _do(
        self, problem: Any, n_samples: int, *args: Any, random_state: Any = None, **kwargs: Any
    ) -> np.ndarray:
        X = random_state.random((n_samples, problem.n_var)) * _TOP
        for k, s in enumerate(self.seeds[:n_samples]):
            X[k] = s
        return X


class InstanceCrossover(Crossover):
    """Uniform crossover per instance: a child takes both genes of an instance (robots and
    priority) from the same parent, so good sub-assignments travel together."""

    def __init__(self, n: int) -> None:
        super().__init__(n_parents=2, n_offsprings=2)
        self.n = n

    def _do(
        self, problem: Any, X: np.ndarray, *args: Any, random_state: Any = None, **kwargs: Any
    ) -> np.ndarray:
        _, n_matings, _ = X.shape
        out = X.copy()
        for m in range(n_matings):
            swap = random_state.random(self.n) < 0.5
            idx = np.concatenate([swap, swap])
            out[0, m, idx], out[1, m, idx] = X[1, m, idx], X[0, m, idx]
        return out


class InstanceMutation(Mutation):
    """One change per child, chosen at random: new robots for one instance; two instances of
    one robot swap priorities (a change of its order); priorities drift; or one mission task
    moves as a whole to one robot (single moves rarely pay off alone: a robot's route changes
    only when a whole room changes hands)."""

    def __init__(self, encoding: DirectEncoding) -> None:
        super().__init__()
        self.n = encoding.n
        self.encoding = encoding
        self.index = {i: k for k, i in enumerate(encoding.ids)}
        # mission task -> [(gene index, {robot: option index with that robot alone})]
        groups: dict[str, list[tuple[int, dict[str, int]]]] = {}
        for k, (i, opts) in enumerate(zip(encoding.ids, encoding.options, strict=True)):
            solo = {o[0]: j for j, o in enumerate(opts) if len(o) == 1}
            if solo:
                groups.setdefault(encoding.mission.instance[i].mission_task, []).append((k, solo))
        self.groups = [g for g in groups.values() if len(g) > 1]
        self.sizes = [len(o) for o in encoding.options]

    def _pair(self, row: np.ndarray, random_state: Any) -> tuple[int, int]:
        """Two instances of one robot (swapping their priorities changes its order)."""
        allocation, _ = self.encoding.decode(np.clip(row, 0.0, _TOP))
        lists = [t for t in allocation.tasks.values() if len(t) > 1]
        if not lists:
            a, b = random_state.integers(0, self.n, 2)
            return int(a), int(b)
        mine = lists[random_state.integers(0, len(lists))]
        a, b = random_state.choice(len(mine), 2, replace=False)
        return self.index[mine[a]], self.index[mine[b]]

    def _move_group(self, row: np.ndarray, random_state: Any) -> None:
        group = self.groups[random_state.integers(0, len(self.groups))]
        robots = sorted(set.intersection(*(set(solo) for _, solo in group)) or set(group[0][1]))
        robot = robots[random_state.integers(0, len(robots))]
        for k, solo in group:
            if robot in solo:
                row[k] = (solo[robot] + 0.5) / self.sizes[k]

    def _do(
        self, problem: Any, X: np.ndarray, *args: Any, random_state: Any = None, **kwargs: Any
    ) -> np.ndarray:
        X = X.copy()
        n = self.n
        for row in X:
            # One kind of change per child: small steps, so a good parent's neighbours are
            # tried one at a time.
            kind = random_state.integers(0, 4 if self.groups else 3)
            if kind == 0:  # new robots for one instance
                k = random_state.integers(0, n)
                row[k] = random_state.random() * _TOP
            elif kind == 1:  # two instances of one robot change places in its order
                a, b = self._pair(row, random_state)
                row[n + a], row[n + b] = row[n + b], row[n + a]
            elif kind == 2:  # priorities drift: small changes of order
                drift = random_state.random(n) < 2.0 / n
                row[n:][drift] += random_state.normal(0, 0.1, int(drift.sum()))
            else:  # one mission task moves as a whole to one robot
                self._move_group(row, random_state)
        return X


class AllocationRepair(Repair):
    """Clips genes into range; then, where the global allocation rules break, changes option
    genes (only to other options of the same instance, so capability, work areas, `allocate`
    lines and robots needed still hold) until they hold or no single move helps."""

    def __init__(self, encoding: DirectEncoding) -> None:
        super().__init__()
        self.encoding = encoding

    def _do(self, problem: Any, X: np.ndarray, **kwargs: Any) -> np.ndarray:
        X = np.clip(X, 0.0, _TOP)
        enc = self.encoding
        if not enc.rules.global_rules:
            return X
        for row in X:
            before = enc.choice(row)
            after = repair_choice(enc.rules, before, enc.groups)
            for k, (a, b) in enumerate(zip(before, after, strict=True)):
                if a != b:
                    row[k] = (b + 0.5) / len(enc.options[k])
        return X


def repair_choice(rules: Rules, choice: Sequence[int], groups: Sequence[int]) -> list[int]:
    """Option indices per instance that meet the task limits and `all robot deployed`, found
    by moves from `choice` that each replace one robot of one instance by another: an
    instance goes from a robot over its limit to one under it (an undeployed robot first), or
    an undeployed robot takes an instance from a robot that keeps another. Single moves come
    first, preferring robots that already do part of the same mission task (`groups`: its
    index per instance), so rooms stay together; when none helps, a chain of moves through
    robots whose counts stay the same (a shortest augmenting path). Stops when no chain helps
    either (the allocation then stays broken, and its graded violation ranks it)."""
    choice = list(choice)
    options = rules.options
    index = [{frozenset(o): j for j, o in enumerate(opts)} for opts in options]
    order = {r: n for n, r in enumerate(rules.robots)}
    held = [frozenset(options[k][j]) for k, j in enumerate(choice)]
    count = dict.fromkeys(rules.robots, 0)
    in_group: dict[tuple[int, str], int] = {}  # (mission task, robot) -> its instances there
    for k, rs in enumerate(held):
        for r in rs:
            count[r] += 1
            in_group[groups[k], r] = in_group.get((groups[k], r), 0) + 1

    def room(r: str) -> float:
        return rules.limits.get(r, math.inf) - count[r]

    def siblings(k: int, r: str) -> int:
        """Other instances of k's mission task that r does."""
        return in_group.get((groups[k], r), 0) - (r in held[k])

    def move(k: int, out: str, into: str) -> int | None:
        if out in rules.required[k] or into in held[k]:
            return None
        return index[k].get(held[k] - {out} | {into})

    for _ in range(sum(rules.needed) + len(rules.robots)):  # each move lowers the excess
        over = {r for r in rules.robots if room(r) < 0}
        idle = {r for r in rules.robots if count[r] == 0} if rules.all_deployed else set()
        if not over and not idle:
            break
        best: tuple[tuple[Any, ...], int, str, str, int] | None = None
        for k, rs in enumerate(held):
            for out in rs:
                # Off a robot over its limit, or off a robot that keeps another instance onto
                # an undeployed one.
                if out not in over and not (idle and count[out] > 1):
                    continue
                for into in rules.robots:
                    if room(into) < 1 or (out not in over and into not in idle):
                        continue
                    j = move(k, out, into)
                    if j is None:
                        continue
                    score = (
                        out not in over,
                        into not in idle,
                        -siblings(k, into),
                        siblings(k, out),
                        -room(into),
                        k,
                        order[out],
                        order[into],
                    )
                    if best is None or score < best[0]:
                        best = (score, k, out, into, j)
        if best is not None:
            steps = [best[1:4]]
        else:
            sources = over or {r for r in rules.robots if count[r] > 1}
            sinks = {r for r in rules.robots if room(r) >= 1} if over else idle
            found = _chain(rules, held, sources, sinks - sources, move)
            if found is None:
                break
            steps = found
        for k, out, into in steps:
            j = move(k, out, into)
            if j is None:  # a chain that reuses an instance: this step no longer holds
                return choice
            held[k] = held[k] - {out} | {into}
            count[out] -= 1
            count[into] += 1
            in_group[groups[k], out] -= 1
            in_group[groups[k], into] = in_group.get((groups[k], into), 0) + 1
            choice[k] = j
    return choice


def _chain(
    rules: Rules,
    held: list[frozenset[str]],
    sources: set[str],
    sinks: set[str],
    move: Callable[[int, str, str], int | None],
) -> list[tuple[int, str, str]] | None:
    """The fewest moves (instance, from, to) that take one instance off a source robot and
    give one to a sink robot, every robot between giving one and taking one (breadth first
    over robots)."""
    came: dict[str, tuple[str, int] | None] = dict.fromkeys(sorted(sources), None)
    queue = deque(came)
    while queue:
        a = queue.popleft()
        for k, robots in enumerate(held):
            if a not in robots:
                continue
            for b in rules.robots:
                if b in came or move(k, a, b) is None:
                    continue
                came[b] = (a, k)
                if b in sinks:
                    path = []
                    while (step := came[b]) is not None:
                        path.append((step[1], step[0], b))
                        b = step[0]
                    return path[::-1]
                queue.append(b)
    return None


class _SamePlan(DuplicateElimination):
    """Two gene vectors are duplicates when they decode to the same plan. The same choice as
    pymoo's element-wise elimination (of equal ones in a population the last stays; one
    equal to any of `other` goes), by the plans' hashes rather than by comparing every pair:
    at 128 instances and 80 candidates the pairs took an eighth of the search."""

    def __init__(self, encoding: DirectEncoding) -> None:
        super().__init__()
        self.encoding = encoding

    def _do(self, pop: Any, other: Any, is_duplicate: np.ndarray) -> np.ndarray:
        plans = [self.encoding.decode(ind.X) for ind in pop]
        if other is None:
            last = {plan: k for k, plan in enumerate(plans)}
            for k, plan in enumerate(plans):
                is_duplicate[k] = last[plan] > k
        else:
            known = {self.encoding.decode(ind.X) for ind in other}
            for k, plan in enumerate(plans):
                is_duplicate[k] = plan in known
        return is_duplicate


def greedy_seeds(
    problem: Problem, mission: Mission, distances: Distances, encoding: DirectEncoding
) -> list[np.ndarray]:
    """Constructions a person would try first, each in mission order: the nearest capable
    robots (each instance to the robots whose routes it extends least, so a robot keeps to
    its neighbourhood), the most reliable robots (nearest among equals), and each mission task
    whole to the robot that would finish it first."""
    seeds = []
    for rank in ("nearest", "reliable"):
        here = {r.name: r.start for r in problem.robots}
        choice = []
        for i, opts in zip(encoding.ids, encoding.options, strict=True):
            inst = mission.instance[i]

            def score(
                option: tuple[str, ...], inst: Any = inst, here: Any = here, rank: str = rank
            ) -> tuple[float, float]:
                near = sum(distances(here[r], inst.location) for r in option)
                fail = -math.prod(problem.robot[r].skills[inst.type].success for r in option)
                return (near, fail) if rank == "nearest" else (fail, near)

            best = min(opts, key=score)
            for r in best:
                here[r] = inst.location
            choice.append(best)
        allocation = Allocation(tuple(zip(encoding.ids, choice, strict=True)))
        seeds.append(encoding.encode(allocation))
        seeds.append(
            encoding.encode(allocation, route_priorities(problem, mission, distances, allocation))
        )
    balanced = _whole_tasks_balanced(problem, mission, distances, encoding)
    if balanced is not None:
        seeds.append(encoding.encode(balanced))
        seeds.append(
            encoding.encode(balanced, route_priorities(problem, mission, distances, balanced))
        )
    return seeds


def _whole_tasks_balanced(
    problem: Problem, mission: Mission, distances: Distances, encoding: DirectEncoding
) -> Allocation | None:
    """Each mission task whole to one robot, the one that would finish it first (list
    scheduling by mission task): what a person does with long chains of work that must not
    be split between robots. Joint instances go to their nearest robots. None when no robot
    may take some mission task whole."""
    busy = {r.name: 0.0 for r in problem.robots}  # a rough clock: travel and task times
    here = {r.name: r.start for r in problem.robots}
    options = dict(zip(encoding.ids, encoding.options, strict=True))
    choice: dict[str, tuple[str, ...]] = {}
    by_task: dict[str, list[str]] = {}
    for inst in mission.instances:
        by_task.setdefault(inst.mission_task, []).append(inst.id)
    for ids in by_task.values():
        solo = [i for i in ids if not mission.instance[i].joint]
        for i in ids:
            if mission.instance[i].joint:
                choice[i] = min(
                    options[i],
                    key=lambda o, i=i: sum(
                        distances(here[r], mission.instance[i].location) for r in o
                    ),
                )
        if not solo:
            continue
        able = [r for r in busy if all((r,) in options[i] for i in solo)]
        if not able:
            return None

        def finish(r: str, solo: list[str] = solo) -> float:
            robot, at, t = problem.robot[r], here[r], busy[r]
            for i in solo:
                inst = mission.instance[i]
                t += distances(at, inst.location) / robot.velocity + robot.skills[inst.type].time
                at = inst.location
            return t

        best = min(able, key=finish)
        busy[best] = finish(best)
        here[best] = mission.instance[solo[-1]].location
        for i in solo:
            choice[i] = (best,)
    return Allocation(tuple((i, choice[i]) for i in encoding.ids))


def route_priorities(
    problem: Problem, mission: Mission, distances: Distances, allocation: Allocation
) -> dict[str, float]:
    """Priorities that make each robot visit its mission tasks nearest first (from where it
    stands), keeping each mission task's instances together in mission order."""
    rank: dict[str, float] = {}
    n = len(mission.instances)
    for robot, mine in allocation.tasks.items():
        groups: dict[str, list[str]] = {}
        for i in mine:
            groups.setdefault(mission.instance[i].mission_task, []).append(i)
        here = problem.robot[robot].start
        step = 0
        while groups:
            task = min(
                groups, key=lambda t: distances(here, mission.instance[groups[t][0]].location)
            )
            for i in groups.pop(task):
                rank[i] = min(rank.get(i, n), step)
                step += 1
                here = mission.instance[i].location
    order = sorted(rank, key=lambda i: (rank[i], mission.instances.index(mission.instance[i])))
    return {i: (k + 0.5) / n for k, i in enumerate(order)}


def search(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    settings: Settings = Settings(),
    *,
    on_generation: Callable[[GenerationStats], None] | None = None,
    on_candidate: Callable[[Candidate], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> SearchResult:
    """Run NSGA-II; Ctrl-C (KeyboardInterrupt) or `should_stop` ends it with the best front
    found so far."""
    if settings.strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {settings.strategy!r}; choose one of {STRATEGIES}")
    start = time.perf_counter()
    rules = allocation_rules(problem, mission)
    if settings.strategy == "pool":
        pairs = [
            (a, o)
            for k, a in enumerate(allocations(problem, settings.allocations, settings.seed, rules))
            for o in random_orders(mission, a, settings.orders, seed=settings.seed + k)
        ]
        encoding: DirectEncoding | PoolEncoding = PoolEncoding(pairs)
        algorithm = NSGA2(
            pop_size=settings.population,
            sampling=IntegerRandomSampling(),
            crossover=SBX(prob=0.9, eta=15, vtype=float, repair=RoundingRepair()),
            mutation=PM(eta=20, vtype=float, repair=RoundingRepair()),
            eliminate_duplicates=True,
        )
    else:
        allocations(problem, 1, settings.seed, rules)  # raises, naming the rule, if none exists
        # the genes choose only among robots that can finish each instance in time
        rules = reachable_rules(problem, mission, distances, semantics, rules)
        direct = DirectEncoding(mission, rules)
        encoding = direct
        algorithm = NSGA2(
            pop_size=settings.population,
            sampling=_Seeded(
                greedy_seeds(problem, mission, distances, direct) if settings.greedy_seeds else []
            ),
            crossover=InstanceCrossover(direct.n),
            mutation=InstanceMutation(direct),
            repair=AllocationRepair(direct),
            eliminate_duplicates=_SamePlan(direct),
        )
    target = PlanSearch(
        problem,
        mission,
        distances,
        semantics,
        encoding,
        rules,
        settings.limits,
        on_candidate,
        builder=settings.builder,
    )
    if settings.jobs > 1:
        from joblib import Parallel

        target.pool = Parallel(n_jobs=settings.jobs, backend="loky")
        target.pool.__enter__()
    try:
        result = _run(
            algorithm,
            target,
            problem,
            mission,
            distances,
            settings,
            start,
            on_generation,
            should_stop,
        )
        parts = tuple(
            (len(p.robots), len(p.instances))
            for p in independent_parts(problem, mission, target.rules)
            if p.instances
        )
        result = replace(result, parts=parts if len(parts) > 1 else ())
        if result.interrupted:
            return result
        added = recombine_parts(target)
        if not added:
            return result
        front = pareto_front(target.archive)
        ref = evaluated_reference(target.archive)
        return replace(
            result,
            front=front,
            archive=tuple(target.archive),
            hypervolume=hypervolume(front, ref),
            reference_point=ref,
            cache_hits=target.cache_hits,
            cache_lookups=target.cache_lookups,
            seconds=time.perf_counter() - start,
            recombined=added,
        )
    finally:
        if target.pool is not None:
            target.pool.__exit__(None, None, None)


def recombine_parts(target: PlanSearch) -> int:
    """Independent parts (kanoa.parts) that different candidates planned well, put together:
    a candidate's clusters lie each in one part, so its objectives split into its parts'
    (successes multiply, idle and travel add). Per part the non-dominated part plans of every
    feasible candidate, then their exact combination (kanoa.combine); each combined plan is a
    candidate whose genes are those of its parts' sources (a part's instances decode the same
    whatever the other parts' genes), evaluated from the cache. Returns how many it added."""
    enc = target.encoding
    if not isinstance(enc, DirectEncoding):
        return 0
    parts = [
        p for p in independent_parts(target.kanoa, target.mission, target.rules) if p.instances
    ]
    if len(parts) < 2:
        return 0
    part_of = {r: k for k, p in enumerate(parts) for r in p.robots}
    plans: list[list[Point]] = [[] for _ in parts]
    for c in target.archive:
        if not c.feasible or c.evaluation is None or not c.genes:
            continue
        sums = [[1.0, 0.0, 0.0] for _ in parts]
        for cl in c.evaluation.clusters:
            s = sums[part_of[cl.cluster.robots[0]]]
            s[0] *= cl.result.success
            s[1] += cl.result.idle or 0.0
            s[2] += cl.result.travel or 0.0
        for k, (success, idle, travel) in enumerate(sums):
            plans[k].append((success, idle, travel, (c.genes,)))
    index = {i: k for k, i in enumerate(enc.ids)}
    before = len(target.archive)
    for _, _, _, sources in combine([non_dominated_points(p) for p in plans]):
        x = np.empty(enc.n_var)
        for part, genes in zip(parts, sources, strict=True):
            for i in part.instances:
                k = index[i]
                x[k], x[enc.n + k] = genes[k], genes[enc.n + k]
        target.candidate(x)  # a plan already seen costs nothing
    return len(target.archive) - before


class _Progress:
    """When a search has stopped learning: generations in a row in which its front (the
    objective vectors, so also its hypervolume) did not change and the share of feasible
    candidates in the population did not rise above its best. A search whose population is
    still becoming feasible is learning even while its front stands still."""

    def __init__(self) -> None:
        self.front: list[tuple[float, float, float]] = []
        self.feasible = -1.0
        self.idle = 0  # generations without progress

    def stalled(self, front: Sequence[Candidate], pop: Any, stall: int) -> bool:
        vectors = [rounded(c.vector) for c in front]  # type: ignore[arg-type]
        share = float(np.mean([ind.CV[0] <= 0 for ind in pop])) if len(pop) else 0.0
        if vectors != self.front or share > self.feasible + 1e-12:
            self.front, self.idle = vectors, 0
            self.feasible = max(self.feasible, share)
        else:
            self.idle += 1
        return self.idle >= stall


def improve_survivors(
    algorithm: Any, target: PlanSearch, improver: PlanImprover, done: set[Any]
) -> int:
    """The memetic step on the first front of the population the generation kept: each plan
    improved (its orders with the allocation fixed, kanoa/improve.py; then moves of work
    between robots, kanoa/reassign.py; then its orders again); checked like any
    candidate, and put in its place
    in the population (its genes too: what the population passes on) when no worse. Each plan
    is improved once. Returns how many candidates were replaced."""
    enc = target.encoding
    if not isinstance(enc, DirectEncoding) or target.semantics.predecessor_clock:
        return 0
    pop = algorithm.pop
    trials: list[tuple[int, np.ndarray]] = []
    for k, ind in enumerate(pop):
        if ind.get("rank") != 0:  # the first front of the population (feasible or not)
            continue
        allocation, orders = enc.decode(ind.X)
        c = target.seen.get((allocation, orders))
        if (allocation, orders) in done or c is None or c.evaluation is None:
            continue
        done.add((allocation, orders))
        # orders first: a plan over its limits because of its orders (joint moves in a poor
        # order) takes no relocation, which must keep it within them
        moved, better = improver.relocate(
            allocation, improver.improve(allocation, orders), target.rules
        )
        moved, better = improver.exchange_tails(moved, better, target.rules)
        better = improver.improve(moved, better)
        if (moved, better) == (allocation, orders) or (moved, better) in done:
            continue
        done.add((moved, better))
        rank = order_priorities(
            target.kanoa, target.mission, target.distances, moved, better, target.semantics
        )
        if rank is None:
            continue
        x = np.array(ind.X, dtype=float)
        if moved != allocation:
            x[: enc.n] = enc.encode(moved)[: enc.n]
        x[enc.n :] = [rank[i] for i in enc.ids]
        if enc.decode(x) == (moved, better):
            trials.append((k, x))
    if not trials:
        return 0
    new = Population.new("X", np.array([x for _, x in trials]))
    algorithm.evaluator.eval(target, new, skip_already_evaluated=False)
    replaced = 0
    for (k, _), ind in zip(trials, new, strict=True):
        old = pop[k]
        if ind.CV[0] < old.CV[0] or (
            ind.CV[0] == old.CV[0] == 0 and np.all(ind.F <= old.F) and np.any(ind.F < old.F)
        ):
            pop[k] = ind
            replaced += 1
    if replaced:  # rank and crowding again, which the next tournament reads
        algorithm.pop = algorithm.survival.do(
            target,
            pop,
            n_survive=len(pop),
            random_state=algorithm.random_state,
            algorithm=algorithm,
        )
    return replaced


def explore_front(
    algorithm: Any,
    target: PlanSearch,
    improver: FrontImprover,
    rng: random.Random,
    done: set[Any],
    budget: int,
) -> int:
    """Pareto local search from the first front of the population: plans one move from
    `budget` of its feasible members (`FrontImprover.neighbours`: a unit of work handed to
    another robot)
    that no plan found so far weakly dominates by the earliest schedule (exact under
    `kanoa`) and no other such plan dominates, at most `budget` of them. Each gets its orders
    improved, is checked like any candidate and is offered to the population, where NSGA-II's
    survival (rank, then crowding) decides what stays. The memetic step only takes plans
    that dominate; this one reaches the trade-offs beside them (a little more travel for
    less idle, say). Returns how many it checked."""
    enc = target.encoding
    if not isinstance(enc, DirectEncoding) or target.semantics.predecessor_clock or budget < 1:
        return 0
    known = [rounded(c.vector) for c in pareto_front(target.archive) if c.vector is not None]
    offers: dict[tuple[Allocation, Orders], tuple[float, float, float]] = {}
    starts = [ind for ind in algorithm.pop if ind.get("rank") == 0 and ind.CV[0] <= 0]
    for ind in rng.sample(starts, min(budget, len(starts))):
        allocation, orders = enc.decode(ind.X)
        for plan in improver.neighbours(allocation, orders, target.rules, rng):
            a, o, v = plan
            v = rounded(v)
            if (a, o) in target.seen or (a, o) in done or (a, o) in offers:
                continue
            if any(all(x <= y for x, y in zip(k, v, strict=True)) for k in known):
                continue
            offers[a, o] = v
    plans = list(offers)
    keep = [plans[k] for k in non_dominated([offers[p] for p in plans])]
    rng.shuffle(keep)
    for plan in keep[:budget]:
        done.add(plan)
    return _offer(algorithm, target, improver, keep[:budget])


def _offer(
    algorithm: Any,
    target: PlanSearch,
    improver: FrontImprover,
    plans: Sequence[tuple[Allocation, Orders]],
    *,
    improve: bool = True,
) -> int:
    """Plans (their orders improved first, unless they were) checked like any candidate and
    merged into the population, where NSGA-II's survival (rank, then crowding) decides what
    stays. Returns how many were checked."""
    enc = target.encoding
    assert isinstance(enc, DirectEncoding)
    xs = []
    for allocation, orders in plans:
        better = improver.improve(allocation, orders) if improve else orders
        rank = order_priorities(
            target.kanoa, target.mission, target.distances, allocation, better, target.semantics
        )
        if rank is None:
            continue
        x = enc.encode(allocation, rank)
        if enc.decode(x) == (allocation, better):
            xs.append(x)
    if not xs:
        return 0
    new = Population.new("X", np.array(xs))
    algorithm.evaluator.eval(target, new, skip_already_evaluated=False)
    merged = Population.merge(algorithm.pop, new)
    # the algorithm's own random state breaks crowding ties, as pymoo's survival does: without
    # it they are broken by numpy's unseeded generator, and a replay makes other candidates
    algorithm.pop = algorithm.survival.do(
        target,
        merged,
        n_survive=len(algorithm.pop),
        random_state=algorithm.random_state,
        algorithm=algorithm,
    )
    return len(xs)


def polish_front(
    algorithm: Any,
    target: PlanSearch,
    improver: FrontImprover,
    rng: random.Random,
    polished: set[Any],
) -> int:
    """The first front of the population taken to a Pareto local optimum by the earliest
    schedule (kanoa/pareto_local.py); the plans it finds that the archive has not seen are
    checked and offered to the population as `explore_front`'s are. Returns how many of them
    joined the front."""
    enc = target.encoding
    if not isinstance(enc, DirectEncoding) or target.semantics.predecessor_clock:
        return 0
    front = pareto_front(target.archive)
    starts = [(c.allocation, c.orders) for c in front]
    budget = POLISH_BUDGET * max(1, len(target.mission.instances))
    found = pareto_local_search(
        improver, starts, target.rules, budget=budget, rng=rng, explored=polished
    )
    fresh = [(a, o) for a, o, _ in found.plans if (a, o) not in target.seen]
    before = {rounded(c.vector) for c in front}  # type: ignore[arg-type]
    _offer(algorithm, target, improver, fresh, improve=False)  # the local search improved them
    after = {rounded(c.vector) for c in pareto_front(target.archive)}  # type: ignore[arg-type]
    return len(after - before)


def _run(
    algorithm: Any,
    target: PlanSearch,
    problem: Problem,
    mission: Mission,
    distances: Distances,
    settings: Settings,
    start: float,
    on_generation: Callable[[GenerationStats], None] | None,
    should_stop: Callable[[], bool] | None,
) -> SearchResult:
    algorithm.setup(
        target, termination=("n_gen", settings.generations), seed=settings.seed, verbose=False
    )
    stats: list[GenerationStats] = []
    interrupted = False
    progress = _Progress()
    improved: set[Any] = set()
    explored: set[Any] = set()
    polished: set[Any] = set()  # plans whose neighbours the last local search saw
    polishes = 0
    first_polished = False
    previous: list[tuple[float, float, float]] = []  # the last generation's front
    rng = random.Random(settings.seed)  # the same moves again when a run is replayed
    improver = FrontImprover(target.kanoa, mission, distances, target.semantics)
    try:
        while algorithm.has_next():
            target.generation = algorithm.n_gen or 0
            algorithm.next()
            if settings.local_search:
                improve_survivors(algorithm, target, improver, improved)
                explore_front(
                    algorithm, target, improver, rng, explored, max(2, settings.population // 8)
                )
            front = pareto_front(target.archive)
            vectors = [rounded(c.vector) for c in front]  # type: ignore[arg-type]
            stood, previous = bool(front) and vectors == previous, vectors
            last = not algorithm.has_next() or bool(
                settings.stall and progress.stalled(front, algorithm.pop, settings.stall)
            )
            # stopped from outside, or out of time: no polish
            late = (should_stop is not None and should_stop()) or (
                settings.time_limit is not None
                and time.perf_counter() - start > settings.time_limit
            )
            # before stopping, the front to a local optimum; if that moved it and more
            # polishes are allowed (Settings.polishes), the generations go on
            if last and not late and settings.local_search and polishes < settings.polishes:
                polishes += 1
                if polish_front(algorithm, target, improver, rng, polished):
                    last, progress.idle = polishes >= settings.polishes, 0
                    front = pareto_front(target.archive)
            # and once early, when a feasible front first stands still for a generation: on a
            # large mission most generations go to making the population feasible, while the
            # polish finds most of the front from the first feasible plans and gives the
            # generations its plans
            elif stood and not first_polished and not late and settings.local_search:
                first_polished = True
                if polish_front(algorithm, target, improver, rng, polished):
                    front = pareto_front(target.archive)
            best = front[0].vector if front else None
            ref = evaluated_reference(target.archive)
            stats.append(
                GenerationStats(
                    len(stats) + 1,
                    len(target.archive),
                    sum(c.feasible for c in target.archive),
                    len(front),
                    hypervolume(front, ref),
                    best,
                    target.cache_hits,
                    target.cache_lookups,
                    time.perf_counter() - start,
                    tuple(c.vector for c in front if c.vector is not None),
                )
            )
            if on_generation:
                on_generation(stats[-1])
            if last or late:
                break
    except KeyboardInterrupt:
        interrupted = True
    front = pareto_front(target.archive)
    ref = evaluated_reference(target.archive)
    return SearchResult(
        front,
        tuple(target.archive),
        tuple(stats),
        hypervolume(front, ref),
        ref,
        target.cache_hits,
        target.cache_lookups,
        time.perf_counter() - start,
        interrupted,
    )
