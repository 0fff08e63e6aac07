"""Looking into a recording: its events as tables (--list), one model written out for Storm
(--model HASH --extract DIR), a front plan as a Gantt chart (--plan N)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.table import Table
from rich.text import Text

from kanoa.mdp import PROPERTIES_TEXT
from kanoa.pipeline import failed_attempts, replanned_steps
from kanoa.schedule import Plan
from runner.files import replacing
from runner.record import Run, making_folders
from runner.replay.compare import ReplayError, add_text_row

# ---- --list


def _seconds(value: Any) -> str:
    return "-" if value is None else f"{value:.3f}"


def _objectives_text(o: Mapping[str, Any] | None) -> str:
    if not o:
        return "-"
    return f"{o['failure_probability']:.6f}, {o['idle']:g}, {o['travel']:g}"


def event_tables(run: Run) -> Iterator[Table]:
    """The run's events: /run summary, generations, stage timings, errors and topic counts."""
    summary = Table(title=Text(f"Run {run.path.name}"), title_justify="left", show_header=False)
    summary.add_column("field")
    summary.add_column("value", overflow="fold")
    info = run["/run"][0] if run["/run"] else {}
    usage = run["/usage"][0] if run["/usage"] else {}
    front = run["/front"][0] if run["/front"] else None
    for field, value in (
        ("status", run.status or "-"),
        ("sweep", info.get("sweep", "-")),
        ("variant", info.get("variant", "-")),
        ("seed", info.get("seed", "-")),
        ("code version", info.get("code_version", "-")),
        ("commit", info.get("git_commit") or "-"),
        ("host", info.get("host", "-")),
        ("started", info.get("started", "-")),
        ("front", "-" if front is None else f"{len(front['points'])} points"),
        ("cpu seconds", _seconds(usage.get("cpu_seconds"))),
        ("peak memory MB", _seconds(usage.get("peak_memory_mb"))),
    ):
        add_text_row(summary, field, str(value))
    yield summary

    generations = Table(title="Generations", title_justify="left")
    for column in ("generation", "evaluations", "feasible", "front", "hypervolume"):
        generations.add_column(column, justify="right")
    generations.add_column("best: failure, idle, travel", no_wrap=True)
    generations.add_column("seconds", justify="right")
    for g in run["/generation"]:
        add_text_row(
            generations,
            str(g["generation"]),
            str(g["evaluations"]),
            str(g["feasible"]),
            str(g["front_size"]),
            f"{g['hypervolume']:.6f}",
            _objectives_text(g["best"]),
            _seconds(g["seconds"]),
        )
    yield generations

    for message in run["/replan"]:
        yield replan_events_table(message, front)

    timing = Table(title="Timing", title_justify="left")
    timing.add_column("stage")
    timing.add_column("seconds", justify="right")
    for t in run["/timing"]:
        add_text_row(timing, str(t["stage"]), _seconds(t["seconds"]))
    yield timing

    if run["/error"]:
        errors = Table(title="Errors", title_justify="left")
        for column in ("stage", "kind", "message"):
            errors.add_column(column, overflow="fold")
        for e in run["/error"]:
            add_text_row(errors, str(e["stage"]), str(e["kind"]), str(e["message"]))
        yield errors

    topics = Table(title="Topics", title_justify="left")
    topics.add_column("topic")
    topics.add_column("messages", justify="right")
    for topic, count in run.counts().items():
        add_text_row(topics, topic, str(count))
    yield topics


def replan_events_table(message: Mapping[str, Any], front: Mapping[str, Any] | None) -> Table:
    """The plan the variant's events happened to, the events, and the replanned front."""
    from runner.report.replanning import event_text, relaxed_text

    point = message["point"]
    points = front["points"] if front else []
    plan = points[point]["objectives"] if point < len(points) else None
    table = Table(title="Replanning after events", title_justify="left", show_header=False)
    table.add_column("field")
    table.add_column("value", overflow="fold")
    add_text_row(table, "plan", f"front point {point}: {_objectives_text(plan)}")
    for e in message["events"]:
        add_text_row(table, "event", event_text(e))
    if "reason" in message:
        add_text_row(table, "not replanned", str(message["reason"]))
        return table
    add_text_row(table, "replanned at", str(message["time"]))
    add_text_row(table, "broken", ", ".join(message["broken"]) or "-")
    add_text_row(table, "done", f"{len(message['done'])} instances")
    add_text_row(table, "planned again", f"{len(message['left'])} instances")
    for c in message.get("relaxation", ()):
        add_text_row(table, "relaxed", relaxed_text(c))
    plans = message["plans"]
    if not plans:
        add_text_row(table, "replanned", "no plan for the rest of the mission")
    for k, p in enumerate(plans):
        add_text_row(table, f"replanned {k}", _objectives_text(p["objectives"]))
    add_text_row(table, "seconds", _seconds(message.get("seconds")))
    return table


