"""The solve pipeline, one for `kanoa solve` and every sweep variant: distances, the search
(NSGA-II, the enumeration or the exact strategy), the least relaxation when nothing is
feasible, the plans of the front, its quality against a reference and its proven gaps.

Plain data in, plain data out: the callers (the command's progress bar and files, a variant's
recording) see each step through `Hooks`."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from kanoa.exact import (
    DEFAULT_MAX_CANDIDATES,
    CertifiedPoint,
    Gap,
    NotModelled,
    TooManyCandidates,
    Unbounded,
    exact_front,
    front_gaps,
)
from kanoa.mdp import DEFAULT_BUILDER, Evaluation, evaluate
from kanoa.model import (
    Distances,
    Mission,
    Problem,
    ProblemError,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.pareto import (
    Candidate,
    Point,
    Quality,
    evaluated_reference,
    hypervolume,
    quality,
    reference_point,
)
from kanoa.pipeline.relaxation import CannotRelax, FrontOf, Relaxation, relax
from kanoa.pipeline.settings import SolveSettings
from kanoa.schedule import (
    Semantics,
    allocation_rules,
    allocations,
    check_supported,
    semantics_named,
    unmeetable,
)
from kanoa.search import GenerationStats, SearchResult, Settings, exact_search, search

CERTIFIED_SECONDS = 300.0  # the `certified` reference's time without a search time limit


class SettingError(ProblemError):
    """A problem the settings cannot solve (too many candidates to enumerate, a model the
    exact strategy lacks, nothing left to relax): names the setting, its value and the
    setting to raise instead, if one would help, each as `named` spells a setting (a sweep
    file's key by default; the command line passes its option names)."""

    def __init__(
        self, message: str, setting: str, value: str | None = None, remedy: str | None = None
    ) -> None:
        self.reason = message
        self.setting = setting
        self.value = value
        self.remedy = remedy
        super().__init__(*self.worded())

    def worded(self, named: Callable[[str], str] = str) -> tuple[str, str]:
        """The message and the token it names, with settings spelled by `named`."""
        message = self.reason
        if self.remedy:
            message += f"; raise {named(self.remedy)} or use another strategy"
        token = named(self.setting) + (f" {self.value}" if self.value else "")
        return message, token


@dataclass(frozen=True)
class Hooks:
    """What a solve reports as it goes; each optional. `generation` gets the generation's
    quality against the reference, when there is one."""

    distances: Callable[[Distances], None] | None = None
    candidate: Callable[[Candidate], None] | None = None
    generation: Callable[[GenerationStats, Quality | None], None] | None = None
    point: Callable[[CertifiedPoint], None] | None = None  # the exact strategy's, as found
    relaxation: Callable[[Relaxation], None] | None = None
    stage: Callable[[str, float], None] | None = None  # a stage's name and seconds


@dataclass(frozen=True)
class Solution:
    problem: Problem  # the relaxed problem, when relaxed
    mission: Mission
    distances: Distances
    result: SearchResult
    evaluations: tuple[Evaluation, ...]  # each front point's, with its plan
    relaxation: Relaxation | None = None
    no_allocation: ProblemError | None = None  # the rule that leaves no allocation
    quality: Quality | None = None
    reference: str | None = None  # what `quality` is against
    gaps: dict[str, Gap] | None = None  # proven, with `bound_seconds`

    @property
    def found(self) -> list[Point]:
        return [c.vector for c in self.result.front if c.vector is not None]


def solve(
    problem: Problem,
    settings: SolveSettings = SolveSettings(),
    hooks: Hooks = Hooks(),
    reference_points: Sequence[Point] | None = None,
) -> Solution:
    """Solve a problem as `settings` say. `reference_points`: the front to score against (a
    file's, or the best known of earlier runs with `reference: best-known`)."""
    stage = hooks.stage or (lambda name, seconds: None)
    semantics = semantics_named(settings.semantics)
    check_supported(problem, semantics)
    start = time.perf_counter()
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites), seed=settings.roadmap_seed)
    missed = unmeetable(problem, mission, table, windows_only=True)
    if missed is not None:  # a window no plan can meet is a defect of the file (spec §7)
        raise missed
    if hooks.distances:
        hooks.distances(table)
    stage("distances", time.perf_counter() - start)
    t = time.perf_counter()
    reference, used = _reference(problem, mission, table, semantics, settings, reference_points)
    if settings.reference in ("exact", "exact-or-best-known", "certified"):
        stage("reference", time.perf_counter() - t)

    def on_generation(stats: GenerationStats) -> None:
        if hooks.generation:
            judged = quality(list(stats.front), reference) if reference else None
            hooks.generation(stats, judged)

    t = time.perf_counter()
    result, no_allocation = _solved(
        problem, mission, table, semantics, settings, hooks.candidate, on_generation, hooks
    )
    stage("search", time.perf_counter() - t)
    relaxation = None
    if settings.relax and not result.front and not result.interrupted:
        t = time.perf_counter()
        relaxation = _relaxed(problem, table, semantics, settings)
        problem, mission = relaxation.problem, expand_mission(relaxation.problem)
        if hooks.relaxation:
            hooks.relaxation(relaxation)
        stage("relaxation", time.perf_counter() - t)
        reference, used = None, None  # the original problem's reference fits it no longer
        shift = (len(result.archive), len(result.generations))

        def shifted(c: Candidate) -> None:  # the relaxed search's follow the first one's
            if hooks.candidate:
                hooks.candidate(
                    replace(c, index=c.index + shift[0], generation=c.generation + shift[1])
                )

        def shifted_generation(s: GenerationStats) -> None:
            on_generation(
                replace(s, generation=s.generation + shift[1], evaluations=s.evaluations + shift[0])
            )

        t = time.perf_counter()
        result, no_allocation = _solved(
            problem, mission, table, semantics, settings, shifted, shifted_generation, hooks
        )
        stage("relaxed search", time.perf_counter() - t)
    t = time.perf_counter()
    evaluations = tuple(
        evaluate(
            problem,
            mission,
            table,
            c.allocation,
            c.orders,
            semantics,
            plan=True,
            builder=settings.search.builder,
        )
        for c in result.front
    )
    found = [c.vector for c in result.front if c.vector is not None]
    if used == "best-known":  # this run's front counts as known too
        reference = [*(reference or []), *found]
    judged = quality(found, reference) if reference else None
    stage("plans", time.perf_counter() - t)
    gaps = None
    if settings.bound_seconds and found:
        t = time.perf_counter()
        gaps = front_gaps(problem, mission, table, semantics, result.front, settings.bound_seconds)
        stage("bound", time.perf_counter() - t)
    return Solution(
        problem,
        mission,
        table,
        result,
        evaluations,
        relaxation,
        no_allocation,
        judged,
        used if judged is not None else None,
        gaps,
    )


