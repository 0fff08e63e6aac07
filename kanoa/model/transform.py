"""Transformations of problems for scaling experiments: each takes a Problem and gives one.

- `set_constraints`, `set_robots_needed`: edit the constraints, or how many robots a joint
  task type needs;
- `chain`: a mission task's type done d times in a row (nested ordered compound tasks);
- `replicate`: copies of mission tasks; `clone`: copies of robots;
- `Edit`: several of these on one problem, sharing the wings that copies live in.

Keeping a subset of a problem is `kanoa.schedule.parts.sub_problem`. Copies at ``existing`` places
keep their locations; at ``generated`` places copy j lives in wing j, a translated copy of the base
world on a grid `WING_COLUMNS` wings wide (wing 1 is the world itself). The twin of location L
in wing j is ``L_j``; every distance a twin needs is given as a path: the base distance of the
originals (given path, else the reverse path; 0 between a location and its twin) plus the
rounded-up distance between the wing offsets. runner/sweep/ documents the file syntax.

A transformation that cannot be done raises TransformError with a one-line reason; the caller
(a sweep file, say) adds where the request came from. The result is not validated: callers
run `kanoa.language.validation` on the problem they finish with.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from kanoa.model.instances import expand_mission
from kanoa.model.problem import (
    CONTINUE,
    AtomicTask,
    CompoundTask,
    Location,
    MissionTask,
    Problem,
    Recovery,
    Robot,
)
from kanoa.model.problem import Path as Edge

WING_COLUMNS = 4
PLACES = ("existing", "generated")  # where copies and clones go (clones: or listed locations)


class TransformError(ValueError):
    """A transformation that cannot be applied to this problem; the message is one line."""


class PlaceError(TransformError):
    """The place asked for copies or clones (`at`) does not suit this problem."""


def set_constraints(problem: Problem, edits: Mapping[str, Any]) -> Problem:
    """The problem with these constraint fields replaced (`robots_needed`: per atomic task
    type, as `set_robots_needed`)."""
    changes = {k: v for k, v in edits.items() if k != "robots_needed"}
    if changes:
        problem = replace(problem, constraints=replace(problem.constraints, **changes))
    if "robots_needed" in edits:
        problem = set_robots_needed(problem, edits["robots_needed"])
    return problem


def set_robots_needed(problem: Problem, needed: Mapping[str, int]) -> Problem:
    """The problem where each named atomic task type needs that many robots."""
    tasks = tuple(
        replace(t, robots_needed=needed[t.name])
        if isinstance(t, AtomicTask) and t.name in needed
        else t
        for t in problem.tasks
    )
    return replace(problem, tasks=tasks)


def set_window_widths(problem: Problem, names: Iterable[str] | None, width: int) -> Problem:
    """The problem where each named mission task's window (default: every window of the
    mission, copies' included) closes `width` after it opens (spec §7)."""
    if width < 1:
        raise TransformError(f"window width {width}: a window needs a width of at least 1")
    windowed = [m.name for m in problem.mission if m.window is not None]
    chosen = set(windowed if names is None else names)
    if not windowed and names is None:
        raise TransformError("the mission has no time window to widen")
    for name in sorted(chosen - set(windowed)):
        raise TransformError(f"mission task {name!r} has no time window to widen")
    mission = tuple(
        replace(m, window=(m.window[0], m.window[0] + width))
        if m.window is not None and m.name in chosen
        else m
        for m in problem.mission
    )
    return replace(problem, mission=mission)


def set_retries(problem: Problem, tasks: Iterable[str] | None, count: int) -> Problem:
    """The problem where every robot able to do one of these atomic task types (default: all
    of them) retries a failed attempt up to `count` more times (spec §8; 0: `continue`)."""
    if count < 0:
        raise TransformError(f"retry count {count}: it cannot be negative")
    atomic = [t.name for t in problem.tasks if isinstance(t, AtomicTask)]
    chosen = set(atomic if tasks is None else tasks)
    for name in sorted(chosen - set(atomic)):
        raise TransformError(f"{name!r} is not an atomic task type of the problem")
    recovery = Recovery("retry", count) if count else CONTINUE
    robots = tuple(
        replace(
            r,
            capabilities=tuple(
                replace(c, recovery=recovery) if c.task in chosen else c for c in r.capabilities
            ),
        )
        for r in problem.robots
    )
    return replace(problem, robots=robots)


