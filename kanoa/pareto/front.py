"""Evaluated candidates and their Pareto front: the non-dominated subset, the hypervolume and
its reference point."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pymoo.indicators.hv import HV

from kanoa.mdp import Evaluation
from kanoa.schedule import Allocation, Objectives, Orders

MARGIN = 0.1  # of each objective's range, added to the nadir for the hypervolume reference
Vector = tuple[float, float, float]  # failure probability, idle, travel


def rounded(v: Vector) -> Vector:
    """An objective vector rounded as plans are compared (failure 1e-9, idle and travel
    1e-6)."""
    return (round(v[0], 9), round(v[1], 6), round(v[2], 6))


@dataclass(frozen=True)
class Candidate:
    """One evaluated candidate."""

    index: int
    generation: int
    genes: tuple[float, ...]
    allocation: Allocation
    orders: Orders
    feasible: bool
    objectives: Objectives | None
    reason: str | None
    cached_clusters: int
    clusters: int
    seconds: float
    evaluation: Evaluation | None = field(default=None, repr=False, compare=False)

    @property
    def vector(self) -> tuple[float, float, float] | None:
        o = self.objectives
        return None if o is None else (o.failure_probability, o.idle, o.travel)


def reference_point(points: Sequence[tuple[float, float, float]]) -> tuple[float, float, float]:
    """The hypervolume reference point of a search: the nadir of the feasible points it
    evaluated plus a tenth of each objective's range (of 1 where every point has the same
    value). It follows what the search saw, not the size of the world."""
    if not points:
        return (1.0, 1.0, 1.0)
    low = np.min(points, axis=0)
    high = np.max(points, axis=0)
    span = np.where(high > low, high - low, 1.0)
    return tuple(float(x) for x in high + MARGIN * span)  # type: ignore[return-value]


def evaluated_reference(candidates: Sequence[Candidate]) -> tuple[float, float, float]:
    return reference_point([c.vector for c in candidates if c.feasible and c.vector is not None])


def non_dominated_indices(points: Sequence[tuple[float, ...]]) -> list[int]:
    """Indices of the points no other point dominates (all objectives minimised), in order.
    In lexicographic order a point's dominators come before it, and whatever dominates it
    is dominated by, or is, a point kept: so each point is compared with the kept ones only
    (the archive of a search holds thousands of candidates; its front, a few dozen)."""
    kept: list[tuple[float, ...]] = []
    keep = []
    for i in sorted(range(len(points)), key=lambda k: points[k]):
        p = points[i]
        if not any(q != p and all(a <= b for a, b in zip(q, p, strict=True)) for q in kept):
            kept.append(p)
            keep.append(i)
    return sorted(keep)


def pareto_front(candidates: Sequence[Candidate]) -> tuple[Candidate, ...]:
    """The non-dominated feasible candidates, one per distinct objective vector, by failure."""
    best: dict[tuple[float, float, float], Candidate] = {}
    for c in candidates:
        if c.feasible and c.vector is not None:
            best.setdefault(rounded(c.vector), c)
    keys = list(best)
    front = [best[keys[i]] for i in non_dominated_indices(keys)]
    return tuple(sorted(front, key=lambda c: rounded(c.vector)))  # type: ignore[arg-type]


def hypervolume(front: Sequence[Candidate], ref: tuple[float, float, float]) -> float:
    """The hypervolume of the front in the box from its ideal point (the least value of each
    objective, which the front attains) to `ref`, scaled so that the box is 1: in [0, 1]."""
    vectors = [c.vector for c in front if c.vector is not None]
    if not vectors:
        return 0.0
    points = np.array(vectors, dtype=float)
    ideal = points.min(axis=0)
    span = np.array(ref) - ideal
    if np.any(span <= 0):
        return 0.0
    scaled = (points - ideal) / span
    scaled = scaled[np.all(scaled < 1.0, axis=1)]
    return float(HV(ref_point=np.ones(3))(scaled)) if len(scaled) else 0.0
