"""`kanoa solve PROBLEM`: search the Pareto front and write it with plans and figures."""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import replace
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from kanoa.allocate import allocation_rules
from kanoa.allocate import allocations as draw_allocations
from kanoa.bounds import front_gaps
from kanoa.candidacy import unmeetable
from kanoa.certified import CertifiedPoint
from kanoa.constraint_model import NotModelled
from kanoa.copies import disjoint_copies
from kanoa.evaluate import Evaluation, Limits, evaluate
from kanoa.exhaustive import DEFAULT_MAX_CANDIDATES, TooManyCandidates, Unbounded, exact_front
from kanoa.front import (
    Candidate,
    evaluated_reference,
    hypervolume,
    reference_point,
)
from kanoa.instances import Mission, expand_mission
from kanoa.plan import Plan
from kanoa.plots import pareto_figure, plan_figures
from kanoa.problem import Problem, ProblemError
from kanoa.quality import quality
from kanoa.relax import CannotRelax, Relaxation
from kanoa.relax import relax as relax_problem
from kanoa.search import GenerationStats, SearchResult, exact_search, front_finder, search
from kanoa.semantics import Semantics, check_supported, semantics_named
from kanoa.settings import Settings, sized_settings
from kanoa.world import Distances, distances, needed_pairs
from runner.commands.problem_file import read_problem
from runner.files import OutputFolder, OutputKind
from runner.front_file import read_front

EXIT_NO_PLAN = 3
EXIT_INTERRUPTED = 130  # as the shell reports a process ended by Ctrl-C
CSV_FIELDS = ("point", "failure_probability", "idle", "travel", "allocation", "orders", "plan")
CANDIDATE_FIELDS = (
    "index",
    "generation",
    "feasible",
    "failure_probability",
    "idle",
    "travel",
    "reason",
)
# summary.json marks a folder as an earlier result, which a new run may replace whole.
SOLVE_OUTPUT = OutputKind(
    "kanoa solve",
    "summary.json",
    r"pareto\.csv|candidates\.csv|pareto\.png|gantt\.png|end-time\.png|summary\.json"
    r"|plans(/plan-\d+\.json)?",
)


