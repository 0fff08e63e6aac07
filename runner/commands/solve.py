"""`kanoa solve PROBLEM`: search the Pareto front and write it with plans and figures."""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from kanoa.exact import DEFAULT_MAX_CANDIDATES, CertifiedPoint
from kanoa.mdp import DEFAULT_BUILDER
from kanoa.model import Problem, ProblemError, disjoint_copies, expand_mission
from kanoa.pareto import Candidate
from kanoa.pipeline import (
    Hooks,
    SettingError,
    Solution,
    SolveSettings,
    pareto_figure,
    plan_figures,
    solve,
)
from kanoa.schedule import Plan
from kanoa.search import GenerationStats, SearchResult, Settings, sized_settings
from runner.files import OutputFolder, OutputKind
from runner.files.fronts import read_front
from runner.files.problem_file import read_problem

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
    builder: str = DEFAULT_BUILDER,
    reference: str | None = None,
    max_candidates: int | None = None,
    copies: int = 1,
    relax: str | None = None,
    bound: float | None = None,
    roadmap_seed: int = 1,
    console: Console,
    errors: Console,
) -> int:
    problem = read_problem(problem_path, errors)
    if copies > 1:
        try:
            problem = disjoint_copies(problem, copies)
        except ValueError as e:
            raise ProblemError(f"{e}", "--copies") from None
    # a front file is read before the search (a bad one fails first); `exact` and `certified`
    # are computed by the solve, as a sweep's `reference:` is
    computed = reference in ("exact", "certified")
    front_file = read_front(reference) if reference and not computed else None
    mission = expand_mission(problem)
    c = problem.constraints
    sized_population, sized_generations = sized_settings(problem, mission)
    settings = SolveSettings(
        search=Settings(
            strategy=strategy,
            population=population or c.population or sized_population,
            generations=generations or sized_generations,
            stall=stall,
            local_search=local_search,
            seed=seed,
            search_seconds=time_limit,
            allocations=allocations or c.allocations or 30,
            orders=orders,
            jobs=jobs,
            builder=builder,
        ),
        semantics=semantics,
        roadmap_seed=roadmap_seed,
        max_candidates=max_candidates or DEFAULT_MAX_CANDIDATES,
        relax=relax,
        bound_seconds=bound,
        reference=None if reference is None else str(reference),
    )
    folder = Path(out) if out else Path("results") / "solve" / problem.name
    with OutputFolder(folder, SOLVE_OUTPUT) as tmp:  # a bad --out fails before the search
        with _progress(console, settings.search) as hooks:
            try:
                solution = solve(problem, settings, hooks, front_file)
            except SettingError as e:
                raise ProblemError(*e.worded(_option)) from None
        result = solution.result
        proof = dict(result.certificate or {})  # the exact strategy's certificate
        if strategy == "exact":
            _print_certificate(console, result)
        if solution.gaps is not None:
            proof["gaps"] = {k: g.to_json() for k, g in solution.gaps.items()}
        _write(tmp, solution, proof)
    if solution.relaxation is not None:
        for change in solution.relaxation.changes:
            console.print(f"relaxed: {change}", markup=False)
    console.print(_front_table(result, [ev.plan for ev in solution.evaluations]))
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
    if solution.quality is not None:
        console.print(
            f"quality against {solution.reference}: {solution.quality}",
            markup=False,
            soft_wrap=True,
        )
    if solution.gaps is not None:
        console.print(
            "proven gaps: " + "; ".join(f"{k} {g}" for k, g in solution.gaps.items()),
            markup=False,
            soft_wrap=True,
        )
    console.print(f"written to {folder}", markup=False)
    if solution.no_allocation is not None:
        errors.print(f"no feasible plan: {solution.no_allocation}", markup=False)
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


def _option(setting: str) -> str:
    """A setting as the command line spells it: `max_candidates` is --max-candidates."""
    return "--" + setting.replace("_", "-")


def _print_certificate(console: Console, result: SearchResult) -> None:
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


@contextmanager
def _progress(console: Console, settings: Settings) -> Iterator[Hooks]:
    """The hooks that show a solve: a progress bar over the generations (on a terminal),
    and each point of the exact strategy as it is found."""
    columns = (
        TextColumn("[bold]search"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
    )
    searched = settings.strategy in ("direct", "pool")  # generations to show
    with Progress(
        *columns, console=console, transient=True, disable=not (searched and console.is_terminal)
    ) as progress:
        task = progress.add_task("search", total=settings.generations, status="")

        def on_generation(s: GenerationStats, judged: object) -> None:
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

        def on_point(point: CertifiedPoint) -> None:
            f, i, t = point.vector
            state = "proven Pareto-optimal" if point.proven else "not proven (out of time)"
            console.print(
                f"point {f:.9f} idle {i:g} travel {t:g}: {state} ({point.seconds:.1f} s)",
                markup=False,
            )

        yield Hooks(generation=on_generation, point=on_point)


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


def _write(folder: Path, solution: Solution, proof: dict[str, object]) -> None:
    """Write every output file into `folder` (a fresh temporary folder swapped in later)."""
    problem, result, relaxation = solution.problem, solution.result, solution.relaxation
    evaluations = solution.evaluations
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
    pareto_figure(
        solution.found, feasible, folder / "pareto.png", title=f"{problem.name}: Pareto front"
    )
    best = next((ev for ev in evaluations if ev.plan is not None), None)
    if best is not None and best.plan is not None:
        plan_figures(best, solution.mission, folder, f"{problem.name}, plan 1")
    content = summary(problem, result)
    if solution.quality is not None:
        content["quality"] = {**solution.quality.to_json(), "reference": solution.reference}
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
