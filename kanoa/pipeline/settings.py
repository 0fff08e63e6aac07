"""What a solve is asked to do (kanoa.pipeline.solving.solve): the search's settings and what
the pipeline adds around them. Light to import: the sweep reader and the command line check
settings without loading the search's libraries."""

from __future__ import annotations

from dataclasses import dataclass

from kanoa.exact import DEFAULT_MAX_CANDIDATES
from kanoa.search import Settings

RELAXATIONS = ("constraints", "drop-critical")  # when nothing is feasible (relaxation.py)
# what a front may be scored against besides a front file: the enumerated front, the best
# known of earlier runs (points the caller gives), the first while the enumeration applies,
# the exact strategy's
REFERENCE_KINDS = ("exact", "best-known", "exact-or-best-known", "certified")


@dataclass(frozen=True)
class SolveSettings:
    """Everything a solve is asked to do; validated where it is read (the command line, a
    sweep file), so one run of either is the same solve."""

    search: Settings = Settings()  # strategy, sizes, search seed, time limit, builder
    semantics: str = "kanoa"
    roadmap_seed: int = 1  # OMPL's, for worlds with obstacles (kanoa check --roadmap-seed)
    max_candidates: int = DEFAULT_MAX_CANDIDATES  # exhaustive: most candidates enumerated
    relax: str | None = None  # one of RELAXATIONS: when nothing is feasible
    bound_seconds: float | None = None  # after the search, prove each objective's bound
    # what the front is scored against: one of REFERENCE_KINDS, or the label of the points
    # given to `solve` (a front file's name)
    reference: str | None = None
