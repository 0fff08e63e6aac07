"""Replanning after events (spec §10): what of a plan stands at the replanning time, the rest
of the mission as a problem of its own, and the two put back together.

At the replanning time t (the latest event):
- a step stands (done, or going on to its end) once its robot set out for it before t: it is
  done, under way, or the robot is waiting at its place or travelling to it (a robot
  travelling arrives as planned and does it) -- unless its robot broke before it ended (then
  it is not done) or it failed; a robot's steps after a delayed or failed step of its own are
  planned again;
- `delayed`: the step ends `by` later (a step delayed at t, when it starts, stands too; one
  the robot had not set out for is planned again, with its usual time); `failed`: the attempt
  stops at the event's time, for every robot of the instance, and the instance is to be done
  again;
- a joint step stands only if it stands for all its robots, and a step only if its
  predecessors' steps do and end (delays included) by its start (repeated until nothing
  changes);
- the rest of the mission (every instance not done) is planned again: each robot that works
  departs from where its last step that stands ended, when it ended (from its start at 0 if
  none), and no new step starts before t nor before the end of a predecessor that stands.
  A robot in the middle of a consecutive task goes on with it, unless an event of its own
  stopped it: the rest of that task's steps in its plan stand too. One that did part of such a
  task and stopped may do no more of it (that would split the task in its list).

The new plan keeps the steps that stand (a failed attempt shows as a step marked `failed`, a
delayed one with its `delayed` amount) and adds the new ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from kanoa.model import Constraints, Mission, Problem, ProblemError, TaskLimit, expand_mission
from kanoa.schedule import Plan, PlanStep

if TYPE_CHECKING:  # the world's module loads OMPL: not needed to read events
    from kanoa.model import Distances

EVENTS = ("broken", "delayed", "failed")


@dataclass(frozen=True)
class Event:
    at: int
    robot: str
    kind: str  # broken, delayed or failed
    instance: str | None = None  # delayed, failed
    by: int = 0  # delayed

    def to_json(self) -> dict[str, Any]:
        """As in an events file: {at, robot, event, instance, by} (only the keys it has)."""
        out: dict[str, Any] = {"at": self.at, "robot": self.robot, "event": self.kind}
        if self.instance is not None:
            out["instance"] = self.instance
        if self.kind == "delayed":
            out["by"] = self.by
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Event:
        return cls(
            int(data["at"]),
            str(data["robot"]),
            str(data["event"]),
            data.get("instance"),
            int(data.get("by", 0)),
        )


class ReplanError(ValueError):
    """The events do not fit the plan; `index` is the event's position in the file."""

    def __init__(self, message: str, index: int | None = None, key: str | None = None) -> None:
        super().__init__(message)
        self.index = index
        self.key = key


@dataclass(frozen=True)
class Kept:
    """A step that stands: its times after the events, and what happened to it."""

    step: PlanStep
    failed: bool = False
    delayed: int = 0


@dataclass(frozen=True)
class Underway:
    """The mission at the replanning time."""

    time: int
    kept: Mapping[str, tuple[Kept, ...]]  # per robot of the plan
    broken: frozenset[str]
    problem: Problem  # the rest of the mission


def check_events(plan: Plan, events: Sequence[Event]) -> None:
    """ReplanError for an event that does not fit the plan."""
    steps = {r: {s.instance: s for s in seq} for r, seq in plan.robots}
    end = max((s.end for _, seq in plan.robots for s in seq), default=0)
    for k, e in enumerate(events):
        if e.robot not in steps:
            raise ReplanError(f"robot {e.robot!r} has no step in the plan", k, "robot")
        if not 0 <= e.at <= end:
            raise ReplanError(f"time {e.at} is outside the plan (0 to {end})", k, "at")
        if e.kind == "broken":
            continue
        if e.instance not in steps[e.robot]:
            raise ReplanError(f"{e.robot} has no step {e.instance!r} in the plan", k, "instance")
        s = steps[e.robot][e.instance]
        if e.kind == "delayed" and e.at > s.end:
            raise ReplanError(
                f"{e.instance} of {e.robot} was done at {s.end}, before the delay at {e.at}",
                k,
                "at",
            )
        if e.kind == "failed" and not s.start <= e.at <= s.end:
            raise ReplanError(
                f"{e.instance} of {e.robot} runs from {s.start} to {s.end}, not at {e.at}",
                k,
                "at",
            )
    broken = [e.robot for e in events if e.kind == "broken"]
    for r in set(broken):
        if broken.count(r) > 1:
            raise ReplanError(f"robot {r!r} breaks twice", None, None)


