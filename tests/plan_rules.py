"""Independent plan validator: every rule of spec §4 and §5, re-checked from a §6 plan dict.

Only the plan and the problem are trusted: the allocation is read off the plan (which robots
list each instance), the mission is expanded from the problem, distances come from
kanoa.model.world.distances. Each violation is one string "<rule>: <what is wrong>".

The rules on time limits ("time available", "max idle") are what make a schedule feasible, so
they are reported only for a plan that claims `"feasible": true`; a plan that claims false
must break at least one of them (or another rule), else the claim itself is reported.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from kanoa.model import Distances, Mission, Problem, expand_mission, needed_pairs
from kanoa.model import distances as world_distances

FIELDS = ("instance", "type", "location", "depart", "arrive", "start", "end")
TIMES = ("depart", "arrive", "start", "end")
TOLERANCE = 1e-9


def _ceil(x: float) -> int:
    """ceil, with x rounded to 9 decimals first so that 2.1 / 0.3 counts as 7."""
    return math.ceil(round(x, 9))


def _is_time(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and float(v).is_integer()


def plan_violations(
    problem: Problem,
    plan: Mapping[str, Any],
    *,
    mission: Mission | None = None,
    distances: Distances | None = None,
) -> list[str]:
    """Everything wrong with `plan` for `problem` under the kanoa semantics ([] = valid)."""
    mission = mission or expand_mission(problem)
    if distances is None:
        distances = world_distances(problem, needed_pairs(problem, mission.sites))
    out: list[str] = []

    # ---- header
    if plan.get("format") != "kanoa-plan/1":
        out.append(f"format: {plan.get('format')!r} is not 'kanoa-plan/1'")
    if plan.get("semantics") != "kanoa":
        out.append(f"format: semantics {plan.get('semantics')!r} is not 'kanoa'")
    if plan.get("problem") != problem.name:
        out.append(f"format: problem {plan.get('problem')!r} is not {problem.name!r}")
    claimed_feasible = plan.get("feasible")
    if not isinstance(claimed_feasible, bool):
        out.append(f"format: feasible {claimed_feasible!r} is not a boolean")
    given = plan.get("robots")
    if not isinstance(given, Mapping):
        out.append("format: 'robots' is not an object")
        return out

    # ---- well-formed steps; robots with a malformed step are left out of the later checks
    lists: dict[str, list[Mapping[str, Any]]] = {}
    for r, seq in given.items():
        if r not in problem.robot:
            out.append(f"format: {r} is not a robot of the problem")
            continue
        if not isinstance(seq, list):
            out.append(f"format: the steps of {r} are not a list")
            continue
        ok = True
        for k, step in enumerate(seq):
            where = f"{r} step {k}"
            if not isinstance(step, Mapping):
                out.append(f"format: {where} is not an object")
                ok = False
                continue
            missing = [f for f in FIELDS if f not in step]
            if missing:
                out.append(f"format: {where} lacks {', '.join(missing)}")
                ok = False
                continue
            if step["instance"] not in mission.instance:
                out.append(f"format: {where}: {step['instance']!r} is not an instance")
                ok = False
            bad = [f for f in TIMES if not _is_time(step[f])]
            if bad:
                out.append(f"format: {where}: {', '.join(bad)} not an integer time")
                ok = False
        if ok:
            lists[r] = seq

    # ---- allocation (read off the plan)
    holders: dict[str, list[str]] = {i.id: [] for i in mission.instances}
    for r, seq in lists.items():
        # a failed attempt (a replanned plan, spec §10) holds no instance: it is done again
        names = [s["instance"] for s in seq if not s.get("failed")]
        for x in sorted({x for x in names if names.count(x) > 1}):
            out.append(f"robots needed: {r} lists {x} {names.count(x)} times")
        for x in dict.fromkeys(names):
            holders[x].append(r)
    c = problem.constraints
    windows = {m.name: m.window for m in problem.mission if m.window is not None}
    for inst in mission.instances:
        robots = holders[inst.id]
        if len(robots) != inst.robots_needed:
            out.append(
                f"robots needed: {inst.id} needs {inst.robots_needed} robot(s), "
                f"{len(robots)} list it ({', '.join(robots) or 'none'})"
            )
        loc = problem.location[inst.location]
        for r in robots:
            if not problem.robot[r].can_do(inst.type):
                out.append(f"capability: {r} cannot do {inst.type} ({inst.id})")
            for area in c.areas:
                if area.applies_to(r) and not area.contains(loc.x, loc.y):
                    who = f"robot {r}" if area.robot else f"all robots ({r})"
                    out.append(
                        f"work area: {inst.id} at {inst.location} ({loc.x}, {loc.y}) is outside "
                        f"the work area of {who} on {area.axis}"
                    )
        for a in c.assignments:
            # `allocate task T to robot R`: T names the mission task or the type; it binds the
            # instances R can do (a compound mission task may hold types R cannot do).
            binds = a.task in (inst.mission_task, inst.type)
            if binds and problem.robot[a.robot].can_do(inst.type) and a.robot not in robots:
                out.append(f"allocate task: {inst.id} must be done by {a.robot}")
    for robot in problem.robots:
        count = sum(not s.get("failed") for s in lists.get(robot.name, ()))
        limits = [t.limit for t in c.task_limits if t.robot in (None, robot.name)]
        if limits and count > min(limits):
            out.append(f"task limit: {robot.name} does {count} instances, limit {min(limits)}")
        if c.all_deployed and not given.get(robot.name):
            out.append(f"all robot deployed: {robot.name} has no instance")

    # ---- fields and times, robot by robot
    limits_broken: list[str] = []
    for r, seq in lists.items():
        robot = problem.robot[r]
        here, previous_end, idle = robot.start, robot.available, 0
        for k, step in enumerate(seq):
            inst = mission.instance[step["instance"]]
            where = f"{r} step {k} ({inst.id})"
            if step["type"] != inst.type:
                out.append(f"type: {where} says {step['type']!r}, the instance is {inst.type}")
            if step["location"] != inst.location:
                out.append(
                    f"location: {where} says {step['location']!r}, the instance is at "
                    f"{inst.location}"
                )
            depart, arrive, start, end = (step[f] for f in TIMES)
            if depart != previous_end:
                out.append(
                    f"depart: {where} departs at {depart}, its previous end is {previous_end}"
                )
            travel = _ceil(distances(here, inst.location) / robot.velocity)
            if arrive != depart + travel:
                out.append(
                    f"arrive: {where} arrives at {arrive}, expected {depart} + {travel} "
                    f"(from {here})"
                )
            if start < arrive:
                out.append(f"start: {where} starts at {start} before it arrives at {arrive}")
            if robot.can_do(inst.type):
                duration = _ceil(robot.skills[inst.type].time) + step.get("delayed", 0)
                if step.get("failed"):  # stopped when it failed, at the latest at its end
                    if not start <= end <= start + duration:
                        out.append(f"end: {where} failed at {end}, outside its attempt")
                elif end != start + duration:
                    out.append(f"end: {where} ends at {end}, expected {start} + {duration}")
            if c.time_available is not None and end > c.time_available:
                limits_broken.append(f"time available: {where} ends at {end} > {c.time_available}")
            window = windows.get(inst.mission_task)
            if window is not None:  # spec §7: opening is a rule of the schedule, closing a limit
                if start < window[0]:
                    out.append(f"window: {where} starts at {start} before {window[0]}")
                if end > window[1]:
                    limits_broken.append(f"window: {where} ends at {end} > {window[1]}")
            idle += start - arrive
            here, previous_end = inst.location, end
        if c.max_idle is not None and idle > c.max_idle:
            limits_broken.append(f"max idle: {r} idles {idle} > {c.max_idle}")

    # ---- joint, ordered, consecutive
    at: dict[str, dict[str, Mapping[str, Any]]] = {}  # instance -> robot -> its step
    for r, seq in lists.items():
        for step in seq:
            if not step.get("failed"):
                at.setdefault(step["instance"], {}).setdefault(r, step)
    for x, steps in at.items():
        starts = {r: s["start"] for r, s in steps.items()}
        if len(set(starts.values())) > 1:
            listed = ", ".join(f"{r} at {v}" for r, v in starts.items())
            out.append(f"joint: the robots of {x} start at different times ({listed})")
    for x, steps in at.items():
        for p in sorted(mission.predecessors[x]):
            if p not in at:
                continue
            latest = max(s["end"] for s in at[p].values())
            for r, s in steps.items():
                if s["start"] < latest:
                    out.append(
                        f"ordered: {r} starts {x} at {s['start']}, before {p} ends at {latest}"
                    )
    for r, seq in lists.items():
        names = [s["instance"] for s in seq if not s.get("failed")]
        for group in mission.consecutive_groups:
            members = set(group)
            places = [k for k, x in enumerate(names) if x in members]
            if places and places[-1] - places[0] + 1 != len(places):
                between = [x for x in names[places[0] : places[-1]] if x not in members]
                out.append(
                    f"consecutive: {r} does {names[places[0]]} ... {names[places[-1]]} "
                    f"(one consecutive group) with {', '.join(between)} between them"
                )

    # ---- feasibility claim
    if claimed_feasible is True:
        out.extend(limits_broken)
    elif claimed_feasible is False and not out and not limits_broken:
        out.append("feasible: the plan says infeasible, but its steps meet every rule")

    # ---- objectives (§5), recomputed from the steps
    success, idle_total, travel_total = 1.0, 0, 0.0
    # a replanned plan (spec §10): its failure probability is that of the steps still to come
    since = plan.get("replanned_at", 0)
    for r, seq in lists.items():
        robot = problem.robot[r]
        here = robot.start
        for step in seq:
            inst = mission.instance[step["instance"]]
            if robot.can_do(inst.type) and step["start"] >= since and not step.get("failed"):
                success *= robot.skills[inst.type].success
            idle_total += step["start"] - step["arrive"]
            travel_total += distances(here, inst.location)
            here = inst.location
    expected = {
        "failure_probability": 1.0 - success,
        "idle": idle_total,
        "travel": travel_total,
    }
    objectives = plan.get("objectives")
    if not isinstance(objectives, Mapping):
        out.append("objectives: 'objectives' is not an object")
        return out
    if plan.get("recovery") is True:
        # spec §8: failure probability and idle are expected values over the attempts'
        # outcomes (tests/recovery_oracle.py checks them); travel is the route's
        expected = {"travel": travel_total}
    for key, value in expected.items():
        got = objectives.get(key)
        if not isinstance(got, int | float) or isinstance(got, bool):
            out.append(f"objectives: {key} is {got!r}, expected {value}")
        elif abs(got - value) > TOLERANCE:
            out.append(f"objectives: {key} is {got}, the steps give {value}")
    return out