def solve_command(
    problem_path: str,
    *,
    strategy: str,
    population: int | None,
    generations: int | None,
    seed: int,
    stall: int = 8,
    local_search: bool = True,
    time_limit: float | None,
    semantics: str,
    out: str | None,
    allocations: int | None,
    orders: int,
    jobs: int,
    builder: str = "explicit",
    reference: str | None = None,
    max_candidates: int | None = None,
    copies: int = 1,
    relax: str | None = None,
    bound: float | None = None,
    console: Console,
    errors: Console,
) -> int:
    problem = read_problem(problem_path, errors)
    if copies > 1:
        try:
            problem = disjoint_copies(problem, copies)
        except ValueError as e:
            raise ProblemError(f"{e}", "--copies") from None
    front_file = read_front(reference) if reference else None  # a bad file before the search
    mission = expand_mission(problem)
    sem = semantics_named(semantics)
    check_supported(problem, sem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    missed = unmeetable(problem, mission, table, windows_only=True)
    if missed is not None:  # a window no plan can meet is a defect of the file (spec §7)
        raise missed
    c = problem.constraints
    sized_population, sized_generations = sized_settings(problem, mission)
    settings = Settings(
        strategy=strategy,
        population=population or c.population or sized_population,
        generations=generations or sized_generations,
        stall=stall,
        local_search=local_search,
        seed=seed,
        time_limit=time_limit,
        allocations=allocations or c.allocations or 30,
        orders=orders,
        jobs=jobs,
        builder=builder,
    )
    folder = Path(out) if out else Path("results") / "solve" / problem.name
    # A bad --out fails here, before the search it would otherwise cost.
    limit = max_candidates or DEFAULT_MAX_CANDIDATES

    def solved(problem: Problem, mission: Mission) -> tuple[SearchResult, ProblemError | None]:
        no_allocation = _no_allocation(problem, mission, settings.seed)
        if no_allocation is not None:
            return _empty_result(problem, mission, table), no_allocation
        if strategy == "exhaustive":
            return _exhaustive(problem, mission, table, sem, limit, builder), None
        if strategy == "exact":
            return _certified(problem, mission, table, sem, settings, console, proof), None
        return _search_with_progress(problem, mission, table, sem, settings, console), None

    relaxation = None
    proof: dict[str, object] = {}  # the exact strategy's certificate, for summary.json
    with OutputFolder(folder, SOLVE_OUTPUT) as tmp:
        result, no_allocation = solved(problem, mission)
        if relax and not result.front and not result.interrupted:
            relaxation = _relaxed(problem, table, sem, settings, limit, relax)
            problem, mission = relaxation.problem, expand_mission(relaxation.problem)
            result, no_allocation = solved(problem, mission)
        evaluations = [_plan_of(problem, mission, table, sem, c, builder) for c in result.front]
        plans = [ev.plan for ev in evaluations]
        found = [c.vector for c in result.front if c.vector is not None]
        judged = None if front_file is None else quality(found, front_file)
        written = None if judged is None else {**judged.to_json(), "reference": str(reference)}
        gaps = (
            front_gaps(problem, mission, table, sem, result.front, bound)
            if bound and found
            else None
        )
        if gaps is not None:
            proof["gaps"] = {k: g.to_json() for k, g in gaps.items()}
        _write(tmp, problem, mission, result, evaluations, written, relaxation, proof)
    if relaxation is not None:
        for change in relaxation.changes:
            console.print(f"relaxed: {change}", markup=False)
    console.print(_front_table(result, plans))
    ref = result.reference_point
    console.print(
        f"hypervolume {result.hypervolume:.6f} (reference point failure {ref[0]:g}, "
        f"idle {ref[1]:g}, travel {ref[2]:g}); "
        f"{len(result.archive)} candidates, {sum(x.feasible for x in result.archive)} feasible; "
        f"cache hit rate {result.cache_hit_rate:.0%}; {result.seconds:.1f} s",
        markup=False,
    )
    if result.parts:
        sizes = ", ".join(f"{r}/{i}" for r, i in result.parts)
        console.print(
            f"{len(result.parts)} independent parts (robots/instances: {sizes}); "
            f"{result.recombined} candidates recombined from their parts",
            markup=False,
        )
    if result.interrupted:
        console.print("interrupted: wrote the best front found so far", markup=False)
    if judged is not None:
        console.print(f"quality against {reference}: {judged}", markup=False, soft_wrap=True)
    if gaps is not None:
        console.print(
            "proven gaps: " + "; ".join(f"{k} {g}" for k, g in gaps.items()),
            markup=False,
            soft_wrap=True,
        )
    console.print(f"written to {folder}", markup=False)
    if no_allocation is not None:
        errors.print(f"no feasible plan: {no_allocation}", markup=False)
        return EXIT_NO_PLAN
    if not result.front and result.interrupted:
        # Stopped before anything feasible turned up: that says nothing about the problem.
        errors.print(
            f"interrupted: no feasible plan found yet ({len(result.archive)} candidates "
            "evaluated); the problem may still have one",
            markup=False,
        )
        return EXIT_INTERRUPTED
    if not result.front and result.certificate and not result.certificate["complete"]:
        # the exact strategy out of time before its first plan: nothing said of the problem
        errors.print(
            f"no plan found within the time limit ({result.certificate.get('stopped')}); the "
            "problem may still have one",
            markup=False,
        )
        return EXIT_NO_PLAN
    if not result.front:
        errors.print(f"no feasible plan: {tightest(result)}", markup=False)
        return EXIT_NO_PLAN
    return 0


def _relaxed(
    problem: Problem,
    table: Distances,
    sem: Semantics,
    settings: Settings,
    limit: int,
    relax: str,
) -> Relaxation:
    """The least relaxation (kanoa/relax.py) that gives the problem a plan."""
    try:
        return relax_problem(
            problem,
            # a relaxed problem too large to enumerate is searched (by NSGA-II)
            front_finder(table, sem, replace(settings, strategy="direct"), limit),
            drop_critical=relax == "drop-critical",
        )
    except CannotRelax as e:
        raise ProblemError(str(e), "--relax") from None


def _no_allocation(problem: Problem, mission: Mission, seed: int) -> ProblemError | None:
    """The error naming the allocation rule (file:line) that leaves no allocation, if one
    does: a problem without a feasible plan, not a defect of the file."""
    try:
        draw_allocations(problem, 1, seed, allocation_rules(problem, mission))
    except ProblemError as e:
        return e
    return None


def _exhaustive(
    problem: Problem,
    mission: Mission,
    table: Distances,
    sem: Semantics,
    max_candidates: int,
    builder: str,
) -> SearchResult:
    """The exact front (kanoa/exhaustive.py) as a search result: its points, each checked by
    Storm, are the front and the candidates."""
    try:
        exact = exact_front(
            problem, mission, table, sem, max_candidates=max_candidates, builder=builder
        )
    except Unbounded as e:
        raise ProblemError(str(e), "--strategy exhaustive") from None
    except TooManyCandidates as e:
        raise ProblemError(
            f"{e}; raise --max-candidates or use another strategy", "--strategy exhaustive"
        ) from None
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


def _certified(
    problem: Problem,
    mission: Mission,
    table: Distances,
    sem: Semantics,
    settings: Settings,
    console: Console,
    proof: dict[str, object],
) -> SearchResult:
    """The exact strategy (kanoa.search.exact_search); each point is printed as it is
    found, and `proof` gets what was proven."""

    def found(point: CertifiedPoint) -> None:
        f, i, t = point.vector
        state = "proven Pareto-optimal" if point.proven else "not proven (out of time)"
        console.print(
            f"point {f:.9f} idle {i:g} travel {t:g}: {state} ({point.seconds:.1f} s)",
            markup=False,
        )

    try:
        result = exact_search(problem, mission, table, sem, settings, on_point=found)
    except NotModelled as e:
        raise ProblemError(str(e), "--strategy exact") from None
    proof.update(result.certificate or {})
    c = result.certificate or {}
    if c.get("complete"):
        console.print(
            f"the front is proven complete: {len(result.front)} points, {c['solves']} solves",
            markup=False,
        )
    else:
        console.print(
            f"the front is not proven complete ({c.get('stopped')}): {c.get('proven')} of "
            f"{len(result.front)} points proven Pareto-optimal, {c.get('solves')} solves",
            markup=False,
        )
    return result


def _empty_result(problem: Problem, mission: Mission, table: Distances) -> SearchResult:
    return SearchResult((), (), (), 0.0, reference_point([]), 0, 0, 0.0, False)


def _search_with_progress(
    problem: Problem,
    mission: Mission,
    table: Distances,
    sem: Semantics,
    settings: Settings,
    console: Console,
) -> SearchResult:
    columns = (
        TextColumn("[bold]search"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
    )
    with Progress(
        *columns, console=console, transient=True, disable=not console.is_terminal
    ) as progress:
        task = progress.add_task("search", total=settings.generations, status="")

        def on_generation(s: GenerationStats) -> None:
            best = (
                ""
                if s.best is None
                else (f"best failure {s.best[0]:.4f} idle {s.best[1]:g} travel {s.best[2]:g}")
            )
            progress.update(
                task,
                completed=s.generation,
                status=(
                    f"{s.evaluations} evaluated, {s.feasible} feasible, front {s.front_size} {best}"
                ),
            )

        return search(problem, mission, table, sem, settings, on_generation=on_generation)


def _plan_of(
    problem: Problem,
    mission: Mission,
    table: Distances,
    sem: Semantics,
    cand: Candidate,
    builder: str = "explicit",
) -> Evaluation:
    ev = evaluate(
        problem,
        mission,
        table,
        cand.allocation,
        cand.orders,
        sem,
        plan=True,
        limits=Limits(),
        builder=builder,
    )
    return ev


def tightest(result: SearchResult) -> str:
    """The failed constraint that came closest to holding, over every candidate tried: each
    kind of reason scored by how far it misses, relative to the bound it misses."""
    best: tuple[float, str] | None = None
    for cand in result.archive:
        reason = cand.reason or ""
        gap = _shortfall(cand, reason)
        if best is None or gap < best[0]:
            best = (gap, reason)
    if best is None:
        return "no candidate could be evaluated"
    return f"{best[1]} (the closest of {len(result.archive)} candidates)"


_NUMBER = r"(\d+(?:\.\d*)?(?:e[+-]?\d+)?)"


def _shortfall(cand: Candidate, reason: str) -> float:
    """How far a candidate misses the constraint its reason names (1e9: not measurable)."""
    m = re.search(
        r"time available (\d+) is too short \(the earliest schedule ends at (\d+)", reason
    ) or re.search(r"max idle (\d+) is too small \(the earliest schedule idles (\d+)", reason)
    if m:
        return (int(m.group(2)) - int(m.group(1))) / max(int(m.group(1)), 1)
    m = re.search(rf"success probability below the minimum {_NUMBER}", reason)
    if m:
        minimum = float(m.group(1))
        found = re.search(rf"\(found {_NUMBER}", reason)
        success = float(found.group(1)) if found else _success(cand)
        if minimum <= 0:
            return 0.0
        # Unknown success: at worst the whole minimum is missing.
        return 1.0 if success is None else (minimum - success) / minimum
    return 1e9


def _success(cand: Candidate) -> float | None:
    """The success probability of a candidate whose every cluster was checked."""
    ev = cand.evaluation
    if ev is None or not ev.clusters or any(c.result.status != "ok" for c in ev.clusters):
        return None
    return math.prod(c.result.success for c in ev.clusters)


def _describe_allocation(cand: Candidate) -> str:
    return " ".join(f"{i}={'+'.join(rs)}" for i, rs in cand.allocation.robots)


def _describe_orders(cand: Candidate) -> str:
    return " | ".join(f"{r}: {' '.join(seq)}" for r, seq in cand.orders.sequences)


def _front_table(result: SearchResult, plans: list[Plan | None]) -> Table:
    t = Table(title="Pareto front", title_justify="left")
    for col in ("point", "failure probability", "idle", "travel", "plan"):
        t.add_column(col, justify="left" if col == "plan" else "right")
    for k, cand in enumerate(result.front, 1):
        v = cand.vector
        assert v is not None
        t.add_row(
            str(k),
            f"{v[0]:.9f}",
            f"{v[1]:g}",
            f"{v[2]:g}",
            f"plans/plan-{k}.json" if plans[k - 1] else "",
        )
    return t


def _value(x: float) -> float | int:
    """An idle or travel as pareto.csv shows it: float noise removed, whole numbers as int."""
    x = round(x, 6)
    return int(x) if x == int(x) else x


def _write(
    folder: Path,
    problem: Problem,
    mission: Mission,
    result: SearchResult,
    evaluations: list[Evaluation],
    judged: dict[str, object] | None = None,
    relaxation: Relaxation | None = None,
    proof: dict[str, object] | None = None,
) -> None:
    """Write every output file into `folder` (a fresh temporary folder swapped in later)."""
    plans = [ev.plan for ev in evaluations]
    (folder / "plans").mkdir()
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(CSV_FIELDS)
    for k, (cand, plan) in enumerate(zip(result.front, plans, strict=True), 1):
        v = cand.vector
        assert v is not None
        name = f"plans/plan-{k}.json"
        if plan is not None:
            content = plan.to_json()
            if relaxation is not None:
                content["relaxation"] = [c.to_json() for c in relaxation.changes]
            (folder / name).write_text(json.dumps(content, indent=2) + "\n")
        writer.writerow(
            [
                k,
                repr(v[0]),
                _value(v[1]),
                _value(v[2]),
                _describe_allocation(cand),
                _describe_orders(cand),
                name if plan else "",
            ]
        )
    (folder / "pareto.csv").write_text(buf.getvalue())
    (folder / "candidates.csv").write_text(candidates_csv(result))
    feasible = [c.vector for c in result.archive if c.feasible and c.vector is not None]
    front = [c.vector for c in result.front if c.vector is not None]
    pareto_figure(front, feasible, folder / "pareto.png", title=f"{problem.name}: Pareto front")
    best = next((ev for ev in evaluations if ev.plan is not None), None)
    if best is not None and best.plan is not None:
        plan_figures(best, mission, folder, f"{problem.name}, plan 1")
    content = summary(problem, result)
    if judged is not None:
        content["quality"] = judged
    if relaxation is not None:
        content["relaxation"] = [c.to_json() for c in relaxation.changes]
    if proof:
        content["certificate"] = proof
    (folder / "summary.json").write_text(json.dumps(content, indent=2) + "\n")


def summary(problem: Problem, result: SearchResult) -> dict[str, object]:
    """The content of summary.json; objectives rounded as in pareto.csv."""
    return {
        "problem": problem.name,
        "front": [[v[0], _value(v[1]), _value(v[2])] for c in result.front if (v := c.vector)],
        "hypervolume": result.hypervolume,
        "reference_point": list(result.reference_point),
        "candidates": len(result.archive),
        "feasible": sum(c.feasible for c in result.archive),
        "cache_hit_rate": result.cache_hit_rate,
        "seconds": result.seconds,
        "interrupted": result.interrupted,
        "generations": len(result.generations),
        "parts": [{"robots": r, "instances": i} for r, i in result.parts],
        "recombined": result.recombined,
    }


def candidates_csv(result: SearchResult) -> str:
    """One row per candidate evaluated, in order: the population the front was chosen from."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(CANDIDATE_FIELDS)
    for c in result.archive:
        v = c.vector if c.feasible else None
        writer.writerow(
            [
                c.index,
                c.generation,
                int(c.feasible),
                "" if v is None else repr(v[0]),
                "" if v is None else _value(v[1]),
                "" if v is None else _value(v[2]),
                c.reason or "",
            ]
        )
    return buf.getvalue()
