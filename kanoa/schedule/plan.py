"""Plans: the timed schedule Storm's optimal policy follows, and the plan file of spec §6."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from kanoa.schedule.semantics import Job

PLAN_FORMAT = "kanoa-plan/1"


@dataclass(frozen=True)
class PlanStep:
    instance: str
    type: str
    location: str
    depart: int
    arrive: int
    start: int
    end: int

    def to_json(self) -> dict[str, Any]:
        return {
            "instance": self.instance,
            "type": self.type,
            "location": self.location,
            "depart": self.depart,
            "arrive": self.arrive,
            "start": self.start,
            "end": self.end,
        }


@dataclass(frozen=True)
class Objectives:
    failure_probability: float
    idle: float
    travel: float

    def close_to(self, other: Objectives, tol: float = 1e-9) -> bool:
        return (
            math.isclose(self.failure_probability, other.failure_probability, abs_tol=tol)
            and math.isclose(self.idle, other.idle, abs_tol=1e-6)
            and math.isclose(self.travel, other.travel, abs_tol=1e-6)
        )


@dataclass(frozen=True)
class Plan:
    problem: str
    semantics: str
    objectives: Objectives
    robots: tuple[tuple[str, tuple[PlanStep, ...]], ...]
    recovery: bool = False  # spec §8: expected objectives over the failure-free steps

    def to_json(self) -> dict[str, Any]:
        o = self.objectives
        recovery = {"recovery": True} if self.recovery else {}
        return {
            "format": PLAN_FORMAT,
            "problem": self.problem,
            "semantics": self.semantics,
            **recovery,
            "feasible": True,
            "objectives": {
                "failure_probability": o.failure_probability,
                "idle": _number(o.idle),
                "travel": _number(o.travel),
            },
            "robots": {robot: [s.to_json() for s in steps] for robot, steps in self.robots},
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Plan:
        """The inverse of `to_json` (a plan file or a logged front point's plan)."""
        o = data["objectives"]
        return cls(
            data["problem"],
            data["semantics"],
            Objectives(o["failure_probability"], o["idle"], o["travel"]),
            tuple(
                (robot, tuple(PlanStep(**step) for step in steps))
                for robot, steps in data["robots"].items()
            ),
            recovery=bool(data.get("recovery", False)),
        )


def _number(x: float) -> int | float:
    return round(x) if math.isclose(x, round(x), abs_tol=1e-9) else x


def objectives_of(jobs: Iterable[Job], steps: Mapping[str, tuple[PlanStep, ...]]) -> Objectives:
    """Spec §5 computed from the steps: every (robot, step) contributes its success factor,
    idle is start - arrive, travel the hop distances."""
    success, idle, travel = 1.0, 0.0, 0.0
    offset = 0
    for job in jobs:
        offset = job.semantics.travel_offset
        for r in job.robots:
            for step, planned in zip(r.steps, steps[r.robot], strict=True):
                success *= step.success
                idle += planned.start - planned.arrive
                travel += step.distance
    return Objectives(1.0 - success, idle, travel + offset)
