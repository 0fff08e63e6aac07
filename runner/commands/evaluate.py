"""`kanoa evaluate PROBLEM ORDERS.yaml`: check one plan a user wrote, write its plan and models."""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from kanoa.mdp import DEFAULT_BUILDER, PROPERTIES_TEXT, Evaluation, evaluate
from kanoa.model import Mission, distances, expand_mission, needed_pairs
from kanoa.pipeline import plan_figures
from kanoa.schedule import check_supported, semantics_named
from runner.files import OutputFolder, OutputKind
from runner.files.orders_file import read_orders
from runner.files.problem_file import read_problem

EXIT_INFEASIBLE = 3
# evaluation.json marks a folder as an earlier result, which a new run may replace whole.
EVALUATE_OUTPUT = OutputKind(
    "kanoa evaluate",
    "evaluation.json",
    r"evaluation\.json|plan\.json|gantt\.png|end-time\.png|cluster-\d+\.(prism|props)",
)


def evaluate_command(
    problem_path: str,
    orders_path: str,
    *,
    semantics: str,
    out: str | None,
    reduced: bool,
    builder: str = DEFAULT_BUILDER,
    roadmap_seed: int = 1,
    console: Console,
    errors: Console,
) -> int:
    problem = read_problem(problem_path, errors)
    mission = expand_mission(problem)
    sem = semantics_named(semantics)
    check_supported(problem, sem)
    allocation, orders = read_orders(orders_path, problem, mission, sem)
    table = distances(problem, needed_pairs(problem, mission.sites), seed=roadmap_seed)
    folder = (
        Path(out)
        if out
        else Path("results") / "evaluate" / f"{problem.name}-{Path(orders_path).stem}"
    )
    # A bad --out fails here, before any model is checked.
    with OutputFolder(folder, EVALUATE_OUTPUT) as tmp:
        result = evaluate(
            problem,
            mission,
            table,
            allocation,
            orders,
            sem,
            reduced=reduced,
            plan=True,
            builder=builder,
        )
        _write(tmp, result, problem_path, orders_path, semantics, mission)
    console.print(_table(result))
    if result.status != "ok":
        errors.print(f"error: the model checker stopped: {result.reason}", markup=False)
        return EXIT_INFEASIBLE
    if not result.feasible:
        errors.print(f"infeasible: {result.reason}", markup=False)
        console.print(f"cluster models written to {folder}", markup=False)
        return EXIT_INFEASIBLE
    o = result.objectives
    assert o is not None
    console.print(
        f"feasible: failure probability {o.failure_probability:.9f}, idle {o.idle:g}, "
        f"travel {o.travel:g}",
        markup=False,
    )
    console.print(f"plan and cluster models written to {folder}", markup=False)
    return 0


def _table(result: Evaluation) -> Table:
    t = Table(title="Clusters", title_justify="left")
    for col in (
        "cluster",
        "robots",
        "states",
        "transitions",
        "build+check ms",
        "feasible",
        "success",
        "idle",
        "travel",
    ):
        t.add_column(col, justify="left" if col == "robots" else "right")
    for k, c in enumerate(result.clusters, 1):
        r = c.result
        t.add_row(
            str(k),
            ", ".join(c.cluster.robots),
            str(r.states),
            str(r.transitions),
            f"{(r.build_time + r.check_time) * 1e3:.1f}",
            "yes" if r.is_feasible else ("limit" if r.status != "ok" else "no"),
            f"{r.success:.9f}",
            "" if r.idle is None else f"{r.idle:g}",
            "" if r.travel is None else f"{r.travel:g}",
        )
    return t


def _write(
    folder: Path,
    result: Evaluation,
    problem_path: str,
    orders_path: str,
    semantics: str,
    mission: Mission,
) -> None:
    """Write every output file into `folder` (a fresh temporary folder swapped in later)."""
    for k, c in enumerate(result.clusters, 1):
        (folder / f"cluster-{k}.prism").write_text(c.model.text)
        (folder / f"cluster-{k}.props").write_text(PROPERTIES_TEXT)
    if result.plan is not None:
        (folder / "plan.json").write_text(json.dumps(result.plan.to_json(), indent=2) + "\n")
        plan_figures(result, mission, folder, result.plan.problem)
    verdict = {
        "problem": problem_path,
        "orders": orders_path,
        "semantics": semantics,
        "status": result.status,
        "feasible": result.feasible,
        "reason": result.reason,
        # as plan.json rounds them
        "objectives": None if result.plan is None else result.plan.to_json()["objectives"],
        "clusters": [
            {"robots": list(c.cluster.robots), "model": f"cluster-{k}.prism"}
            for k, c in enumerate(result.clusters, 1)
        ],
    }
    (folder / "evaluation.json").write_text(json.dumps(verdict, indent=2) + "\n")
