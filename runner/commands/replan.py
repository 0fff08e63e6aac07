"""`kanoa replan PROBLEM PLAN.json EVENTS.yaml`: plan the rest of a mission after events
(kanoa/replan.py), keeping what was done, and write the new plans."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from rich.console import Console
from rich.table import Table

from kanoa.evaluate import Limits, evaluate
from kanoa.exhaustive import DEFAULT_MAX_CANDIDATES
from kanoa.instances import expand_mission
from kanoa.plan import Objectives, Plan, PlanStep
from kanoa.problem import Pos, Problem, ProblemError
from kanoa.relax import CannotRelax, front_finder
from kanoa.relax import relax as relax_problem
from kanoa.replan import EVENTS, Event, ReplanError, merged, underway
from kanoa.search import Settings, search, sized_settings
from kanoa.semantics import KANOA, check_supported
from kanoa.world import distances, needed_pairs
from runner.commands.problem_file import read_problem
from runner.files import OutputFolder, OutputKind, read_input
from runner.yaml_file import read_yaml

EXIT_NO_PLAN = 3
REPLAN_OUTPUT = OutputKind(
    "kanoa replan", "replan.json", r"replan\.json|gantt\.png|plans(/plan-\d+\.json)?"
)
_KEYS = ("at", "robot", "instance", "event", "by")


def read_events(path: str) -> tuple[list[Event], list[Any]]:
    """The events file: a list of {at, robot, event, instance, by}, and each event's node (for
    errors found against the plan); one-line errors."""
    _, root = read_yaml(path, "events file")

    def fail(message: str, node: Any = None) -> ProblemError:
        pos = None
        if node is not None:
            pos = Pos(node.start_mark.line + 1, node.start_mark.column + 1, str(node.value)[:40])
        return ProblemError(message, path, pos)

    if not isinstance(root, yaml.SequenceNode) or not root.value:
        raise fail("expected a list of events ({at, robot, event, ...})", root)
    events = []
    for item in root.value:
        if not isinstance(item, yaml.MappingNode):
            raise fail("an event is a mapping {at, robot, event, ...}", item)
        fields: dict[str, Any] = {}
        nodes: dict[str, Any] = {}
        for key, value in item.value:
            name = str(key.value)
            if name not in _KEYS:
                raise fail(f"unknown key {name!r} (keys: {', '.join(_KEYS)})", key)
            if name in fields:
                raise fail(f"duplicate key {name!r}", key)
            fields[name] = yaml.safe_load(yaml.serialize(value)) if value is not None else None
            nodes[name] = value
        for name in ("at", "robot", "event"):
            if name not in fields:
                raise fail(f"the event has no {name!r}", item)
        kind = fields["event"]
        if kind not in EVENTS:
            raise fail(f"unknown event {kind!r} (events: {', '.join(EVENTS)})", nodes["event"])
        at = fields["at"]
        if not isinstance(at, int) or isinstance(at, bool) or at < 0:
            raise fail(f"'at' must be a time, a whole number >= 0, not {at!r}", nodes["at"])
        by = fields.get("by", 0)
        if kind == "delayed":
            if "by" not in fields:
                raise fail("a delayed event needs 'by'", item)
            if not isinstance(by, int) or isinstance(by, bool) or by < 0:
                raise fail(f"'by' must be a whole number >= 0, not {by!r}", nodes["by"])
        elif "by" in fields:
            raise fail(f"'by' belongs to delayed events, not {kind}", nodes["by"])
        if kind != "broken" and "instance" not in fields:
            raise fail(f"a {kind} event needs 'instance'", item)
        if kind == "broken" and "instance" in fields:
            raise fail("a broken event names no instance", nodes["instance"])
        events.append(
            Event(at, str(fields["robot"]), kind, _text(fields.get("instance")), int(by or 0))
        )
    return events, list(root.value)


def _text(x: Any) -> str | None:
    return None if x is None else str(x)


def read_plan(path: str, problem: Problem) -> Plan:
    text = read_input(path, "plan file")
    try:
        data = json.loads(text)
        plan = Plan.from_json(data)
    except (ValueError, KeyError, TypeError) as e:
        raise ProblemError(f"not a kanoa plan file ({e})", path) from None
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
    console: Console,
    errors: Console,
) -> int:
    problem = read_problem(problem_path, errors)
    check_supported(problem, KANOA)
    plan = read_plan(plan_path, problem)
    events, nodes = read_events(events_path)
    mission = expand_mission(problem)
    try:
        state = underway(problem, mission, plan, events)
    except ReplanError as e:
        where = None
        if e.index is not None:
            item = nodes[e.index]
            for key, value in item.value:
                if str(key.value) == e.key:
                    item = value
            where = Pos(item.start_mark.line + 1, item.start_mark.column + 1, "")
        raise ProblemError(str(e), events_path, where) from None
    folder = Path(out) if out else Path("results") / "replan" / problem.name
    rest = state.problem
    rest_mission = expand_mission(rest)
    table = distances(problem, needed_pairs(problem, mission.sites))
    relaxation = None
    with OutputFolder(folder, REPLAN_OUTPUT) as tmp:
        if rest_mission.instances:
            population, generations = sized_settings(rest, rest_mission)
            settings = Settings(seed=seed, population=population, generations=generations)
            front = _front(rest, rest_mission, table, settings)
            if not front and relax:
                try:
                    relaxation = relax_problem(
                        rest,
                        front_finder(table, KANOA, settings, DEFAULT_MAX_CANDIDATES),
                        drop_critical=relax == "drop-critical",
                    )
                except CannotRelax as e:
                    raise ProblemError(str(e), "--relax") from None
                rest, rest_mission = relaxation.problem, expand_mission(relaxation.problem)
                front = _front(rest, rest_mission, table, settings)
            news = [
                evaluate(
                    rest,
                    rest_mission,
                    table,
                    c.allocation,
                    c.orders,
                    KANOA,
                    plan=True,
                    limits=Limits(),
                ).plan
                for c in front
            ]
        else:
            news = [None]
        (tmp / "plans").mkdir()
        written = []
        for k, new in enumerate(news, 1):
            body = merged(state, new)
            failure = _failure(body, problem, state.time)
            content = {
                "format": "kanoa-plan/1",
                "problem": problem.name,
                "semantics": "kanoa",
                "feasible": True,
                "objectives": {
                    "failure_probability": failure,
                    "idle": _idle(body),
                    "travel": _travel(body, problem, table),
                },
                **body,
            }
            (tmp / "plans" / f"plan-{k}.json").write_text(json.dumps(content, indent=2) + "\n")
            written.append(content)
        summary = {
            "replanned_at": state.time,
            "broken": sorted(state.broken),
            "done": sorted(rest.done),
            "left": [i.id for i in rest_mission.instances],
            "plans": len(written) if news else 0,
        }
        if relaxation is not None:
            summary["relaxation"] = [c.to_json() for c in relaxation.changes]
        (tmp / "replan.json").write_text(json.dumps(summary, indent=2) + "\n")
        if written:
            _gantt(written[0], mission, tmp / "gantt.png", state.time)
    for change in relaxation.changes if relaxation is not None else ():
        console.print(f"relaxed: {change}", markup=False)
    console.print(_table(written), markup=False)
    console.print(
        f"replanned at {state.time}: {len(rest.done)} instances done, "
        f"{len(rest_mission.instances)} planned again; written to {folder}",
        markup=False,
    )
    if rest_mission.instances and not news:
        errors.print("no feasible plan for the rest of the mission", markup=False)
        return EXIT_NO_PLAN
    return 0


def _front(problem: Problem, mission: Any, table: Any, settings: Settings) -> list[Any]:
    try:
        return list(search(problem, mission, table, KANOA, settings).front)
    except ProblemError:  # the rules leave the rest no allocation
        return []


def _gantt(plan: dict[str, Any], mission: Any, path: Path, since: int) -> None:
    """The first replanned plan as a Gantt chart (a failed attempt drawn as the step it was)."""
    from kanoa.plots import gantt_figure

    fields = ("instance", "type", "location", "depart", "arrive", "start", "end")
    o = plan["objectives"]
    drawn = Plan(
        plan["problem"],
        "kanoa",
        Objectives(o["failure_probability"], o["idle"], o["travel"]),
        tuple(
            (r, tuple(PlanStep(**{k: s[k] for k in fields}) for s in steps))
            for r, steps in plan["robots"].items()
        ),
    )
    windows = {i.id: i.window for i in mission.instances if i.window}
    title = (
        f"{plan['problem']}, replanned at {since}: still to come fails with "
        f"{o['failure_probability']:.4f}; idle {o['idle']:g}, travel {o['travel']:g}"
    )
    gantt_figure(drawn, path, set(mission.joint), title, windows=windows)


def _failure(body: dict[str, Any], problem: Problem, since: int) -> float:
    """Of the steps still to come (starting at the replanning time or later): spec §5."""
    success = 1.0
    for r, steps in body["robots"].items():
        skills = problem.robot[r].skills
        for s in steps:
            if s["start"] >= since and not s.get("failed"):
                success *= skills[s["type"]].success
    return 1.0 - success


def _idle(body: dict[str, Any]) -> int:
    return sum(s["start"] - s["arrive"] for steps in body["robots"].values() for s in steps)


def _travel(body: dict[str, Any], problem: Problem, table: Any) -> float:
    total = 0.0
    for r, steps in body["robots"].items():
        here = problem.robot[r].start
        for s in steps:
            total += table(here, s["location"])
            here = s["location"]
    return total


def _table(plans: list[dict[str, Any]]) -> Table:
    t = Table(title="Replanned", title_justify="left")
    for col in ("plan", "failure probability (still to come)", "idle", "travel"):
        t.add_column(col, justify="right")
    for k, p in enumerate(plans, 1):
        o = p["objectives"]
        t.add_row(str(k), f"{o['failure_probability']:.9f}", f"{o['idle']:g}", f"{o['travel']:g}")
    return t