# ---- --model HASH --extract DIR


def find_model(run: Run, prefix: str) -> Mapping[str, Any]:
    """The one logged model whose hash starts with `prefix`."""
    wanted = prefix.strip().lower()
    found = {m["hash"]: m for m in run["/model"] if wanted and m["hash"].startswith(wanted)}
    if len(found) != 1:
        raise ReplayError(
            run.path,
            f"--model {prefix!r}: {len(found)} of the {len(run['/model'])} logged models match"
            + (" (give more digits)" if found else ""),
        )
    return next(iter(found.values()))


@dataclass(frozen=True)
class Extracted:
    prism: Path
    props: Path
    kept: tuple[Path, ...]  # already there with this very content: left as they were


def _must_write(path: Path, data: bytes) -> bool:
    """Whether `path` is to be written (False: it holds `data` already); ReplayError when it
    holds anything else, which is not ours to replace."""
    if path.is_dir():
        raise ReplayError(path, "is a folder; give another --extract DIR")
    if path.is_symlink() and not path.exists():
        raise ReplayError(path, "is a broken symbolic link; give another --extract DIR")
    if not path.exists():
        return True
    if path.stat().st_size == len(data) and path.read_bytes() == data:
        return False
    raise ReplayError(path, "exists with other content; give another --extract DIR")


def extract_model(model: Mapping[str, Any], folder: Path) -> Extracted:
    """Write FOLDER/<hash>.prism (the model) and FOLDER/<hash>.props (its properties). A file
    that holds what would be written is left as it is; another file of either name is refused
    before anything is written, and a failed write leaves neither file nor new folder."""
    if folder.exists() and not folder.is_dir():
        raise ReplayError(folder, "is a file, not a folder; give a folder to --extract")
    files = {
        folder / f"{model['hash']}.prism": str(model["text"]).encode(),
        folder / f"{model['hash']}.props": PROPERTIES_TEXT.encode(),
    }
    todo = {path: data for path, data in files.items() if _must_write(path, data)}
    written: list[Path] = []
    with making_folders(folder, folder):
        try:
            for path, data in todo.items():
                with replacing(path) as tmp:
                    tmp.write_bytes(data)
                written.append(path)
        except OSError as e:
            for done in written:  # both or neither
                done.unlink(missing_ok=True)
            why = e.strerror or e
            raise ReplayError(folder, f"cannot write {path.name} in it: {why}") from None
    prism, props = files
    return Extracted(prism, props, tuple(p for p in files if p not in todo))


# ---- --plan N


def joint_instances(plan: Plan) -> set[str]:
    """Instances done by more than one robot: the joint tasks the chart highlights."""
    seen: dict[str, set[str]] = {}
    for robot, steps in plan.robots:
        for s in steps:  # a replanned plan may list an instance twice: a failed attempt first
            seen.setdefault(s.instance, set()).add(robot)
    return {i for i, robots in seen.items() if len(robots) > 1}


def replanned_plan(run: Run, n: int) -> tuple[Plan, dict[str, Any]]:
    """Plan n of the front replanned after the variant's events (/replan), and what the chart
    marks on it (its failed attempts, the replanning time)."""
    logged = run["/replan"]
    plans = logged[0].get("plans", []) if logged else []
    if not 0 <= n < len(plans):
        if not logged:
            where = "no /replan message (the variant names no events)"
        elif "reason" in logged[0]:
            where = f"nothing was replanned ({logged[0]['reason']})"
        else:
            where = "the replanned front has " + (
                f"points 0 to {len(plans) - 1}" if plans else "no points"
            )
        raise ReplayError(run.path, f"--plan {n} --replanned: {where}")
    marks = {"failed": failed_attempts(plans[n]), "replanned_at": plans[n]["replanned_at"]}
    return replanned_steps(plans[n]), marks