def underway(problem: Problem, mission: Mission, plan: Plan, events: Sequence[Event]) -> Underway:
    """What stands at the replanning time and the rest of the mission (the module's rules)."""
    check_events(plan, events)
    t = max(e.at for e in events)
    lists = {r: list(seq) for r, seq in plan.robots}
    broken = {e.robot: e.at for e in events if e.kind == "broken"}
    delays: dict[tuple[str, str], int] = {}
    failures: dict[str, int] = {}  # instance -> when its attempt stopped
    for e in events:
        if e.kind == "delayed":
            key = (e.robot, e.instance or "")
            delays[key] = delays.get(key, 0) + e.by
        elif e.kind == "failed":
            failures[e.instance or ""] = e.at
    robots_of: dict[str, list[str]] = {}
    for r, seq in lists.items():
        for s in seq:
            robots_of.setdefault(s.instance, []).append(r)
    # the prefix of each robot's list that stands
    length: dict[str, int] = {}
    # robots whose own plan an event changed, whether or not the step it names stands
    disrupted = set(broken) | {r for r, _ in delays}
    disrupted |= {r for i in failures for r in robots_of.get(i, ())}
    for r, seq in lists.items():
        n = 0
        for s in seq:
            delayed = (r, s.instance) in delays
            # The robot's current step: the one it is doing, waiting at, or travelling to (it
            # set out at its previous step's end: a robot travelling arrives as planned, spec
            # §10), or one that starts and ends at t, or is delayed at its start.
            current = s.depart < t or (s.start == t and (delayed or s.end == t))
            if not current:
                break
            end = s.end + delays.get((r, s.instance), 0)
            if r in broken and end > broken[r]:
                break
            n += 1
            if delayed or s.instance in failures:
                break  # the rest of this robot's list is planned again
        length[r] = n
    # a consecutive task under way goes on: an undisturbed robot in the middle of one keeps
    # the rest of it as planned
    group_of = {i: g for g in mission.consecutive_groups for i in g}
    for r, seq in lists.items():
        if r in disrupted:
            continue
        while 0 < length[r] < len(seq):
            group = group_of.get(seq[length[r] - 1].instance)
            if group is None or seq[length[r]].instance not in group:
                break
            length[r] += 1
    position = {r: {s.instance: k for k, s in enumerate(seq)} for r, seq in lists.items()}
    changed = True
    while changed:
        changed = False
        # when each standing instance ends, its delays included
        ends_by: dict[str, int] = {}
        for r, seq in lists.items():
            for s in seq[: length[r]]:
                end = s.end + delays.get((r, s.instance), 0)
                ends_by[s.instance] = max(ends_by.get(s.instance, 0), end)
        for r, seq in lists.items():
            for k, s in enumerate(seq[: length[r]]):
                partners_stand = all(
                    position[q][s.instance] < length[q] for q in robots_of[s.instance]
                )
                # a successor stands only after its predecessors' real ends: a delay that
                # pushes one past its planned start means it did not start as planned
                preds_stand = all(
                    p in ends_by and p not in failures and s.start >= ends_by[p]
                    for p in mission.predecessors[s.instance]
                )
                if not (partners_stand and preds_stand):
                    length[r] = k
                    changed = True
                    break
    # a robot that did part of a consecutive task and stopped may do no more of it: it would
    # split the task in its list
    excluded = []
    for group in mission.consecutive_groups:
        for r, seq in lists.items():
            did = any(s.instance in group and s.instance not in failures for s in seq[: length[r]])
            if did:
                stood = {s.instance for s in seq[: length[r]]}
                excluded += [(i, r) for i in group if i not in stood or i in failures]
    kept: dict[str, tuple[Kept, ...]] = {}
    for r, seq in lists.items():
        out = []
        for s in seq[: length[r]]:
            by = delays.get((r, s.instance), 0)
            if s.instance in failures:
                # each robot's part stops at the failure, or at its own end if that is earlier
                stop = min(failures[s.instance], s.end)
                out.append(Kept(replace(s, end=max(stop, s.start)), failed=True))
            else:
                out.append(Kept(replace(s, end=s.end + by), delayed=by))
        kept[r] = tuple(out)
    done = frozenset(k.step.instance for seq in kept.values() for k in seq if not k.failed)
    ends: dict[str, int] = {}
    for seq in kept.values():
        for k in seq:
            if not k.failed:
                ends[k.step.instance] = max(ends.get(k.step.instance, 0), k.step.end)
    release = []
    for inst in mission.instances:
        if inst.id in done:
            continue
        preds = [ends[p] for p in mission.predecessors[inst.id] if p in ends]
        release.append((inst.id, max([t, *preds])))
    robots = []
    for robot in problem.robots:
        if robot.name in broken:
            continue
        seq = kept.get(robot.name, ())
        if seq:
            last = seq[-1].step
            robot = replace(robot, start=last.location, available=last.end)
        robots.append(robot)
    rest = replace(
        problem,
        robots=tuple(robots),
        done=done,
        release=tuple(release),
        excluded=tuple(excluded),
        constraints=_rest_constraints(problem, frozenset(broken), kept),
    )
    return Underway(t, kept, frozenset(broken), rest)


