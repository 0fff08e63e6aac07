"""The search's encodings of a plan as genes (direct: per instance a robot set and a priority;
pool: an index into drawn allocations and orders) and the pymoo problem that decodes and
evaluates them."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pymoo.core.problem import Problem as PymooProblem

from kanoa.mdp import (
    DEFAULT_BUILDER,
    Cache,
    CheckResult,
    Evaluation,
    Key,
    Limits,
    cache_key,
    cluster_jobs,
    evaluate,
    run_check,
)
from kanoa.model import Distances, Mission, Problem
from kanoa.pareto import Candidate
from kanoa.schedule import (
    Allocation,
    Job,
    OrderRules,
    Orders,
    Rules,
    Semantics,
    is_valid_allocation,
    order_rules,
    orders_by_priority,
)

GENE_MAX = 1.0 - 1e-9  # the largest gene: genes live in [0, 1)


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
        builder: str = DEFAULT_BUILDER,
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
            xu=(len(encoding.pairs) - 1) if pool else GENE_MAX,  # type: ignore[union-attr]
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