def front_plan(run: Run, n: int) -> Plan:
    front = run["/front"]
    points = front[0]["points"] if front else []
    if not 0 <= n < len(points):
        have = f"points 0 to {len(points) - 1}" if points else "no points"
        where = "the logged front has " + have if front else "no /front message (no front logged)"
        raise ReplayError(run.path, f"--plan {n}: {where}")
    plan = points[n].get("plan")
    if plan is None:
        raise ReplayError(run.path, f"--plan {n}: front point {n} has no plan")
    return Plan.from_json(plan)


PLAN_SOFTWARE = "kanoa replay --plan"  # the PNG text that marks a chart --plan drew


def drawn_by_replay(path: Path) -> bool:
    """Whether `path` is a PNG that --plan drew (its "Software" text says so)."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            text = getattr(image, "text", {})  # PNG text chunks; other formats have none
            return image.format == "PNG" and text.get("Software") == PLAN_SOFTWARE
    except Exception:  # Pillow raises many kinds for what is not a sound image: not ours
        return False


def check_plan_out(out: Path) -> None:
    """ReplayError unless --plan may write `out`: a name ending in .png that is no folder or
    link, and either new or a chart --plan drew before (never anyone else's file)."""
    if out.is_symlink():
        raise ReplayError(out, "is a symbolic link; give another --out")
    if out.is_dir():
        raise ReplayError(out, "is a folder; give a file name ending in .png")
    if out.suffix.lower() != ".png":
        raise ReplayError(out, "--plan draws a PNG; give a file name ending in .png")
    if out.exists() and not drawn_by_replay(out):
        raise ReplayError(out, "exists and was not written by kanoa replay; give another --out")


def recorded_windows(run: Run, plan: Plan) -> dict[str, tuple[int, int]]:
    """The time windows of the plan's instances, from the run's /problem message (an
    instance's id starts with its mission task's name, which holds no '/')."""
    logged = run["/problem"]
    mission = logged[0]["problem"]["mission"] if logged else []
    by_task = {m["name"]: tuple(m["window"]) for m in mission if m.get("window")}
    return {
        s.instance: by_task[s.instance.split("/")[0]]
        for _, steps in plan.robots
        for s in steps
        if s.instance.split("/")[0] in by_task
    }


def draw_plan(
    plan: Plan,
    out: Path,
    title: str,
    windows: dict[str, tuple[int, int]] | None = None,
    marks: Mapping[str, Any] | None = None,
) -> Path:
    """The plan as a Gantt chart PNG at `out` (once check_plan_out allows it), written beside
    it and renamed into place, marked as drawn by --plan; nothing is left when it fails."""
    from kanoa.pipeline import gantt_figure

    check_plan_out(out)
    with making_folders(out.parent, out):
        try:
            # The temporary file is made before drawing: a folder that cannot be written is
            # found before the work.
            with replacing(out) as tmp:
                metadata = {"Software": PLAN_SOFTWARE, "Title": title}
                gantt_figure(
                    plan,
                    tmp,
                    joint_instances(plan),
                    title,
                    windows=windows,
                    metadata=metadata,
                    **(marks or {}),
                )
        except OSError as e:
            raise ReplayError(out, f"cannot write in {out.parent}: {e.strerror or e}") from None
    return out


def plan_table(plan: Plan) -> Table:
    o = plan.objectives
    table = Table(
        title=Text(
            f"{plan.problem} ({plan.semantics}): failure probability "
            f"{o.failure_probability:.9f}, idle {o.idle:g}, travel {o.travel:g}"
        ),
        title_justify="left",
    )
    for column in ("robot", "instance", "type", "location"):
        table.add_column(column)
    for column in ("depart", "arrive", "start", "end"):
        table.add_column(column, justify="right")
    for robot, steps in plan.robots:
        for s in steps:
            add_text_row(
                table,
                robot,
                s.instance,
                s.type,
                s.location,
                str(s.depart),
                str(s.arrive),
                str(s.start),
                str(s.end),
            )
    return table