def _rest_constraints(
    problem: Problem, broken: frozenset[str], kept: Mapping[str, tuple[Kept, ...]]
) -> Constraints:
    """The constraints of the rest: none about broken robots, and each robot's task limit
    less what it has done."""
    c = problem.constraints
    limits = [x for x in c.task_limits if x.robot is None or x.robot not in broken]
    for r, steps in kept.items():
        limit = c.task_limit(r)
        done = sum(not k.failed for k in steps)
        if limit is not None and done and r not in broken:
            limits.append(TaskLimit(r, max(limit - done, 0)))
    return replace(
        c,
        assignments=tuple(a for a in c.assignments if a.robot not in broken),
        areas=tuple(a for a in c.areas if a.robot is None or a.robot not in broken),
        task_limits=tuple(limits),
    )


def merged(underway: Underway, new: Plan | None) -> dict[str, object]:
    """The plan file (spec §6) of the steps that stand and the new ones, robot by robot."""
    new_steps = dict(new.robots) if new is not None else {}
    robots: dict[str, list[dict[str, object]]] = {}
    names = list(underway.kept) + [r for r in new_steps if r not in underway.kept]
    for r in names:
        steps: list[dict[str, object]] = []
        for k in underway.kept.get(r, ()):
            d = k.step.to_json()
            if k.failed:
                d["failed"] = True
            if k.delayed:
                d["delayed"] = k.delayed
            steps.append(d)
        steps += [s.to_json() for s in new_steps.get(r, ())]
        if steps:
            robots[r] = steps
    return {"replanned_at": underway.time, "broken": sorted(underway.broken), "robots": robots}


# ---- the whole replanning: what stands, the rest searched, the plans put back together


@dataclass(frozen=True)
class Replanned:
    underway: Underway
    left: tuple[str, ...]  # the instances planned again (of the rest, relaxed if it was)
    plans: tuple[dict[str, Any], ...]  # plan files (spec §6): what stands and the new steps
    relaxation: Any = (
        None  # a kanoa.pipeline.relaxation.Relaxation, when the rest had to be relaxed
    )
    evaluations: int = 0  # candidates the searches of the rest evaluated


def replan(
    problem: Problem,
    mission: Mission,
    table: Distances,
    plan: Plan,
    events: Sequence[Event],
    settings: Any,
    *,
    relax: str | None = None,
) -> Replanned:
    """Plan the rest of the mission after `events` with the search of `settings` (a
    kanoa.search.settings.Settings, or a function of the rest's problem and mission giving one, to
    size the search to the rest); no plans when the rest has none (and `relax` did not
    apply). ReplanError for events that do not fit the plan, kanoa.pipeline.relaxation.CannotRelax
    when nothing helps."""
    from kanoa.exact import DEFAULT_MAX_CANDIDATES
    from kanoa.mdp import Limits, evaluate
    from kanoa.pipeline.relaxation import relax as relax_problem
    from kanoa.pipeline.solving import front_finder
    from kanoa.schedule import KANOA
    from kanoa.search import search

    state = underway(problem, mission, plan, events)
    rest = state.problem
    rest_mission = expand_mission(rest)
    if not rest_mission.instances:  # every instance done or under way: the plan as it stands
        return Replanned(state, (), (replanned_plan(problem, table, state, None),))
    if callable(settings):
        settings = settings(rest, rest_mission)

    def front(p: Problem, m: Mission) -> tuple[list[Any], int]:
        try:
            result = search(p, m, table, KANOA, settings)
        except ProblemError:  # the rules leave the rest no allocation
            return [], 0
        return list(result.front), len(result.archive)

    found, evaluations = front(rest, rest_mission)
    relaxation = None
    if not found and relax:
        finder = front_finder(table, KANOA, settings, DEFAULT_MAX_CANDIDATES)
        relaxation = relax_problem(rest, finder, drop_critical=relax == "drop-critical")
        rest, rest_mission = relaxation.problem, expand_mission(relaxation.problem)
        found, more = front(rest, rest_mission)
        evaluations += more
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
            builder=settings.builder,
        ).plan
        for c in found
    ]
    return Replanned(
        state,
        tuple(i.id for i in rest_mission.instances),
        tuple(replanned_plan(problem, table, state, n) for n in news),
        relaxation,
        evaluations,
    )