def _reference(
    problem: Problem,
    mission: Mission,
    table: Distances,
    semantics: Semantics,
    settings: SolveSettings,
    given: Sequence[Point] | None,
) -> tuple[list[Point] | None, str | None]:
    """The reference front's points and what they are: enumerated (`exact`, or
    `exact-or-best-known` while the enumeration applies), the exact strategy's (`certified`,
    said incomplete when it ran out of time), else the points given."""
    kind = settings.reference
    if kind in ("exact", "exact-or-best-known"):
        try:
            exact = exact_front(problem, mission, table, semantics, builder=settings.search.builder)
        except TooManyCandidates as e:
            if kind == "exact":
                raise SettingError(str(e), "reference", kind) from None
            return (list(given) if given else None), "best-known"
        return [p.vector for p in exact.points], "exact"
    if kind == "certified":
        limit = settings.search.search_seconds or CERTIFIED_SECONDS
        certified = exact_search(
            problem, mission, table, semantics, replace(settings.search, search_seconds=limit)
        )
        complete = bool(certified.certificate and certified.certificate["complete"])
        points = [c.vector for c in certified.front if c.vector is not None]
        return points, "certified" if complete else "certified (incomplete)"
    return (list(given) if given else None), kind


def _solved(
    problem: Problem,
    mission: Mission,
    table: Distances,
    semantics: Semantics,
    settings: SolveSettings,
    on_candidate: Callable[[Candidate], None] | None,
    on_generation: Callable[[GenerationStats], None],
    hooks: Hooks,
) -> tuple[SearchResult, ProblemError | None]:
    """The strategy's result, or an empty one with the error naming the allocation rule
    (file:line) that leaves no allocation: a problem without a plan, not a defect of the file."""
    try:
        allocations(problem, 1, settings.search.seed, allocation_rules(problem, mission))
    except ProblemError as e:
        return SearchResult((), (), (), 0.0, reference_point([]), 0, 0, 0.0, False), e
    strategy = settings.search.strategy
    if strategy == "exhaustive":
        result = exhaustive_search(
            problem, mission, table, semantics, settings.max_candidates, settings.search.builder
        )
        for c in result.front:
            if on_candidate:
                on_candidate(c)
        return result, None
    if strategy == "exact":
        try:
            result = exact_search(
                problem,
                mission,
                table,
                semantics,
                settings.search,
                on_candidate=on_candidate,
                on_point=hooks.point,
            )
        except NotModelled as e:
            raise SettingError(str(e), "strategy", "exact") from None
        return result, None
    return search(
        problem,
        mission,
        table,
        semantics,
        settings.search,
        on_candidate=on_candidate,
        on_generation=on_generation,
    ), None


