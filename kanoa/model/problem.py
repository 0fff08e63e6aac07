"""The typed problem model: what a mission specification says, as frozen dataclasses.

Every element keeps the source positions of its fields in ``pos`` (excluded from equality), so
that validation and later stages can point at the offending token of the file.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property


@dataclass(frozen=True)
class Pos:
    """Where a token stands in its file (1-based line and column) and its text."""

    line: int
    column: int
    token: str


def _positions() -> Mapping[str, Pos]:
    return field(default_factory=dict, compare=False, repr=False, hash=False)


class ProblemError(Exception):
    """A defect in a problem: one line naming file, line, column and the offending token."""

    def __init__(self, message: str, file: str = "<problem>", pos: Pos | None = None) -> None:
        self.message = message
        self.file = file
        self.pos = pos
        super().__init__(str(self))

    @property
    def line(self) -> int | None:
        return self.pos.line if self.pos else None

    @property
    def column(self) -> int | None:
        return self.pos.column if self.pos else None

    def __str__(self) -> str:
        where = f"{self.file}:{self.pos.line}:{self.pos.column}" if self.pos else self.file
        return f"{where}: {self.message}"


@dataclass(frozen=True)
class Location:
    name: str
    x: float
    y: float
    description: str | None = None
    pos: Mapping[str, Pos] = _positions()


@dataclass(frozen=True)
class Path:
    """A directed, given distance between two locations."""

    source: str
    target: str
    distance: float
    pos: Mapping[str, Pos] = _positions()


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned rectangle robots cannot cross; corners are stored sorted."""

    name: str
    x0: float
    y0: float
    x1: float
    y1: float
    pos: Mapping[str, Pos] = _positions()

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True)
class AtomicTask:
    name: str
    robots_needed: int
    location: str | None = None
    critical: bool | None = None
    description: str | None = None
    pos: Mapping[str, Pos] = _positions()


@dataclass(frozen=True)
class CompoundTask:
    name: str
    subtasks: tuple[str, ...]
    location: str | None = None
    critical: bool | None = None
    ordered: bool = False
    consecutive: bool = False
    description: str | None = None
    pos: Mapping[str, Pos] = _positions()


Task = AtomicTask | CompoundTask


@dataclass(frozen=True)
class Recovery:
    """What a robot does after a failed attempt of a task (spec §8): `retry` up to `amount`
    more attempts, `help` (a person fixes it in `amount` time units), or `continue` (the
    instance has failed; the default)."""

    kind: str  # "retry", "help" or "continue"
    amount: int = 0
    pos: Mapping[str, Pos] = _positions()


CONTINUE = Recovery("continue")


@dataclass(frozen=True)
class Capability:
    """What a robot needs to do one atomic task type: time and probability of success, and
    its recovery after a failed attempt."""

    task: str
    time: float
    success: float
    pos: Mapping[str, Pos] = _positions()
    recovery: Recovery = CONTINUE


@dataclass(frozen=True)
class Robot:
    name: str
    start: str
    velocity: float
    capabilities: tuple[Capability, ...]
    pos: Mapping[str, Pos] = _positions()
    available: int = 0  # when it is free at its start (a replanned mission's robots: later)

    @cached_property
    def skills(self) -> dict[str, Capability]:
        return {c.task: c for c in self.capabilities}

    def can_do(self, task: str) -> bool:
        return task in self.skills


# The seven mission-task forms of the language.
MISSION_FORMS = (
    "atomic",  # m1: at1_move                   (the atomic task's own location)
    "atomic_at",  # m1: atomic task at1_move at room1
    "compound",  # m3: compound task ct2          (locations as specified)
    "compound_at",  # m3: compound task ct2 at room2
    "compound_at_list",  # m3: compound task ct2 at [room2, room3]
    "compound_at_but",  # m3: compound task ct2 at room2 but [-, room3]
    "compound_as_specified_but",  # m3: compound task ct2 as specified but [-, room3]
)