def replanned_plan(
    problem: Problem, table: Distances, state: Underway, new: Plan | None
) -> dict[str, Any]:
    """The plan file of what stands and `new`. Objectives of the whole: the failure probability
    of what is still to come (spec §5: the new plan's, the expected one under recovery, and
    the steps that stand but start at the replanning time or later), idle (what stands, plus
    the new plan's, expected under recovery) and travel."""
    body = merged(state, new)
    robots: Mapping[str, list[dict[str, Any]]] = body["robots"]  # type: ignore[assignment]
    success = 1.0 if new is None else 1.0 - new.objectives.failure_probability
    idle = 0.0 if new is None else new.objectives.idle
    travel = 0.0
    for r, steps in robots.items():
        here = problem.robot[r].start
        for s in steps:
            travel += table(here, s["location"])
            here = s["location"]
    for r, kept in state.kept.items():
        skills = problem.robot[r].skills
        for k in kept:
            if k.step.start >= state.time and not k.failed:
                success *= skills[k.step.type].success
            idle += k.step.start - k.step.arrive
    return {
        "format": "kanoa-plan/1",
        "problem": problem.name,
        "semantics": "kanoa",
        **({"recovery": True} if new is not None and new.recovery else {}),
        "feasible": True,
        "objectives": {"failure_probability": 1.0 - success, "idle": idle, "travel": travel},
        **body,
    }


def replanned_steps(content: Mapping[str, Any]) -> Plan:
    """A replanned plan file as a Plan, to draw: a failed attempt as the step it was, a delayed
    one with its real end (the marks themselves are the file's)."""
    from kanoa.schedule import Objectives

    fields = ("instance", "type", "location", "depart", "arrive", "start", "end")
    o = content["objectives"]
    return Plan(
        content["problem"],
        content.get("semantics", "kanoa"),
        Objectives(o["failure_probability"], o["idle"], o["travel"]),
        tuple(
            (r, tuple(PlanStep(**{k: s[k] for k in fields}) for s in steps))
            for r, steps in content["robots"].items()
        ),
    )


def failed_attempts(content: Mapping[str, Any]) -> set[tuple[str, int]]:
    """The (robot, step index) of a replanned plan file's failed attempts."""
    return {
        (r, k)
        for r, steps in content["robots"].items()
        for k, s in enumerate(steps)
        if s.get("failed")
    }


def check_plan(problem: Problem, mission: Mission, table: Distances, plan: Plan) -> None:
    """ReplanError (with no event index) unless `plan` is a plan of `problem` as kanoa makes
    them (what `kanoa solve` writes): known robots and instances, each step of its instance's
    type and place, orders that keep the order rules, and times that are the earliest
    schedule of those orders (spec §4; the time limits aside: a relaxed problem's plan is
    replanned as it stands)."""
    from kanoa.mdp import cluster_jobs
    from kanoa.schedule import KANOA, Allocation, Orders, check_orders, earliest_schedule

    robot_names = [r.name for r in problem.robots]
    listed: dict[str, list[str]] = {}
    for r, steps in plan.robots:
        if r not in problem.robot:
            raise ReplanError(f"robot {r!r} of the plan is not a robot of {problem.name}")
        for k, s in enumerate(steps, 1):
            inst = mission.instance.get(s.instance)
            if inst is None:
                raise ReplanError(
                    f"{r}'s step {k}: {s.instance!r} is not an instance of {problem.name}"
                )
            if (s.type, s.location) != (inst.type, inst.location):
                raise ReplanError(
                    f"{r}'s step {k} ({s.instance}) is a {s.type} at {s.location}; the "
                    f"problem's is a {inst.type} at {inst.location}"
                )
            listed.setdefault(s.instance, []).append(r)
    allocation = Allocation(
        tuple(
            (i.id, tuple(sorted(listed[i.id], key=robot_names.index)))
            for i in mission.instances
            if i.id in listed
        )
    )
    orders = Orders(tuple((r, tuple(s.instance for s in steps)) for r, steps in plan.robots))
    verdict = check_orders(mission, allocation, orders)
    if not verdict:
        raise ReplanError(f"the plan's orders break the {verdict.rule} rule: {verdict.reason}")
    steps_of = dict(plan.robots)
    for job in cluster_jobs(problem, mission, table, allocation, orders, KANOA):
        schedule = earliest_schedule(job) or {}
        for r, timings in schedule.items():
            before = 0
            for k, (s, t) in enumerate(zip(steps_of[r], timings, strict=True), 1):
                if (s.depart, s.arrive, s.start, s.end) != (before, t.arrive, t.start, t.end):
                    raise ReplanError(
                        f"{r}'s step {k} ({s.instance}) departs, arrives, starts and ends at "
                        f"{s.depart}, {s.arrive}, {s.start}, {s.end}; the plan of these orders "
                        f"at {before}, {t.arrive}, {t.start}, {t.end} (give a plan kanoa solve "
                        "wrote)"
                    )
                before = t.end