def chain(problem: Problem, names: Iterable[str], depth: int) -> Problem:
    """Mission task m of type T (for each name) becomes T done `depth` times in a row, as
    ``T_chain<k> = subtasks [T, T_chain<k-1>] ordered`` (``T_chain1`` = T); depth 1 changes
    nothing. Mission tasks with per-subtask locations cannot be chained."""
    if depth == 1:
        return problem
    names = set(names)
    tasks = list(problem.tasks)
    made: set[str] = set()
    mission = []
    for m in problem.mission:
        if m.name not in names:
            mission.append(m)
            continue
        if m.locations is not None:
            raise TransformError(
                f"cannot chain mission task {m.name!r}: its per-subtask locations "
                "(at [...] or but [...]) do not carry over"
            )
        previous = m.task
        for k in range(2, depth + 1):
            name = f"{m.task}_chain{k}"
            if name not in made:
                if name in problem.task:
                    raise TransformError(f"chain task name {name!r} is already a task type")
                tasks.append(CompoundTask(name, (m.task, previous), ordered=True))
                made.add(name)
            previous = name
        form = "compound_at" if m.location is not None else "compound"
        mission.append(replace(m, task=previous, form=form))
    return replace(problem, tasks=tuple(tasks), mission=tuple(mission))


def replicate(problem: Problem, names: Iterable[str], times: int, at: str = "existing") -> Problem:
    """Every named mission task `times` times: the original and copies ``m_2`` .. ``m_k``,
    appended by copy number; at ``existing`` places or in ``generated`` wings."""
    return Edit.of(problem).replicate(names, times, at).finish()


def clone(
    problem: Problem, templates: Iterable[str], times: int, at: str | tuple[str, ...] = "existing"
) -> Problem:
    """Every named robot `times` times: the original and clones ``r_2`` .. ``r_k`` with its
    velocity, capabilities, task limits and work areas, appended by clone number; starting at
    the template's start (``existing``), at its twin in wing j (``generated``), or at the listed
    locations in turn (clone j at item (j - 2) mod n)."""
    return Edit.of(problem).clone(templates, times, at).finish()


@dataclass(frozen=True)
class Layout:
    """Where wing j lies: the base world's extent plus a gap, four wings to a row."""

    pitch_x: float
    pitch_y: float

    @classmethod
    def of(cls, base: Problem) -> Layout:
        xs = [loc.x for loc in base.locations] + [v for o in base.obstacles for v in (o.x0, o.x1)]
        ys = [loc.y for loc in base.locations] + [v for o in base.obstacles for v in (o.y0, o.y1)]
        width, height = max(xs) - min(xs), max(ys) - min(ys)
        gap = max(1.0, math.ceil(max(width, height) / 2))  # wings apart, not touching
        return cls(math.ceil(width) + gap, math.ceil(height) + gap)

    def offset(self, wing: int) -> tuple[float, float]:
        return (
            (wing - 1) % WING_COLUMNS * self.pitch_x,
            (wing - 1) // WING_COLUMNS * self.pitch_y,
        )


