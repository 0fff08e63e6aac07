"""`kanoa replan PROBLEM PLAN.json EVENTS.yaml`: plan the rest of a mission after events
(kanoa/pipeline/replanning.py), keeping what was done, and write the new plans."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from kanoa.model import Problem, ProblemError, distances, expand_mission, needed_pairs
from kanoa.pipeline import (
    CannotRelax,
    ReplanError,
    check_plan,
    failed_attempts,
    replan,
    replanned_steps,
)
from kanoa.schedule import KANOA, PLAN_FORMAT, Plan, check_supported
from kanoa.search import Settings, sized_settings
from runner.files import OutputFolder, OutputKind, read_input
from runner.files.events import event_node, read_events
from runner.files.problem_file import read_problem

EXIT_NO_PLAN = 3
REPLAN_OUTPUT = OutputKind(
    "kanoa replan", "replan.json", r"replan\.json|gantt\.png|plans(/plan-\d+\.json)?"
)


def read_plan(path: str, problem: Problem) -> Plan:
    text = read_input(path, "plan file")
    try:
        data = json.loads(text)
        plan = Plan.from_json(data)
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise ProblemError(f"not a kanoa plan file ({e})", path) from None
    except RecursionError:  # JSON nested thousands deep: no plan is
        raise ProblemError("not a kanoa plan file (nested too deeply to read)", path) from None
    if data.get("format") != PLAN_FORMAT:
        raise ProblemError(
            f"not a kanoa plan file (format {data.get('format')!r}, expected {PLAN_FORMAT!r})",
            path,
        )
    if data.get("problem") != problem.name:
        raise ProblemError(
            f"the plan is of problem {data.get('problem')!r}, not {problem.name!r}", path
        )
    return plan


def replan_command(
    problem_path: str,
    plan_path: str,
    events_path: str,
    *,
    out: str | None,
    seed: int,
    relax: str | None = None,
    roadmap_seed: int = 1,
    console: Console,
    errors: Console,
) -> int:
    problem = read_problem(problem_path, errors)
    check_supported(problem, KANOA)
    plan = read_plan(plan_path, problem)
    events, nodes = read_events(events_path)
    mission = expand_mission(problem)
    folder = Path(out) if out else Path("results") / "replan" / problem.name
    table = distances(problem, needed_pairs(problem, mission.sites), seed=roadmap_seed)
    try:
        check_plan(problem, mission, table, plan)
    except ReplanError as e:
        raise ProblemError(f"not a plan of the problem: {e}", plan_path) from None

    def sized(rest: Problem, rest_mission: Any) -> Settings:
        population, generations = sized_settings(rest, rest_mission)
        return Settings(seed=seed, population=population, generations=generations)

    try:
        done = replan(problem, mission, table, plan, events, sized, relax=relax)
    except ReplanError as e:
        raise ProblemError(str(e), events_path, event_node(nodes, e.index, e.key)) from None
    except CannotRelax as e:
        raise ProblemError(str(e), "--relax") from None
    state = done.underway
    with OutputFolder(folder, REPLAN_OUTPUT) as tmp:
        (tmp / "plans").mkdir()
        for k, content in enumerate(done.plans, 1):
            (tmp / "plans" / f"plan-{k}.json").write_text(json.dumps(content, indent=2) + "\n")
        summary = {
            "replanned_at": state.time,
            "broken": sorted(state.broken),
            "done": sorted(state.problem.done),
            "left": list(done.left),
            "plans": len(done.plans),
        }
        if done.relaxation is not None:
            summary["relaxation"] = [c.to_json() for c in done.relaxation.changes]
        (tmp / "replan.json").write_text(json.dumps(summary, indent=2) + "\n")
        if done.plans:
            _gantt(done.plans[0], mission, tmp / "gantt.png", state.time)
    for change in done.relaxation.changes if done.relaxation is not None else ():
        console.print(f"relaxed: {change}", markup=False)
    console.print(_table(list(done.plans)), markup=False)
    console.print(
        f"replanned at {state.time}: {len(state.problem.done)} instances done or under way, "
        f"{len(done.left)} planned again; written to {folder}",
        markup=False,
    )
    if not done.plans:
        errors.print("no feasible plan for the rest of the mission", markup=False)
        return EXIT_NO_PLAN
    return 0


def _gantt(plan: dict[str, Any], mission: Any, path: Path, since: int) -> None:
    """The first replanned plan as a Gantt chart (a failed attempt drawn as the step it was)."""
    from kanoa.pipeline import gantt_figure

    o = plan["objectives"]
    drawn = replanned_steps(plan)
    windows = {i.id: i.window for i in mission.instances if i.window}
    title = (
        f"{plan['problem']}, replanned at {since}: still to come fails with "
        f"{o['failure_probability']:.4f}; idle {o['idle']:g}, travel {o['travel']:g}"
    )
    gantt_figure(
        drawn,
        path,
        set(mission.joint),
        title,
        windows=windows,
        failed=failed_attempts(plan),
        replanned_at=since,
    )


def _table(plans: list[dict[str, Any]]) -> Table:
    t = Table(title="Replanned", title_justify="left")
    for col in ("plan", "failure probability (still to come)", "idle", "travel"):
        t.add_column(col, justify="right")
    for k, p in enumerate(plans, 1):
        o = p["objectives"]
        t.add_row(str(k), f"{o['failure_probability']:.9f}", f"{o['idle']:g}", f"{o['travel']:g}")
    return t
