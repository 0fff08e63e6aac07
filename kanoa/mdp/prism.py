"""PRISM MDPs of one cluster job: the one place that chooses the encoding.

Under `kanoa`, kanoa/mdp/prism_kanoa.py (`full`, `blocked`, `compact`), or, when some step recovers
from a failed attempt (spec §8: `retry`, `help`), kanoa/mdp/prism_recovery.py, whose model branches
on each attempt's outcome; under `kanoa-2022`, kanoa/mdp/prism_2022.py. They share the naming of
kanoa/mdp/prism_names.py.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from kanoa.mdp.prism_2022 import NAMING_2022, build_mdp_2022
from kanoa.mdp.prism_kanoa import NAMING, VARIANTS, build_kanoa_mdp
from kanoa.mdp.prism_names import PrismModel, prism_ids
from kanoa.mdp.prism_recovery import build_recovery_mdp
from kanoa.schedule import Job, PlanStep

__all__ = ["NAMING", "VARIANTS", "build_mdp", "robot_ids", "steps_from_path"]


def build_mdp(job: Job, *, reduced: bool = True, variant: str | None = None) -> PrismModel:
    """The cluster MDP under the job's semantics. `reduced=False` gives the unreduced,
    paper-style model that the reductions are tested against; `variant` picks one encoding
    of the kanoa semantics by name (kanoa/mdp/prism_kanoa.py). A job whose steps recover from
    failure has one encoding, the recovery model."""
    if job.semantics.name == "kanoa-2022":
        return build_mdp_2022(job, reduced=reduced)
    if job.recovers and variant is None:
        return build_recovery_mdp(job)
    return build_kanoa_mdp(job, variant or ("compact" if reduced else "full"))


def robot_ids(job: Job) -> dict[str, str]:
    """Robot -> its PRISM id in the job's models (its variables are `<id>_order`, `<id>_t`)."""
    if job.semantics.name == "kanoa-2022":
        return prism_ids(job, NAMING_2022).robot
    return prism_ids(job, NAMING).robot


def steps_from_path(
    job: Job, path: Iterable[tuple[str | None, Mapping[str, Any]]]
) -> dict[str, tuple[PlanStep, ...]]:
    """Read each robot's step times off the policy's path: when a robot's order index moves
    on, its clock holds the end of that step (both encodings keep the clock that way)."""
    ends: dict[str, list[int]] = {r.robot: [] for r in job.robots}
    last: dict[str, int] = {r.robot: 0 for r in job.robots}
    ids = robot_ids(job)  # the model's own names: indexed when readable ones would clash
    for _, values in path:
        for r in job.robots:
            rid = ids[r.robot]
            k = int(values[f"{rid}_order"])
            while last[r.robot] < k:
                ends[r.robot].append(int(values[f"{rid}_t"]))
                last[r.robot] += 1
    out = {}
    for r in job.robots:
        if len(ends[r.robot]) != len(r.steps):
            raise ValueError(f"the policy's path does not finish the order of {r.robot}")
        steps, depart = [], r.available
        for step, end in zip(r.steps, ends[r.robot], strict=True):
            arrive = depart + step.travel
            start = end - step.duration
            steps.append(
                PlanStep(step.instance, step.type, step.location, depart, arrive, start, end)
            )
            depart = end
        out[r.robot] = tuple(steps)
    return out
