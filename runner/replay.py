"""`kanoa replay FILE`: check a logged run against the code as it is now.

Two checks, each a list of `Difference`s (what, where, logged value, value now):

- re-check: every logged /model text is checked again with Storm under the search's limits and
  compared with the logged status, sizes and values; its hash is recomputed from the text.
- re-run: the variant is rebuilt from the file (problem from /problem, parameters and seed from
  /run) and its pipeline run again in this process; every /evaluation is compared by index,
  the set of /model hashes and the /front points too. A file that was not finished (aborted or
  recovered) holds a prefix of the run: the re-run stops once it has made the logged
  evaluations, and only that prefix is compared.

Other modes: `--list` (the run's events as tables), `--model HASH --extract DIR` (a model and
its properties as files for the Storm command line) and `--plan N` (a front point's plan as a
Gantt chart). Bad input (a missing, foreign or truncated file, an MCAP file that is not a
kanoa recording, a bad argument, an output it must not or cannot write) is one line on stderr
and exit 2, with nothing written; a difference exits 1. No mode overwrites a file it did not
write: --extract leaves files of the same content as they are and refuses others, --plan draws
over a chart only when an earlier --plan drew it (marked in the PNG's text metadata).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from kanoa.check import PROPERTIES_TEXT, check_cluster
from kanoa.evaluate import Limits, model_hash
from kanoa.plan import Plan
from runner.arguments import EXIT_BAD_INPUT
from runner.files import replacing
from runner.record import RecordError, Run, making_folders, problem_from_json, read_recording
from runner.sweep import Variant, settings_of

EXIT_DIFFERENCES = 1

# Probabilities were clamped to [0, 1] when logged (record.model_message) and went through JSON:
# equal within this much.
TOLERANCE = 1e-9
MODEL_FIELDS = (
    "status",
    "states",
    "transitions",
    "choices",
    "feasible",
    "success",
    "idle",
    "travel",
)
SEARCH_LIMITS = Limits()  # what the search checks models under (Settings.limits default)

Messages = Mapping[str, Sequence[Mapping[str, Any]]]


class ReplayError(Exception):
    """A file that cannot be replayed, or a bad argument: one line naming the file."""

    def __init__(self, path: Path | str, message: str) -> None:
        self.path = Path(path)
        self.message = " ".join(message.split())
        super().__init__(f"{self.path}: {self.message}")


@dataclass(frozen=True)
class Difference:
    what: str  # the kind of difference: "model value", "evaluation", ...
    where: str  # topic, index and field: "/evaluation[3].objectives.idle"
    logged: str
    now: str


@dataclass(frozen=True)
class ReplayReport:
    differences: tuple[Difference, ...]
    models: int  # models re-checked
    evaluations: int  # logged evaluations compared with the re-run
    rerun: bool  # whether the search was re-run
    prefix: bool  # whether the file held only a prefix of the run
    notes: tuple[str, ...] = ()

    @property
    def summary(self) -> str:
        counted = f"{self.models} models re-checked, {self.evaluations} evaluations compared"
        if not self.rerun:
            counted += " (models only, no re-run)"
        elif self.prefix:
            counted += " (the logged prefix of the run)"
        n = len(self.differences)
        return f"{counted}: " + ("no differences" if n == 0 else f"{n} difference{'s' * (n > 1)}")


# ---- comparing values


def _show(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, float):
        return repr(value)  # every digit: a difference may sit in the last one
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(", ", ": "))


def _same(logged: Any, now: Any) -> bool:
    """JSON values equal, numbers within TOLERANCE (booleans are not numbers)."""
    if isinstance(logged, bool) or isinstance(now, bool):
        return logged is now
    if isinstance(logged, int | float) and isinstance(now, int | float):
        return math.isclose(logged, now, rel_tol=1e-12, abs_tol=TOLERANCE)
    if isinstance(logged, list) and isinstance(now, list):
        return len(logged) == len(now) and all(
            _same(a, b) for a, b in zip(logged, now, strict=True)
        )
    if isinstance(logged, dict) and isinstance(now, dict):
        return logged.keys() == now.keys() and all(_same(logged[k], now[k]) for k in logged)
    return bool(logged == now)


def _compare(what: str, where: str, logged: Any, now: Any) -> list[Difference]:
    return [] if _same(logged, now) else [Difference(what, where, _show(logged), _show(now))]


def _compare_objectives(what: str, where: str, logged: Any, now: Any) -> list[Difference]:
    """Objective by objective when both are there, so the table names the one that moved."""
    if isinstance(logged, dict) and isinstance(now, dict) and logged.keys() == now.keys():
        return [d for k in logged for d in _compare(what, f"{where}.{k}", logged[k], now[k])]
    return _compare(what, where, logged, now)


def _plain(message: Mapping[str, Any]) -> dict[str, Any]:
    """A message as a reader decodes it (tuples as lists, ...), to compare like with like."""
    return json.loads(json.dumps(message))


# ---- re-checking the logged models


def recheck_model(message: Mapping[str, Any], limits: Limits = SEARCH_LIMITS) -> list[Difference]:
    """Check a logged /model text again with Storm; its differences from what was logged."""
    logged_hash = str(message["hash"])
    where = f"/model[{logged_hash}]"
    text = message["text"]
    differences = _compare("model hash", f"{where}.hash", logged_hash, model_hash(text))
    r = check_cluster(
        text,
        state_bound=message.get("state_bound"),
        max_states=limits.max_states,
        time_limit=limits.time_limit,
    )
    now = {
        "status": r.status,
        "states": r.states,
        "transitions": r.transitions,
        "choices": r.choices,
        "feasible": min(max(r.feasible, 0.0), 1.0),  # clamped as record.model_message does
        "success": min(max(r.success, 0.0), 1.0),
        "idle": r.idle if r.idle is None or math.isfinite(r.idle) else None,
        "travel": r.travel if r.travel is None or math.isfinite(r.travel) else None,
    }
    for name in MODEL_FIELDS:
        if name in message:  # older files may lack the optional values
            differences += _compare("model value", f"{where}.{name}", message[name], now[name])
    return differences


def recheck_models(messages: Messages, limits: Limits = SEARCH_LIMITS) -> list[Difference]:
    return [d for m in messages.get("/model", ()) for d in recheck_model(m, limits)]


# ---- re-running the variant


def _one(run: Run, topic: str) -> Mapping[str, Any]:
    found = run[topic]
    if not found:
        raise ReplayError(run.path, f"no {topic} message: the run cannot be rebuilt")
    return found[0]


def variant_of(run: Run) -> Variant:
    """The variant a file records: its problem from /problem, parameters and seed from /run."""
    info = _one(run, "/run")
    logged = _one(run, "/problem")
    try:
        params = info["params"]
        search = params["search"]
        seed = int(info["seed"])
        file = str(logged.get("file", "<recorded>"))
        limits = params.get("limits") or {}
        return Variant(
            name=str(info["variant"]),
            problem=problem_from_json(logged["problem"], file),
            params=params,
            seed=seed,
            settings=settings_of(search, seed),
            semantics=str(search["semantics"]),
            time_limit=limits.get("time"),
            memory_limit_mb=limits.get("memory"),
            problem_file=file,
        )
    except (KeyError, TypeError, ValueError) as e:
        raise ReplayError(
            run.path, f"malformed /run or /problem message ({type(e).__name__}: {e})"
        ) from None


def replayable(variant: Variant, generations_logged: int, prefix: bool) -> tuple[Variant, str]:
    """The variant to re-run, and a note when it had to change: a search time limit stops at
    a moment, not at a generation, so the re-run runs the logged generations instead."""
    s = variant.settings
    if s.time_limit is None:
        return variant, ""
    generations = s.generations if prefix else max(generations_logged, 1)
    note = f"search time limit of {s.time_limit:g} s: re-run " + (
        "until the logged evaluations" if prefix else f"for the {generations} logged generations"
    )
    return replace(variant, settings=replace(s, time_limit=None, generations=generations)), note


class _PrefixReached(BaseException):
    """Raised through the search once the re-run has made every logged evaluation (a
    BaseException, so that no handler of the pipeline takes it for a failure)."""


@dataclass(frozen=True)
class Rerun:
    messages: tuple[tuple[str, dict[str, Any]], ...]  # in the order the pipeline made them
    error: str | None  # what stopped the pipeline, if it failed


def rerun(variant: Variant, stop_at: int | None = None) -> Rerun:
    """Run the variant's pipeline in this process; with `stop_at`, stop once it is about to
    make evaluation `stop_at` (every model of the evaluations before it is made by then)."""
    from runner.execute import pipeline  # the pipeline pulls in the search (pymoo)

    made: list[tuple[str, dict[str, Any]]] = []

    def emit(topic: str, message: dict[str, Any]) -> None:
        if stop_at is not None and topic == "/evaluation" and message["index"] >= stop_at:
            raise _PrefixReached
        made.append((topic, _plain(message)))

    try:
        pipeline(variant, emit)
    except _PrefixReached:
        pass
    except Exception as e:  # the re-run failing is a finding, reported as a difference
        return Rerun(tuple(made), f"{type(e).__name__}: {e}".splitlines()[0])
    if any(m.get("interrupted") for t, m in made if t == "/front"):
        raise KeyboardInterrupt  # the search took Ctrl-C as its stop: the user's, not a finding
    return Rerun(tuple(made), None)


def _ranges(indices: Sequence[int]) -> str:
    """3, 4, 5, 9 -> '3..5, 9'."""
    parts: list[str] = []
    for i in sorted(indices):
        if parts and parts[-1].split("..")[-1] == str(i - 1):
            parts[-1] = f"{parts[-1].split('..')[0]}..{i}"
        else:
            parts.append(str(i))
    return ", ".join(parts)


def compare_rerun(logged: Messages, now: Rerun, *, prefix: bool) -> list[Difference]:
    """The differences between a logged run and its re-run: every logged /evaluation by index
    (feasible, objectives, models, orders), the /model hashes, the /front points and a failure.
    With `prefix`, the logged messages are the start of the run: nothing after the last logged
    evaluation counts as missing from the file."""
    differences: list[Difference] = []
    if now.error is not None:
        failed = [e.get("message") for e in logged.get("/error", ())]
        if now.error not in failed:  # failing the way the logged run failed is agreement
            status = "failed: " + "; ".join(map(str, failed)) if failed else "ran"
            differences.append(Difference("re-run failed", "pipeline", status, now.error))
    made: dict[str, list[dict[str, Any]]] = {}
    for topic, message in now.messages:
        made.setdefault(topic, []).append(message)

    logged_evaluations = {e["index"]: e for e in logged.get("/evaluation", ())}
    made_evaluations = {e["index"]: e for e in made.get("/evaluation", ())}
    for index, e in sorted(logged_evaluations.items()):
        if index not in made_evaluations:
            continue  # summed up below
        m = made_evaluations[index]
        where = f"/evaluation[{index}]"
        differences += _compare("evaluation", f"{where}.feasible", e["feasible"], m["feasible"])
        differences += _compare_objectives(
            "evaluation", f"{where}.objectives", e["objectives"], m["objectives"]
        )
        differences += _compare("evaluation", f"{where}.models", e["models"], m["models"])
        if "orders" in e:
            differences += _compare("evaluation", f"{where}.orders", e["orders"], m["orders"])
    missing = [i for i in logged_evaluations if i not in made_evaluations]
    if missing:
        differences.append(
            Difference(
                "evaluation missing",
                f"/evaluation[{_ranges(missing)}]",
                f"{len(missing)} logged",
                "not made by the re-run",
            )
        )
    extra = [i for i in made_evaluations if i not in logged_evaluations]
    if extra and not prefix:
        differences.append(
            Difference(
                "evaluation not logged",
                f"/evaluation[{_ranges(extra)}]",
                "not logged",
                f"{len(extra)} made by the re-run",
            )
        )

    logged_models = {m["hash"] for m in logged.get("/model", ())}
    made_models = [m["hash"] for m in made.get("/model", ())]
    # Models the re-run made before the last logged evaluation must all be in the file; with a
    # whole file, every model the re-run made.
    expected = (
        set(made_models) if not prefix else _models_before(now, max(logged_evaluations, default=-1))
    )
    for h in sorted(logged_models - set(made_models)):
        differences.append(
            Difference("model set", f"/model[{h}]", "logged", "not made by the re-run")
        )
    for h in sorted(expected - logged_models):
        differences.append(
            Difference("model set", f"/model[{h}]", "not logged", "made by the re-run")
        )

    logged_front = logged.get("/front", ())
    if logged_front:
        made_front = made.get("/front", ())
        if not made_front:
            differences.append(Difference("front", "/front", "logged", "not made by the re-run"))
        else:
            differences += compare_fronts(logged_front[0], made_front[0])
    return differences


def _models_before(now: Rerun, last: int) -> set[str]:
    """Hashes of the /model messages the re-run made before its evaluation `last` (included:
    a candidate's models come before it)."""
    found: set[str] = set()
    for topic, message in now.messages:
        if topic == "/evaluation" and message["index"] >= last:
            break
        if topic == "/model":
            found.add(message["hash"])
    return found if last >= 0 else set()


def compare_fronts(logged: Mapping[str, Any], now: Mapping[str, Any]) -> list[Difference]:
    """Point by point: objectives, allocation and orders."""
    a, b = logged.get("points", []), now.get("points", [])
    differences = _compare("front", "/front.points (count)", len(a), len(b))
    # The counts are compared above; the points both have, one by one.
    for k, (p, q) in enumerate(zip(a, b, strict=False)):
        where = f"/front.points[{k}]"
        differences += _compare_objectives(
            "front", f"{where}.objectives", p["objectives"], q["objectives"]
        )
        differences += _compare("front", f"{where}.allocation", p["allocation"], q["allocation"])
        differences += _compare("front", f"{where}.orders", p["orders"], q["orders"])
    return differences


def replay(run: Run, *, models_only: bool = False) -> ReplayReport:
    """Re-check the run's models and (unless `models_only`) re-run it; every difference."""
    differences = recheck_models(run.messages)
    models = len(run["/model"])
    if models_only:
        return ReplayReport(tuple(differences), models, 0, False, False)
    prefix = run.status != "finished"
    variant, note = replayable(variant_of(run), len(run["/generation"]), prefix)
    logged_count = len(run["/evaluation"])
    stop_at = max((e["index"] for e in run["/evaluation"]), default=-1) + 1 if prefix else None
    now = rerun(variant, stop_at)
    differences += compare_rerun(run.messages, now, prefix=prefix)
    notes = (note,) if note else ()
    return ReplayReport(tuple(differences), models, logged_count, True, prefix, notes)


def _add_row(table: Table, *cells: str) -> None:
    """Cells as plain text: a hash or a message in brackets is not rich markup."""
    table.add_row(*(Text(c) for c in cells))


def differences_table(differences: Sequence[Difference]) -> Table:
    table = Table(title=f"{len(differences)} differences", title_justify="left")
    for column in ("what", "where", "logged", "now"):
        table.add_column(column, overflow="fold")
    for d in differences:
        _add_row(table, d.what, d.where, d.logged, d.now)
    return table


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
        _add_row(summary, field, str(value))
    yield summary

    generations = Table(title="Generations", title_justify="left")
    for column in ("generation", "evaluations", "feasible", "front", "hypervolume"):
        generations.add_column(column, justify="right")
    generations.add_column("best: failure, idle, travel", no_wrap=True)
    generations.add_column("seconds", justify="right")
    for g in run["/generation"]:
        _add_row(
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

    timing = Table(title="Timing", title_justify="left")
    timing.add_column("stage")
    timing.add_column("seconds", justify="right")
    for t in run["/timing"]:
        _add_row(timing, str(t["stage"]), _seconds(t["seconds"]))
    yield timing

    if run["/error"]:
        errors = Table(title="Errors", title_justify="left")
        for column in ("stage", "kind", "message"):
            errors.add_column(column, overflow="fold")
        for e in run["/error"]:
            _add_row(errors, str(e["stage"]), str(e["kind"]), str(e["message"]))
        yield errors

    topics = Table(title="Topics", title_justify="left")
    topics.add_column("topic")
    topics.add_column("messages", justify="right")
    for topic, count in run.counts().items():
        _add_row(topics, topic, str(count))
    yield topics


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
    seen: dict[str, int] = {}
    for _, steps in plan.robots:
        for s in steps:
            seen[s.instance] = seen.get(s.instance, 0) + 1
    return {i for i, n in seen.items() if n > 1}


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


def draw_plan(plan: Plan, out: Path, title: str) -> Path:
    """The plan as a Gantt chart PNG at `out` (once check_plan_out allows it), written beside
    it and renamed into place, marked as drawn by --plan; nothing is left when it fails."""
    from kanoa.plots import gantt_figure  # matplotlib, only for this mode

    check_plan_out(out)
    with making_folders(out.parent, out):
        try:
            # The temporary file is made before drawing: a folder that cannot be written is
            # found before the work.
            with replacing(out) as tmp:
                metadata = {"Software": PLAN_SOFTWARE, "Title": title}
                gantt_figure(plan, tmp, joint_instances(plan), title, metadata=metadata)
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
            _add_row(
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


# ---- the command


def _line(console: Console, text: str) -> None:
    """Plain text: no markup, emoji codes or highlighting read into paths and messages, and
    never wrapped (an error stays one line, a command stays pasteable)."""
    console.print(text, markup=False, highlight=False, emoji=False, soft_wrap=True)


def _argument_error(args: argparse.Namespace) -> str | None:
    if args.extract is not None and args.model is None:
        return "--extract DIR needs --model HASH (the model to write)"
    if args.model is not None and args.extract is None:
        return "--model HASH needs --extract DIR (where to write it)"
    if args.out is not None and args.plan is None:
        return "--out PATH goes with --plan N"
    modes = [
        name
        for name, given in (
            ("--list", args.list),
            ("--model", args.model is not None),
            ("--plan", args.plan is not None),
            ("--models-only", args.models_only),
        )
        if given
    ]
    if len(modes) > 1:
        return f"{' and '.join(modes)} cannot be combined: choose one"
    return None


def replay_command(args: argparse.Namespace, console: Console, errors: Console) -> int:
    """`kanoa replay FILE [--list] [--model HASH --extract DIR] [--plan N [--out PATH]]
    [--models-only]`: 0 no differences, 1 differences, 2 bad input."""
    wrong = _argument_error(args)
    if wrong is not None:
        _line(errors, f"error: {args.file}: {wrong}")
        return EXIT_BAD_INPUT
    try:
        run = read_recording(args.file)
        if args.list:
            for table in event_tables(run):
                console.print(table)
            return 0
        if args.model is not None:
            done = extract_model(find_model(run, args.model), Path(args.extract))
            prism, props = done.prism, done.props
            if not done.kept:
                _line(console, f"wrote {prism} and {props}")
            elif len(done.kept) == 2:
                _line(console, f"{prism} and {props} already there (the same content)")
            else:
                (new,) = {prism, props} - set(done.kept)
                _line(console, f"wrote {new} ({done.kept[0]} already there)")
            _line(console, f"storm --prism {prism} --prop {props}")
            return 0
        if args.plan is not None:
            plan = front_plan(run, args.plan)
            out = (
                Path(args.out) if args.out else Path(f"{Path(args.file).stem}-plan-{args.plan}.png")
            )
            o = plan.objectives
            title = (
                f"{run.path.name}, front point {args.plan}: failure probability "
                f"{o.failure_probability:.4f}, idle {o.idle:g}, travel {o.travel:g}"
            )
            draw_plan(plan, out, title)
            console.print(plan_table(plan))
            _line(console, f"plan {args.plan} drawn in {out}")
            return 0
        report = replay(run, models_only=args.models_only)
    except (RecordError, ReplayError) as e:
        _line(errors, f"error: {e}")
        return EXIT_BAD_INPUT
    except OSError as e:  # an output that cannot be written (a file where a folder should be)
        target = e.filename or args.extract or args.out or args.file
        _line(errors, f"error: {target}: {e.strerror or e}")
        return EXIT_BAD_INPUT
    for note in report.notes:
        _line(console, f"note: {note}")
    if report.differences:
        console.print(differences_table(report.differences))
    _line(console, report.summary)
    return EXIT_DIFFERENCES if report.differences else 0


__all__ = [
    "PLAN_SOFTWARE",
    "Difference",
    "Extracted",
    "ReplayError",
    "ReplayReport",
    "Rerun",
    "check_plan_out",
    "compare_fronts",
    "compare_rerun",
    "draw_plan",
    "drawn_by_replay",
    "event_tables",
    "extract_model",
    "find_model",
    "front_plan",
    "joint_instances",
    "plan_table",
    "recheck_model",
    "recheck_models",
    "replay",
    "replay_command",
    "replayable",
    "rerun",
    "variant_of",
]
