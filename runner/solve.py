"""`kanoa solve PROBLEM`: search the Pareto front and write it with plans and figures."""

from __future__ import annotations

import csv
import io
import json
import re
import shutil
import tempfile
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from kanoa.evaluate import Limits, evaluate
from kanoa.instances import Mission, expand_mission
from kanoa.language import parse_file
from kanoa.plan import Plan
from kanoa.plots import gantt_figure, pareto_figure
from kanoa.problem import Problem
from kanoa.search import Candidate, GenerationStats, SearchResult, Settings, search
from kanoa.semantics import Semantics, semantics_named
from kanoa.world import Distances, distances, needed_pairs

EXIT_NO_PLAN = 3
CSV_FIELDS = ("point", "failure_probability", "idle", "travel", "allocation", "orders", "plan")


def solve_command(
    problem_path: str,
    *,
    strategy: str,
    population: int | None,
    generations: int,
    seed: int,
    stall: int = 8,
    time_limit: float | None,
    semantics: str,
    out: str | None,
    allocations: int | None,
    orders: int,
    jobs: int,
    console: Console,
    errors: Console,
) -> int:
    problem = parse_file(problem_path)
    mission = expand_mission(problem)
    sem = semantics_named(semantics)
    table = distances(problem, needed_pairs(problem, mission.sites))
    c = problem.constraints
    settings = Settings(
        strategy=strategy,
        population=population or c.population or 32,
        generations=generations,
        stall=stall,
        seed=seed,
        time_limit=time_limit,
        allocations=allocations or c.allocations or 30,
        orders=orders,
        jobs=jobs,
    )
    result = _search_with_progress(problem, mission, table, sem, settings, console)
    plans = [_plan_of(problem, mission, table, sem, cand) for cand in result.front]
    folder = Path(out) if out else Path("results") / "solve" / problem.name
    _write(folder, problem, mission, result, plans)
    console.print(_front_table(result, plans))
    ref = result.reference_point
    console.print(
        f"hypervolume {result.hypervolume:.6f} (reference point failure {ref[0]:g}, "
        f"idle {ref[1]:g}, travel {ref[2]:g}); "
        f"{len(result.archive)} candidates, {sum(x.feasible for x in result.archive)} feasible; "
        f"cache hit rate {result.cache_hit_rate:.0%}; {result.seconds:.1f} s",
        markup=False,
    )
    if result.interrupted:
        console.print("interrupted: wrote the best front found so far", markup=False)
    console.print(f"written to {folder}", markup=False)
    if not result.front:
        errors.print(f"no feasible plan: {tightest(result)}", markup=False)
        return EXIT_NO_PLAN
    return 0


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
    problem: Problem, mission: Mission, table: Distances, sem: Semantics, cand: Candidate
) -> Plan | None:
    ev = evaluate(
        problem, mission, table, cand.allocation, cand.orders, sem, plan=True, limits=Limits()
    )
    return ev.plan


def tightest(result: SearchResult) -> str:
    """The failed constraint that came closest to holding, over every candidate tried."""
    best: tuple[float, str] | None = None
    for cand in result.archive:
        reason = cand.reason or ""
        m = re.search(
            r"time available (\d+) is too short \(the earliest schedule ends at (\d+)", reason
        )
        if m:
            gap = (int(m.group(2)) - int(m.group(1))) / max(int(m.group(1)), 1)
        else:
            m = re.search(
                r"max idle (\d+) is too small \(the earliest schedule idles (\d+)", reason
            )
            gap = (int(m.group(2)) - int(m.group(1))) / max(int(m.group(1)), 1) if m else 1e9
        if best is None or gap < best[0]:
            best = (gap, reason)
    if best is None:
        return "no candidate could be evaluated"
    return f"{best[1]} (the closest of {len(result.archive)} candidates)"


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


def _write(
    folder: Path, problem: Problem, mission: Mission, result: SearchResult, plans: list[Plan | None]
) -> None:
    """Write everything into a fresh folder, then move it into place: a reader never sees
    half a result, and an earlier result is replaced only by a complete one."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    (tmp / "plans").mkdir()
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(CSV_FIELDS)
    for k, (cand, plan) in enumerate(zip(result.front, plans, strict=True), 1):
        v = cand.vector
        assert v is not None
        name = f"plans/plan-{k}.json"
        if plan is not None:
            (tmp / name).write_text(json.dumps(plan.to_json(), indent=2) + "\n")
        writer.writerow(
            [
                k,
                repr(v[0]),
                f"{v[1]:g}",
                f"{v[2]:g}",
                _describe_allocation(cand),
                _describe_orders(cand),
                name if plan else "",
            ]
        )
    (tmp / "pareto.csv").write_text(buf.getvalue())
    feasible = [c.vector for c in result.archive if c.feasible and c.vector is not None]
    front = [c.vector for c in result.front if c.vector is not None]
    pareto_figure(front, feasible, tmp / "pareto.png", title=f"{problem.name}: Pareto front")
    best = next((p for p in plans if p is not None), None)
    if best is not None:
        gantt_figure(best, tmp / "gantt.png", set(mission.joint))
    summary = {
        "problem": problem.name,
        "front": [list(v) for v in front],
        "hypervolume": result.hypervolume,
        "reference_point": list(result.reference_point),
        "candidates": len(result.archive),
        "feasible": len(feasible),
        "cache_hit_rate": result.cache_hit_rate,
        "seconds": result.seconds,
        "interrupted": result.interrupted,
        "generations": len(result.generations),
    }
    (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if folder.exists():
        old = folder.with_name(f".{folder.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        folder.rename(old)
        tmp.rename(folder)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(folder)
