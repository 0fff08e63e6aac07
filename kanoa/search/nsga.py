"""Pareto search over allocations and robot orders with NSGA-II (pymoo).

The problem (what a candidate is and what it scores), the encodings and the operators are kept
apart, as pymoo does: kanoa/search/encoding.py (the encodings and the pymoo problem),
kanoa/search/operators.py (the direct encoding's operators), kanoa/pareto/front.py (candidates and
their front); this module runs NSGA-II with them and the local steps around it.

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

import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.population import Population
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.repair.rounding import RoundingRepair
from pymoo.operators.sampling.rnd import IntegerRandomSampling

from kanoa.exact import (
    CertifiedPoint,
    ConstraintModel,
    NotModelled,
    certified_front,
)
from kanoa.model import Distances, Mission, Problem
from kanoa.pareto import (
    Candidate,
    PartPoint,
    combine,
    evaluated_reference,
    hypervolume,
    non_dominated_indices,
    pareto_front,
    part_front,
    rounded,
)
from kanoa.schedule import (
    Allocation,
    Orders,
    Semantics,
    allocation_rules,
    allocations,
    independent_parts,
    random_orders,
    reachable_rules,
)
from kanoa.search.anchors import Beside, anchor_seconds, model_plans, routes_seed
from kanoa.search.encoding import DirectEncoding, PlanSearch, PoolEncoding
from kanoa.search.local import (
    FrontImprover,
    PlanImprover,
    order_priorities,
    pareto_local_search,
)
from kanoa.search.operators import (
    AllocationRepair,
    InstanceCrossover,
    InstanceMutation,
    SamePlanElimination,
    SeededSampling,
    greedy_seeds,
)
from kanoa.search.settings import Settings

SEARCHED = ("direct", "pool", "exact")  # the strategies `search` runs
POLISH_BUDGET = 400  # neighbours a polish (Pareto local search) scores, per instance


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
    # the exact strategy's: complete (proven), proven (points), solves, stopped (why, if early)
    certificate: dict[str, Any] | None = None

    @property
    def cache_hit_rate(self) -> float:
        return self.cache_hits / self.cache_lookups if self.cache_lookups else 0.0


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
    if settings.strategy not in SEARCHED:  # exhaustive: kanoa.pipeline.solving
        raise ValueError(f"unknown strategy {settings.strategy!r}; choose one of {SEARCHED}")
    if settings.strategy == "exact":
        return exact_search(
            problem, mission, distances, semantics, settings, on_candidate=on_candidate
        )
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
            sampling=SeededSampling(
                [
                    *greedy_seeds(problem, mission, distances, direct),
                    *(
                        []
                        if semantics.predecessor_clock
                        else routes_seed(problem, mission, distances, semantics, direct)
                    ),
                ]
                if settings.greedy_seeds
                else []
            ),
            crossover=InstanceCrossover(direct.n),
            mutation=InstanceMutation(direct),
            repair=AllocationRepair(direct),
            eliminate_duplicates=SamePlanElimination(direct),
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


def exact_search(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    semantics: Semantics,
    settings: Settings,
    *,
    on_candidate: Callable[[Candidate], None] | None = None,
    on_point: Callable[[CertifiedPoint], None] | None = None,
) -> SearchResult:
    """The exact strategy: the certified front (kanoa/exact/certified.py) within
    `settings.search_seconds`, CP-SAT on `settings.jobs` workers (at least 2), each point a
    candidate as it is found (and to `on_point`, which says whether it is proven); the
    result's `certificate` says what was proven. Raises NotModelled (one line) for what the
    constraint model does not express."""
    model = ConstraintModel(problem, mission, distances, semantics)
    points: list[Candidate] = []

    def found(p: Any) -> None:
        c = Candidate(
            len(points), 0, (), p.allocation, p.orders, True, p.evaluation.objectives, None,
            0, len(p.evaluation.clusters), p.seconds, p.evaluation,
        )  # fmt: skip
        points.append(c)
        if on_candidate is not None:
            on_candidate(c)
        if on_point is not None:
            on_point(p)

    exact = certified_front(
        problem,
        mission,
        distances,
        semantics,
        time_limit=settings.search_seconds,
        workers=max(2, settings.jobs),
        limits=settings.limits,
        on_point=found,
        model=model,
    )
    kept = {(p.allocation, p.orders) for p in exact.points}
    front = pareto_front([c for c in points if (c.allocation, c.orders) in kept])
    ref = evaluated_reference(points)
    return SearchResult(
        front,
        tuple(points),
        (),
        hypervolume(front, ref),
        ref,
        0,
        0,
        exact.seconds,
        exact.stopped == "interrupted",
        certificate={
            "complete": exact.complete,
            "proven": exact.proven,
            "points": len(exact.points),
            "solves": exact.solves,
            "stopped": exact.stopped,
        },
    )


def recombine_parts(target: PlanSearch) -> int:
    """Independent parts (kanoa.schedule.parts) that different candidates planned well, put
    together: a candidate's clusters lie each in one part, so its objectives split into its parts'
    (successes multiply, idle and travel add). Per part the non-dominated part plans of every
    feasible candidate, then their exact combination (kanoa.pareto.combination); each combined plan
    is a candidate whose genes are those of its parts' sources (a part's instances decode the same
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
    plans: list[list[PartPoint]] = [[] for _ in parts]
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
    for _, _, _, sources in combine([part_front(p) for p in plans]):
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
    improved (its orders with the allocation fixed, kanoa/search/local/improve.py; then moves of
    work between robots, kanoa/search/local/reassign.py; then its orders again); checked like any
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
    keep = [plans[k] for k in non_dominated_indices([offers[p] for p in plans])]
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
    schedule (kanoa/search/local/pareto_local.py); the plans it finds that the archive has not seen
    are checked and offered to the population as `explore_front`'s are. Returns how many of them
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