def exhaustive_search(
    problem: Problem,
    mission: Mission,
    table: Distances,
    semantics: Semantics,
    max_candidates: int = DEFAULT_MAX_CANDIDATES,
    builder: str = DEFAULT_BUILDER,
) -> SearchResult:
    """The exact front by enumeration (kanoa/exact/exhaustive.py) as a search result: its points,
    each checked by Storm, are the front and the candidates."""
    try:
        exact = exact_front(
            problem, mission, table, semantics, max_candidates=max_candidates, builder=builder
        )
    except Unbounded as e:
        raise SettingError(str(e), "strategy", "exhaustive") from None
    except TooManyCandidates as e:
        raise SettingError(str(e), "strategy", "exhaustive", remedy="max_candidates") from None
    front = tuple(
        Candidate(
            k,
            0,
            (),
            p.allocation,
            p.orders,
            True,
            p.evaluation.objectives,
            None,
            0,
            len(p.evaluation.clusters),
            0.0,
            p.evaluation,
        )
        for k, p in enumerate(exact.points)
    )
    ref = evaluated_reference(front)
    parts = tuple((len(p.robots), len(p.instances)) for p in exact.parts if p.instances)
    return SearchResult(
        front,
        front,
        (),
        hypervolume(front, ref),
        ref,
        0,
        0,
        exact.seconds,
        False,
        parts=parts if len(parts) > 1 else (),
    )


def _relaxed(
    problem: Problem, table: Distances, semantics: Semantics, settings: SolveSettings
) -> Relaxation:
    """The least relaxation (kanoa/pipeline/relaxation.py) that gives the problem a plan; a relaxed
    problem too large to enumerate is searched by NSGA-II."""
    search_settings = settings.search
    if search_settings.strategy not in ("direct", "pool"):
        search_settings = replace(search_settings, strategy="direct")
    finder = front_finder(table, semantics, search_settings, settings.max_candidates)
    try:
        return relax(problem, finder, drop_critical=settings.relax == "drop-critical")
    except CannotRelax as e:
        raise SettingError(str(e), "relax") from None


def front_finder(
    distances: Distances, semantics: Semantics, settings: Settings, max_candidates: int
) -> FrontOf:
    """`FrontOf` by the exact front where the enumeration applies (within `max_candidates`,
    no recovery), else by the search; one answer per problem. `distances` must cover the
    problem's sites (the original problem's table covers every relaxed one)."""
    known: dict[Problem, list[tuple[float, float, float]]] = {}

    def front_of(problem: Problem) -> Sequence[tuple[float, float, float]]:
        if problem not in known:
            mission = expand_mission(problem)
            try:  # raises, naming the rule, when the rules leave no allocation
                allocations(problem, 1, 0, allocation_rules(problem, mission))
            except ProblemError:
                known[problem] = []
                return known[problem]
            try:
                exact = exact_front(
                    problem,
                    mission,
                    distances,
                    semantics,
                    max_candidates=max_candidates,
                    builder=settings.builder,
                )
                vectors = [p.vector for p in exact.points]
            except TooManyCandidates:
                result = search(problem, mission, distances, semantics, settings)
                vectors = [c.vector for c in result.front if c.vector is not None]
            known[problem] = vectors
        return known[problem]

    return front_of
