"""PRISM MDPs of one cluster job: the one place that chooses the encoding.

Under `kanoa`, kanoa/mdp_kanoa.py (`full`, `blocked`, `compact`), or, when some step recovers
from a failed attempt (spec §8: `retry`, `help`), kanoa/mdp_recovery.py, whose model branches
on each attempt's outcome; under `kanoa-2022`, kanoa/mdp_2022.py. They share the naming of
kanoa/prism_names.py.
"""

from __future__ import annotations

from kanoa.mdp_2022 import NAMING_2022, build_mdp_2022
from kanoa.mdp_kanoa import NAMING, VARIANTS, build_kanoa_mdp
from kanoa.mdp_recovery import build_recovery_mdp
from kanoa.prism_names import PrismModel, prism_ids
from kanoa.semantics import Job

__all__ = ["NAMING", "VARIANTS", "build_mdp", "robot_ids"]


def build_mdp(job: Job, *, reduced: bool = True, variant: str | None = None) -> PrismModel:
    """The cluster MDP under the job's semantics. `reduced=False` gives the unreduced,
    paper-style model that the reductions are tested against; `variant` picks one encoding
    of the kanoa semantics by name (kanoa/mdp_kanoa.py). A job whose steps recover from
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
