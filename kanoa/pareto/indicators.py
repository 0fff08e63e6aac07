"""Quality of a front against a reference front (../shared/spec/semantics.md §9).

A reference front R is exact (every plan enumerated) or best known. Objectives are scaled by R's
ideal and nadir, x' = (x - ideal) / (nadir - ideal) (divisor 1 where they are equal), so that
the three objectives weigh alike whatever the world's size; on scaled points:

- hypervolume ratio: HV(found) / HV(R) against the reference point (1.1, 1.1, 1.1);
- IGD+ (Ishibuchi et al. 2015) of the found front against R;
- additive epsilon: the least e such that every point of R is weakly dominated by some found
  point shifted by -e in every objective;
- exact points: how many points of R the found front holds (failure probability within 1e-9,
  idle and travel within 1e-6).

moocore (pymoo's indicator library) computes the hypervolume, IGD+ and epsilon; the scaling and
the matching are the spec's. A front with every point of R has ratio 1, IGD+ 0, epsilon <= 0.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import moocore
import numpy as np

Point = tuple[float, float, float]  # failure probability, idle, travel
HV_REFERENCE = 1.1  # in every scaled objective
FAILURE_TOLERANCE = 1e-9
TIME_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Quality:
    hypervolume_ratio: float
    igd_plus: float | None  # None for an empty front
    epsilon: float | None  # None for an empty front
    exact_points: int
    reference_points: int
    # found points that no reference point dominates or equals: the reference misses them, so
    # it is not the exact front (a best-known one to rebuild), and a ratio of 1 against it
    # proves nothing
    beyond_reference: int = 0

    def to_json(self) -> dict[str, float | int | None]:
        return {
            "hypervolume_ratio": self.hypervolume_ratio,
            "igd_plus": self.igd_plus,
            "epsilon": self.epsilon,
            "exact_points": self.exact_points,
            "reference_points": self.reference_points,
            "beyond_reference": self.beyond_reference,
        }

    def __str__(self) -> str:
        igd = "-" if self.igd_plus is None else f"{self.igd_plus:.6f}"
        eps = "-" if self.epsilon is None else f"{self.epsilon:.6f}"
        beyond = (
            f"; {self.beyond_reference} beyond the reference (it is not the exact front)"
            if self.beyond_reference
            else ""
        )
        return (
            f"hypervolume ratio {self.hypervolume_ratio:.6f}, IGD+ {igd}, epsilon {eps}, "
            f"exact points {self.exact_points}/{self.reference_points}{beyond}"
        )


_TOLERANCES = (FAILURE_TOLERANCE, TIME_TOLERANCE, TIME_TOLERANCE)


def dominates(a: Point, b: Point) -> bool:
    """a is no worse than b in every objective and better in one, beyond the tolerances (a
    product of the same factors in another order differs in its last bits)."""
    no_worse = all(x <= y + e for x, y, e in zip(a, b, _TOLERANCES, strict=True))
    return no_worse and any(x < y - e for x, y, e in zip(a, b, _TOLERANCES, strict=True))


def non_dominated(points: Iterable[Point]) -> list[Point]:
    """The points no other point dominates, each once (equal within the tolerances), sorted."""
    kept: list[Point] = []
    for p in sorted(set(points)):
        if not any(dominates(q, p) or same_point(q, p) for q in kept):
            kept = [q for q in kept if not dominates(p, q)]
            kept.append(p)
    return sorted(kept)


def same_point(a: Point, b: Point) -> bool:
    return (
        math.isclose(a[0], b[0], abs_tol=FAILURE_TOLERANCE)
        and math.isclose(a[1], b[1], abs_tol=TIME_TOLERANCE)
        and math.isclose(a[2], b[2], abs_tol=TIME_TOLERANCE)
    )


def scaling(reference: Sequence[Point]) -> tuple[np.ndarray, np.ndarray]:
    """The reference's ideal and the divisors (nadir - ideal, or 1 where they are equal)."""
    r = np.asarray(reference, dtype=float)
    ideal, nadir = r.min(axis=0), r.max(axis=0)
    span = nadir - ideal
    return ideal, np.where(span > 0, span, 1.0)


def quality(found: Sequence[Point], reference: Sequence[Point]) -> Quality:
    """The indicators of `found` against `reference` (its non-dominated points are used)."""
    ref = non_dominated(reference)
    if not ref:
        raise ValueError("the reference front has no points")
    ideal, divisor = scaling(ref)
    r = (np.asarray(ref, dtype=float) - ideal) / divisor
    box = np.full(3, HV_REFERENCE)
    exact = sum(any(same_point(p, q) for q in found) for p in ref)
    if not found:
        return Quality(0.0, None, None, 0, len(ref))
    f = (np.asarray(found, dtype=float) - ideal) / divisor
    ratio = float(moocore.hypervolume(f, ref=box)) / float(moocore.hypervolume(r, ref=box))
    beyond = sum(
        not any(dominates(q, p) or same_point(q, p) for q in ref) for p in non_dominated(found)
    )
    return Quality(
        ratio,
        float(moocore.igd_plus(f, ref=r)),
        float(moocore.epsilon_additive(f, ref=r)),
        exact,
        len(ref),
        beyond,
    )
