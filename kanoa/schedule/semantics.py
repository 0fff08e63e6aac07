"""Scheduling semantics and the scheduling job of one cluster.

`kanoa` is the semantics of ../shared/spec/semantics.md §3-5. `kanoa-2022` reproduces the
original tool's published numbers: velocity ignored (travel time = integer part of the
distance), task times truncated, travel cost = 1 + the sum of rounded-up hop distances, the
ordered guard on the predecessor robot's current clock, max idle fixed at 30, consecutive
groups not enforced in orders.

A `Job` is everything a scheduler needs for one cluster: each robot's steps in order with
travel and task times already in integer time units, the ordering constraints among the
cluster's instances, and the time limits. The MDP builder and any independent check read the
same job, so they cannot disagree about times.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

from kanoa.model import Distances, Mission, Problem, travel_time
from kanoa.schedule.allocate import Allocation
from kanoa.schedule.cluster import Cluster
from kanoa.schedule.orders import Orders


@dataclass(frozen=True)
class Semantics:
    name: str
    velocity: bool  # travel time uses the robot's velocity (else: integer part of distance)
    round_up_times: bool  # task durations rounded up (else truncated)
    travel_offset: int  # added once to the total travel of an evaluation
    fixed_max_idle: int | None  # max idle per robot regardless of the problem
    predecessor_clock: bool  # ordered guard on the predecessor robot's current clock
    consecutive: bool  # consecutive groups enforced in robot orders

    def travel_time(self, distance: float, velocity: float) -> int:
        if self.velocity:
            return travel_time(distance, velocity)
        return int(distance)

    def duration(self, time: float) -> int:
        return math.ceil(round(time, 9)) if self.round_up_times else int(time)

    def hop_cost(self, distance: float) -> float:
        """What one hop adds to the travel objective."""
        return distance if self.velocity else float(math.ceil(distance))

    def max_idle(self, problem: Problem) -> int | None:
        if self.fixed_max_idle is not None:
            return self.fixed_max_idle
        return problem.constraints.max_idle


KANOA = Semantics("kanoa", True, True, 0, None, False, True)
KANOA_2022 = Semantics("kanoa-2022", False, False, 1, 30, True, False)
SEMANTICS: Mapping[str, Semantics] = {s.name: s for s in (KANOA, KANOA_2022)}


def semantics_named(name: str) -> Semantics:
    try:
        return SEMANTICS[name]
    except KeyError:
        raise ValueError(
            f"unknown semantics {name!r}; choose one of {', '.join(SEMANTICS)}"
        ) from None


def check_supported(problem: Problem, semantics: Semantics) -> None:
    """Raise the ProblemError of the first construct of the problem that the semantics has no
    meaning for: time windows (spec §7) and recovery after failure (§8) exist only under
    `kanoa`."""
    if not semantics.predecessor_clock:
        return
    for m in problem.mission:
        if m.window is not None:
            raise problem.error(
                f"window of {m.name}: time windows need the kanoa semantics, not {semantics.name}",
                m.pos.get("window"),
            )
    for r in problem.robots:
        if r.available:
            raise problem.error(
                f"robot {r.name} is free from {r.available}: a mission under way needs the "
                f"kanoa semantics, not {semantics.name}"
            )
        for c in r.capabilities:
            if c.recovery.kind != "continue":
                raise problem.error(
                    f"'on failure: {c.recovery.kind}' of {r.name} doing {c.task}: recovery "
                    f"after failure needs the kanoa semantics, not {semantics.name}",
                    c.recovery.pos.get("kind"),
                )


@dataclass(frozen=True)
class Step:
    """One instance in a robot's order, with the times this robot needs for it."""

    instance: str
    type: str
    location: str
    previous: str  # where the robot comes from
    distance: float  # hop distance previous -> location
    travel: int  # travel time
    duration: int  # task time
    success: float  # probability that this robot's part succeeds
    recovery: tuple[str, int] = ("continue", 0)  # after a failed attempt (spec §8)


@dataclass(frozen=True)
class RobotSteps:
    robot: str
    start: str
    steps: tuple[Step, ...]
    available: int = 0  # when it is free at its start

    @property
    def travel_cost(self) -> float:
        return sum(s.distance for s in self.steps)


@dataclass(frozen=True)
class Job:
    """One cluster to schedule under one semantics."""

    semantics: Semantics
    robots: tuple[RobotSteps, ...]
    predecessors: Mapping[str, frozenset[str]]  # per instance of the job (within the job)
    partners: Mapping[str, tuple[str, ...]]  # per instance, its robots in job robot order
    time_available: int
    max_idle: int | None
    # per instance with a time window (spec §7): (opens, closes)
    windows: Mapping[str, tuple[int, int]] = field(default_factory=dict)

    def opens(self, instance: str) -> int:
        """The earliest time the instance may start."""
        window = self.windows.get(instance)
        return window[0] if window else 0

    def deadline(self, instance: str) -> int:
        """The time by which each of the instance's robots must have ended it."""
        window = self.windows.get(instance)
        return min(window[1], self.time_available) if window else self.time_available

    @cached_property
    def recovers(self) -> bool:
        """Some step recovers from a failed attempt other than by going on (spec §8)."""
        return any(
            s.recovery[0] == "help" or (s.recovery[0] == "retry" and s.recovery[1] > 0)
            for r in self.robots
            for s in r.steps
        )

    @cached_property
    def instances(self) -> tuple[str, ...]:
        """The job's instances, in the order they first appear in robot orders."""
        return tuple(dict.fromkeys(s.instance for r in self.robots for s in r.steps))

    @cached_property
    def step_of(self) -> dict[tuple[str, str], tuple[int, Step]]:
        """(robot, instance) -> (index in the robot's order, step)."""
        return {(r.robot, s.instance): (k, s) for r in self.robots for k, s in enumerate(r.steps)}

    @cached_property
    def awaited(self) -> tuple[str, ...]:
        """Instances that some other instance must wait for, in job order."""
        needed = {p for ps in self.predecessors.values() for p in ps}
        return tuple(i for i in self.instances if i in needed)

    @property
    def travel_cost(self) -> float:
        return sum(r.travel_cost for r in self.robots)