@dataclass(frozen=True)
class Edit:
    """A problem being transformed, and the twin locations made so far (name -> original and
    wing), so that copied tasks and cloned robots of one wing share its places. `base` is the
    world the wings copy (its coordinates and given distances): the problem itself, or the one
    it was cut from."""

    problem: Problem
    base: Problem
    layout: Layout
    twins: Mapping[str, tuple[str, int]] = field(default_factory=dict)

    @classmethod
    def of(cls, problem: Problem, base: Problem | None = None) -> Edit:
        base = base or problem
        return cls(problem, base, Layout.of(base))

    def with_problem(self, problem: Problem) -> Edit:
        return replace(self, problem=problem)

    def replicate(self, names: Iterable[str], times: int, at: str = "existing") -> Edit:
        """As `replicate`, on the problem being edited."""
        _check_place(self.problem, at)
        names = set(names)
        edit = self
        originals = [m for m in self.problem.mission if m.name in names]
        taken = {m.name for m in self.problem.mission}
        copies: list[MissionTask] = []
        for j in range(2, times + 1):
            for m in originals:
                name = f"{m.name}_{j}"
                if name in taken:
                    raise TransformError(f"copy name {name!r} is already a mission task")
                taken.add(name)
                if at == "existing":
                    copies.append(replace(m, name=name))
                else:
                    edit, copy = edit._relocated(m, name, j)
                    copies.append(copy)
        p = edit.problem
        return edit.with_problem(replace(p, mission=(*p.mission, *copies)))

    def clone(
        self, templates: Iterable[str], times: int, at: str | tuple[str, ...] = "existing"
    ) -> Edit:
        """As `clone`, on the problem being edited."""
        _check_place(self.problem, at)
        templates = set(templates)
        edit = self
        p = self.problem
        taken = set(p.robot)
        clones: list[Robot] = []
        limits, areas = [], []
        for j in range(2, times + 1):
            for r in p.robots:
                if r.name not in templates:
                    continue
                name = f"{r.name}_{j}"
                if name in taken:
                    raise TransformError(f"clone name {name!r} is already a robot")
                taken.add(name)
                if at == "existing":
                    start = r.start
                elif at == "generated":
                    edit, start = edit._twin(r.start, j)
                else:
                    start = at[(j - 2) % len(at)]
                clones.append(replace(r, name=name, start=start))
                c = p.constraints
                limits += [replace(t, robot=name) for t in c.task_limits if t.robot == r.name]
                areas += [replace(a, robot=name) for a in c.areas if a.robot == r.name]
        q = edit.problem
        c = q.constraints
        return edit.with_problem(
            replace(
                q,
                robots=(*q.robots, *clones),
                constraints=replace(
                    c, task_limits=(*c.task_limits, *limits), areas=(*c.areas, *areas)
                ),
            )
        )

    def finish(self, name: str | None = None) -> Problem:
        """The edited problem (renamed, if given), with the paths its twins need."""
        p = self.problem
        return replace(p, name=name or p.name, paths=(*p.paths, *self._twin_paths()))

    # ---- wings

    def _twin(self, location: str, wing: int) -> tuple[Edit, str]:
        name = f"{location}_{wing}"
        if name in self.twins:
            return self, name
        if name in self.problem.location:
            raise TransformError(f"generated location name {name!r} is already a location")
        original = self.base.location[location]
        dx, dy = self.layout.offset(wing)
        twin = Location(
            name,
            original.x + dx,
            original.y + dy,
            f"{original.description or location} (wing {wing})",
        )
        p = self.problem
        return (
            replace(
                self,
                problem=replace(p, locations=(*p.locations, twin)),
                twins={**self.twins, name: (location, wing)},
            ),
            name,
        )

    def _relocated(self, m: MissionTask, name: str, wing: int) -> tuple[Edit, MissionTask]:
        """Copy `name` of mission task m with every instance at the twin of its location."""
        p = self.problem
        instances = expand_mission(replace(p, mission=(m,))).instances
        task = p.task[m.task]
        if isinstance(task, AtomicTask):
            edit, twin = self._twin(instances[0].location, wing)
            return edit, replace(m, name=name, form="atomic_at", location=twin, locations=None)
        if m.form == "compound_at":  # one location for every instance: keep the form
            edit, twin = self._twin(instances[0].location, wing)
            return edit, replace(m, name=name, location=twin)
        per_child: list[set[str]] = [set() for _ in task.subtasks]
        for inst in instances:
            per_child[int(inst.id.split("/")[1])].add(inst.location)
        edit, locations = self, []
        for i, found in enumerate(per_child):
            if len(found) != 1:
                raise TransformError(
                    f"cannot generate locations for copies of {m.name!r}: its subtask {i} has "
                    f"instances at {len(found)} locations ({', '.join(sorted(found))}); "
                    "use at: existing"
                )
            edit, twin = edit._twin(found.pop(), wing)
            locations.append(twin)
        copy = replace(
            m, name=name, form="compound_at_list", location=None, locations=tuple(locations)
        )
        return edit, copy

    def _twin_paths(self) -> tuple[Edge, ...]:
        """Given paths for every pair with a twin whose originals have a given distance."""
        if not self.twins:
            return ()
        p, base = self.problem, self.base
        used = {r.start for r in p.robots}
        used |= {m.location for m in p.mission if m.location}
        used |= {x for m in p.mission for x in m.locations or () if x}
        used |= {t.location for t in p.tasks if t.location}
        names = sorted(used, key=[x.name for x in p.locations].index)

        def origin(name: str) -> tuple[str, int]:
            return self.twins.get(name, (name, 1))

        paths = []
        for a in names:
            for b in names:
                if a == b or (a not in self.twins and b not in self.twins):
                    continue
                (oa, wa), (ob, wb) = origin(a), origin(b)
                if oa == ob:
                    distance = 0.0
                elif (oa, ob) in base.path:
                    distance = base.path[(oa, ob)]
                elif (ob, oa) in base.path:
                    distance = base.path[(ob, oa)]
                else:
                    continue  # no given distance: the geometry of the twin coordinates decides
                shift = math.dist(self.layout.offset(wa), self.layout.offset(wb))
                paths.append(Edge(a, b, distance + math.ceil(round(shift, 6))))
        return tuple(paths)


def _check_place(problem: Problem, at: str | tuple[str, ...]) -> None:
    if at == "generated" and problem.constraints.areas:
        raise PlaceError(
            "at: generated cannot be combined with work areas (the problem has "
            f"{len(problem.constraints.areas)}); use at: existing"
        )
    if isinstance(at, str) and at not in PLACES:
        raise PlaceError(f"unknown place {at!r}; choose one of {', '.join(PLACES)}")
    if isinstance(at, tuple):
        unknown = [x for x in at if x not in problem.location]
        if unknown or not at:
            raise PlaceError(f"unknown start location {(unknown or ['(none)'])[0]!r}")