@dataclass(frozen=True)
class MissionTask:
    """One line of the Mission section.

    ``location`` is the single ``at ID``; ``locations`` holds the per-subtask list of
    ``at [...]`` or ``but [...]`` (None for a ``-`` entry); ``window`` is ``window [E, L]``
    (spec §7): every instance of the task starts at or after E and ends at or before L.
    """

    name: str
    task: str
    form: str
    location: str | None = None
    locations: tuple[str | None, ...] | None = None
    criticality: str | None = None
    description: str | None = None
    window: tuple[int, int] | None = None
    pos: Mapping[str, Pos] = _positions()


@dataclass(frozen=True)
class Area:
    """A work-area bound on one axis, for one robot or (robot None) for all robots."""

    robot: str | None
    axis: str
    low: float = -math.inf
    high: float = math.inf
    low_strict: bool = False
    high_strict: bool = False
    pos: Mapping[str, Pos] = _positions()

    def contains(self, x: float, y: float) -> bool:
        v = x if self.axis == "x" else y
        above = v > self.low if self.low_strict else v >= self.low
        below = v < self.high if self.high_strict else v <= self.high
        return above and below

    def applies_to(self, robot: str) -> bool:
        return self.robot is None or self.robot == robot


@dataclass(frozen=True)
class Assignment:
    """``allocate task T to robot R``: T is a mission task or an atomic task type."""

    task: str
    robot: str
    pos: Mapping[str, Pos] = _positions()


@dataclass(frozen=True)
class TaskLimit:
    """``limit max number of tasks ...``: robot None means every robot."""

    robot: str | None
    limit: int
    pos: Mapping[str, Pos] = _positions()


@dataclass(frozen=True)
class Constraints:
    time_available: int | None = None
    max_idle: int | None = None
    all_deployed: bool = False
    areas: tuple[Area, ...] = ()
    assignments: tuple[Assignment, ...] = ()
    task_limits: tuple[TaskLimit, ...] = ()
    min_success: float | None = None
    # Search defaults of the `system:` lines; a command line or sweep may override them.
    allocations: int | None = None
    population: int | None = None
    evaluations: int | None = None
    pos: Mapping[str, Pos] = _positions()

    def task_limit(self, robot: str) -> int | None:
        """The tightest limit on the number of instances `robot` may get, if any."""
        limits = [t.limit for t in self.task_limits if t.robot in (None, robot)]
        return min(limits) if limits else None


@dataclass(frozen=True)
class Problem:
    name: str
    locations: tuple[Location, ...]
    paths: tuple[Path, ...]
    obstacles: tuple[Obstacle, ...]
    tasks: tuple[Task, ...]
    robots: tuple[Robot, ...]
    mission: tuple[MissionTask, ...]
    constraints: Constraints = Constraints()
    file: str = field(default="<problem>", compare=False)
    # A mission under way (kanoa/pipeline/replanning.py): instances already done, left out of the
    # expanded mission, and the earliest start of others (their done predecessors' ends).
    done: frozenset[str] = frozenset()
    release: tuple[tuple[str, int], ...] = ()
    # (instance, robot): the robot may not do it (it did part of its consecutive task, and
    # doing more of it later would split the task in its list)
    excluded: tuple[tuple[str, str], ...] = ()

    @cached_property
    def location(self) -> dict[str, Location]:
        return {loc.name: loc for loc in self.locations}

    @cached_property
    def task(self) -> dict[str, Task]:
        return {t.name: t for t in self.tasks}

    @cached_property
    def robot(self) -> dict[str, Robot]:
        return {r.name: r for r in self.robots}

    @cached_property
    def path(self) -> dict[tuple[str, str], float]:
        return {(p.source, p.target): p.distance for p in self.paths}

    def capable_robots(self, task: str) -> tuple[str, ...]:
        return tuple(r.name for r in self.robots if r.can_do(task))

    def leaf_types(self, task: str) -> Iterator[str]:
        """The atomic task types below `task`, depth first (assumes no cycles)."""
        t = self.task[task]
        if isinstance(t, AtomicTask):
            yield t.name
        else:
            for sub in t.subtasks:
                yield from self.leaf_types(sub)

    def error(self, message: str, pos: Pos | None = None) -> ProblemError:
        return ProblemError(message, self.file, pos)


def first_error(errors: Iterable[ProblemError]) -> ProblemError | None:
    """The error that stands first in the file (errors without a position come last)."""
    return min(
        errors,
        key=lambda e: (e.pos is None, e.line or 0, e.column or 0),
        default=None,
    )