def make_job(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    allocation: Allocation,
    cluster: Cluster,
    orders: Orders,
    semantics: Semantics,
) -> Job:
    """The scheduling job of one cluster for the given robot orders."""
    robots = [
        robot_steps(problem, mission, distances, name, orders.of.get(name, ()), semantics)
        for name in cluster.robots
    ]
    inside = {i for r in robots for i in (s.instance for s in r.steps)}
    order = {r: k for k, r in enumerate(cluster.robots)}
    partners = {i: tuple(sorted(allocation.of[i], key=order.__getitem__)) for i in sorted(inside)}
    predecessors = {i: frozenset(p for p in mission.predecessors[i] if p in inside) for i in inside}
    windows = {i: w for i in sorted(inside) if (w := mission.instance[i].window) is not None}
    if windows:
        check_supported(problem, semantics)
    time_available = problem.constraints.time_available
    if time_available is None:
        # No limit given: every schedule without deadlock ends by the serial sum of all work
        # after the last window opens.
        latest_open = max(
            [*(w[0] for w in windows.values()), *(r.available for r in robots)], default=0
        )
        time_available = latest_open + sum(s.travel + s.duration for r in robots for s in r.steps)
    return Job(
        semantics,
        tuple(robots),
        predecessors,
        partners,
        time_available,
        semantics.max_idle(problem),
        windows,
    )


def robot_steps(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    name: str,
    order: Sequence[str],
    semantics: Semantics,
) -> RobotSteps:
    """One robot's steps along its order, from its start."""
    robot = problem.robot[name]
    here = robot.start
    steps = []
    for inst_id in order:
        inst = mission.instance[inst_id]
        distance = distances(here, inst.location)
        cap = robot.skills[inst.type]
        steps.append(
            Step(
                inst_id,
                inst.type,
                inst.location,
                here,
                semantics.hop_cost(distance),
                semantics.travel_time(distance, robot.velocity),
                semantics.duration(cap.time),
                cap.success,
                (cap.recovery.kind, cap.recovery.amount),
            )
        )
        here = inst.location
    return RobotSteps(name, robot.start, tuple(steps), robot.available)


@dataclass(frozen=True)
class Timing:
    """When a robot arrives at a step, starts and ends it."""

    arrive: int
    start: int
    end: int


def earliest_schedule(job: Job) -> dict[str, tuple[Timing, ...]] | None:
    """The earliest-start schedule of spec §4, with the job's time limits lifted: each step
    starts once all its robots have arrived, its predecessors have ended (an instance ends
    when its slowest robot does) and its window has opened (§7), each robot departs when its
    previous step ends. None when
    the orders wait on each other (a deadlock). Under `kanoa` it is optimal for every objective;
    the `kanoa-2022` ordered guard makes schedules depend on the firing order instead."""
    position = dict.fromkeys((r.robot for r in job.robots), 0)
    free = {r.robot: r.available for r in job.robots}  # when each is free where it is
    ended: dict[str, int] = {}
    out: dict[str, list[Timing]] = {r.robot: [] for r in job.robots}
    steps = {r.robot: r.steps for r in job.robots}
    left = sum(len(s) for s in steps.values())
    while left:
        fired = False
        for r in position:
            k = position[r]
            if k == len(steps[r]):
                continue
            inst = steps[r][k].instance
            partners = job.partners[inst]
            if (
                any(position[q] != job.step_of[q, inst][0] for q in partners)
                or not job.predecessors[inst] <= ended.keys()
            ):
                continue
            arrivals = {q: free[q] + job.step_of[q, inst][1].travel for q in partners}
            start = max(
                [*arrivals.values(), *(ended[p] for p in job.predecessors[inst]), job.opens(inst)]
            )
            for q in partners:
                end = start + job.step_of[q, inst][1].duration
                out[q].append(Timing(arrivals[q], start, end))
                free[q] = end
                position[q] += 1
            ended[inst] = max(free[q] for q in partners)
            left -= len(partners)
            fired = True
        if not fired:
            return None
    return {r: tuple(t) for r, t in out.items()}


def lateness(job: Job, schedule: Mapping[str, Sequence[Timing]]) -> float:
    """How far the schedule's latest end exceeds its deadline (the time available, or the
    step's window if it closes earlier), relative to that deadline; 0 when every step is in
    time."""
    late = 0.0
    for r in job.robots:
        for step, t in zip(r.steps, schedule[r.robot], strict=True):
            deadline = job.deadline(step.instance)
            if t.end > deadline:
                late = max(late, (t.end - deadline) / max(deadline, 1))
    return late


def missed_window(job: Job, schedule: Mapping[str, Sequence[Timing]]) -> tuple[str, int] | None:
    """The windowed instance the schedule ends furthest past its window's close (and that
    end), if any does."""
    worst: tuple[int, str, int] | None = None
    for r in job.robots:
        for step, t in zip(r.steps, schedule[r.robot], strict=True):
            window = job.windows.get(step.instance)
            if window and t.end > window[1] and (worst is None or t.end - window[1] > worst[0]):
                worst = (t.end - window[1], step.instance, t.end)
    return None if worst is None else (worst[1], worst[2])
