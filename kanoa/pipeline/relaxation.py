"""Graceful degradation (the paper's future work): when no plan meets the constraints, the
least relaxations that let one, in an order of preference.

The constraints are relaxed in this order, the first the most willingly:

1. time available: raised;
2. max idle: raised;
3. minimum success probability: lowered;
4. task limits: every limit raised by the same amount;
5. mission tasks: dropped one at a time, the least critical first (criticality `low`, then
   none, `medium`, `high`; among equals the last in the file first), never a critical one (its
   task type `with criticality: true`, or `- criticality "high"` / `"critical"` on the
   mission line) unless `drop_critical`.

The first k kinds are lifted altogether (no limit at all) until a plan exists; then each is
set back as far as a plan allows, the least preferred first: the k-th to its least
relaxation with the ones before it still lifted, then the (k-1)-th with the k-th at its value,
and so on, so that what must change changes as little as possible and the slack goes to the
constraints that are relaxed most willingly. Each value is the least for which `has_plan`
finds a plan: a search over the integer values (doubling, then halving) for time, idle and
limits; the best success of any plan for the minimum success probability.

`has_plan` is the caller's (kanoa.search.nsga.front_finder): exact (the exhaustive strategy) where
the enumeration applies, or a search, which may miss a plan and then relax more than needed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from kanoa.model import MissionTask, Problem
from kanoa.schedule import sub_problem

# A plan finder: the objective vectors (failure, idle, travel) of a front of the problem,
# empty when it finds no feasible plan.
FrontOf = Callable[[Problem], Sequence[tuple[float, float, float]]]

KINDS = ("time available", "max idle", "minimum success probability", "task limits", "drop")
_RANK = {"low": 0, None: 1, "medium": 2, "high": 3, "critical": 3}
_MAX_STEPS = 40  # doublings: 2^40 time units is no mission


@dataclass(frozen=True)
class Change:
    """One relaxed constraint: what, from, to (`to` None: dropped or lifted)."""

    what: str
    before: object
    after: object

    def __str__(self) -> str:
        if self.what == "mission task":
            return f"mission task {self.before} dropped"
        return f"{self.what} {_shown(self.before)} -> {_shown(self.after)}"

    def to_json(self) -> dict[str, object]:
        return {"constraint": self.what, "from": self.before, "to": self.after}


@dataclass(frozen=True)
class Relaxation:
    problem: Problem  # the relaxed problem
    changes: tuple[Change, ...]


class CannotRelax(Exception):
    """Even with every relaxation allowed no plan exists: one line saying why."""


def _shown(x: object) -> str:
    if isinstance(x, float):
        return f"{x:.9g}"
    return "none" if x is None else str(x)


def critical(problem: Problem, m: MissionTask) -> bool:
    task = problem.task.get(m.task)
    own = (m.criticality or "").lower() in ("high", "critical")
    return own or bool(task is not None and task.critical)


def drop_order(problem: Problem, drop_critical: bool = False) -> list[str]:
    """The mission tasks in the order they would be dropped."""
    ranked = []
    for k, m in enumerate(problem.mission):
        if critical(problem, m):
            if not drop_critical:
                continue
            rank = 4
        else:
            rank = _RANK.get((m.criticality or "").lower() or None, 1)
        ranked.append((rank, -k, m.name))
    return [name for _, _, name in sorted(ranked)]


class _Levels:
    """The problem with each kind of constraint at a chosen value (None: lifted)."""

    def __init__(self, problem: Problem) -> None:
        c = problem.constraints
        self.original = problem
        self.values: dict[str, object] = {
            "time available": c.time_available,
            "max idle": c.max_idle,
            "minimum success probability": c.min_success,
            "task limits": 0,  # added to every limit
            "drop": (),  # mission tasks dropped
        }

    def problem(self, **override: object) -> Problem:
        v = {**self.values, **{k.replace("_", " "): x for k, x in override.items()}}
        p = self.original
        c = p.constraints
        limits = c.task_limits
        if v["task limits"] is None:
            limits = ()
        elif v["task limits"]:
            limits = tuple(replace(t, limit=t.limit + v["task limits"]) for t in limits)
        p = replace(
            p,
            constraints=replace(
                c,
                time_available=v["time available"],
                max_idle=v["max idle"],
                min_success=v["minimum success probability"],
                task_limits=limits,
            ),
        )
        if v["drop"]:
            p = sub_problem(p, [m.name for m in p.mission if m.name not in v["drop"]], None)
        return p


def relax(problem: Problem, front_of: FrontOf, *, drop_critical: bool = False) -> Relaxation:
    """The least relaxations of the module's order that give the problem a plan; no changes if
    it has one. CannotRelax when even every allowed relaxation leaves none."""
    if front_of(problem):
        return Relaxation(problem, ())
    levels = _Levels(problem)
    lifted: list[str] = []
    found = False
    for kind in KINDS[:-1]:
        unconstrained = (
            not problem.constraints.task_limits
            if kind == "task limits"
            else levels.values[kind] is None
        )
        if unconstrained:
            continue
        levels.values[kind] = None
        lifted.append(kind)
        if front_of(levels.problem()):
            found = True
            break
    if not found:
        levels.values["drop"] = _dropped(problem, levels, front_of, drop_critical)
    # set the lifted kinds back, the least preferred first
    for kind in reversed(lifted):
        levels.values[kind] = _least(problem, levels, kind, front_of)
    changes = []
    c = problem.constraints
    for kind, before in (
        ("time available", c.time_available),
        ("max idle", c.max_idle),
        ("minimum success probability", c.min_success),
    ):
        if levels.values[kind] != before:
            changes.append(Change(kind, before, levels.values[kind]))
    raised = int(levels.values["task limits"] or 0)  # type: ignore[call-overload]
    for t in c.task_limits if raised else ():
        who = "per robot" if t.robot is None else f"of {t.robot}"
        changes.append(Change(f"task limit {who}", t.limit, t.limit + raised))
    dropped_names: tuple[str, ...] = levels.values["drop"]  # type: ignore[assignment]
    changes += [Change("mission task", name, None) for name in dropped_names]
    return Relaxation(levels.problem(), tuple(changes))


def _dropped(
    problem: Problem, levels: _Levels, front_of: FrontOf, drop_critical: bool
) -> tuple[str, ...]:
    """The mission tasks to drop: in the drop order until a plan exists (no mission at all
    counts as one), then each put back, the most critical first, where a plan still exists."""
    dropped: list[str] = []
    everything = len(problem.mission)
    for name in drop_order(problem, drop_critical):
        dropped.append(name)
        if len(dropped) == everything or front_of(levels.problem(drop=tuple(dropped))):
            break
    else:
        dropped = []
    for name in reversed(list(dropped)):
        kept = tuple(d for d in dropped if d != name)
        if len(kept) < everything and front_of(levels.problem(drop=kept)):
            dropped = list(kept)
    if not dropped or len(dropped) == everything:
        raise CannotRelax(
            "no plan exists even with every constraint relaxed"
            + ("" if drop_critical else " and every non-critical mission task dropped")
        )
    return tuple(dropped)


def _least(problem: Problem, levels: _Levels, kind: str, front_of: FrontOf) -> object:
    """The least relaxation of one kind with the others as they stand in `levels`."""
    key = kind.replace(" ", "_")
    if kind == "minimum success probability":
        front = front_of(levels.problem(**{key: None}))
        best = 1.0 - min(v[0] for v in front)
        original = problem.constraints.min_success
        return original if original is not None and best >= original else _round_down(best)
    start = (
        levels.values[kind]
        if kind == "task limits"
        else getattr(
            problem.constraints, {"time available": "time_available", "max idle": "max_idle"}[kind]
        )
    )
    start = int(start or 0)

    def ok(v: int) -> bool:
        return bool(front_of(levels.problem(**{key: v})))

    if ok(start):
        return start
    step, lo = 1, start  # lo: no plan
    for _ in range(_MAX_STEPS):
        if ok(start + step):
            hi = start + step
            break
        lo, step = start + step, step * 2
    else:
        raise CannotRelax(f"{kind}: no plan up to {start + step}")
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _round_down(x: float) -> float:
    """x to 9 decimals, never above it (so that the plan with success x stays feasible)."""
    r = round(x, 9)
    return r if r <= x else r - 1e-9
