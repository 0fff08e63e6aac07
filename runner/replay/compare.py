"""Re-checking a run's logged models with Storm, and re-running its variant to compare every
logged figure: each difference says what, where, the logged value and the value now."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rich.table import Table
from rich.text import Text

from kanoa.mdp import Limits, check_cluster, model_hash
from runner.record import Run, problem_from_json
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
        time_limit=limits.check_seconds,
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
            process_seconds=limits.get("time"),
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
    if s.search_seconds is None:
        return variant, ""
    generations = s.generations if prefix else max(generations_logged, 1)
    note = f"search time limit of {s.search_seconds:g} s: re-run " + (
        "until the logged evaluations" if prefix else f"for the {generations} logged generations"
    )
    return replace(variant, settings=replace(s, search_seconds=None, generations=generations)), note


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
    logged_replan = logged.get("/replan", ())
    if logged_replan:
        made_replan = made.get("/replan", ())
        if not made_replan:
            differences.append(Difference("replan", "/replan", "logged", "not made by the re-run"))
        else:
            differences += compare_replans(logged_replan[0], made_replan[0])
    return differences


def compare_replans(logged: Mapping[str, Any], now: Mapping[str, Any]) -> list[Difference]:
    """The replanning after the variant's events: what stood and what was planned again, why
    nothing was, and the replanned front plan by plan (objectives and steps)."""
    differences: list[Difference] = []
    for key in ("point", "events", "time", "broken", "done", "left", "relaxation", "reason"):
        if key in logged or key in now:
            differences += _compare("replan", f"/replan.{key}", logged.get(key), now.get(key))
    a, b = logged.get("plans", []), now.get("plans", [])
    differences += _compare("replan", "/replan.plans (count)", len(a), len(b))
    for k, (p, q) in enumerate(zip(a, b, strict=False)):
        where = f"/replan.plans[{k}]"
        differences += _compare_objectives(
            "replan", f"{where}.objectives", p["objectives"], q["objectives"]
        )
        differences += _compare("replan", f"{where}.robots", p["robots"], q["robots"])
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


def add_text_row(table: Table, *cells: str) -> None:
    """Cells as plain text: a hash or a message in brackets is not rich markup."""
    table.add_row(*(Text(c) for c in cells))


def differences_table(differences: Sequence[Difference]) -> Table:
    table = Table(title=f"{len(differences)} differences", title_justify="left")
    for column in ("what", "where", "logged", "now"):
        table.add_column(column, overflow="fold")
    for d in differences:
        add_text_row(table, d.what, d.where, d.logged, d.now)
    return table