def anchor_model(target: PlanSearch, settings: Settings) -> ConstraintModel | None:
    """The constraint model of a search's anchors, if it has any: by default only on a
    connected mission (one independent part), where the search is blind to low idle; a
    mission of several parts has its parts' fronts recombined exactly instead."""
    if not isinstance(target.encoding, DirectEncoding) or not settings.local_search:
        return None
    if target.semantics.predecessor_clock:
        return None
    if settings.anchors == 0 or (settings.anchors is None and not anchor_seconds(target.mission)):
        return None
    parts = [
        p for p in independent_parts(target.kanoa, target.mission, target.rules) if p.instances
    ]
    if settings.anchors is None and len(parts) > 1:
        return None  # parts apart: the search recombines their fronts (recombine_parts)
    try:
        model = ConstraintModel(target.kanoa, target.mission, target.distances, target.semantics)
    except NotModelled:
        return None
    return model


def _model_plans(
    target: PlanSearch, model: ConstraintModel, seconds: float
) -> Beside[list[tuple[Allocation, Orders]]]:
    """The anchor and the boxes around the front (kanoa/search/anchors.py), solving in a thread."""
    known = [model.hint_of(c.allocation, c.orders) for c in pareto_front(target.archive)]
    return Beside(model, model_plans, model, known, seconds, seconds)


def _fresh(
    target: PlanSearch, plans: Sequence[tuple[Allocation, Orders]]
) -> list[tuple[Allocation, Orders]]:
    return [p for p in dict.fromkeys(plans) if p not in target.seen]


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
    anchorer = anchor_model(target, settings)
    anchor_time = (
        0.0
        if anchorer is None
        else settings.anchors
        if settings.anchors is not None
        else anchor_seconds(mission)
    )
    # the constraint model's plans (kanoa/search/anchors.py), solved beside the generations: started
    # after the early polish, around the front it left, and offered before the last polish
    modelled: Beside[list[tuple[Allocation, Orders]]] | None = None
    offered = anchor_time <= 0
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
                settings.search_seconds is not None
                and time.perf_counter() - start > settings.search_seconds
            )
            if last and not late and not offered and anchorer is not None:
                offered = True
                if modelled is None:  # the front never stood: solved now
                    modelled = _model_plans(target, anchorer, anchor_time)
                _offer(
                    algorithm, target, improver, _fresh(target, modelled.result()), improve=False
                )
                front = pareto_front(target.archive)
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
                if not offered and anchorer is not None:
                    modelled = _model_plans(target, anchorer, anchor_time)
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
    finally:
        if modelled is not None:
            modelled.stop()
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
