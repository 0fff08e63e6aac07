"""The search region of a minimisation front: what no point found so far weakly dominates,
as a union of boxes given by their local upper bounds (Klamroth, Lacour and Vanderpooten,
"On the representation of the search region in multi-objective optimization", EJOR 2015).

A box u holds the integer vectors z with z < u in every objective. Each point p splits every
open box it lies in into one box per objective (u with u_j lowered to p_j); a box inside
another is redundant and dropped. The exact front's method (kanoa/exact/certified.py) asks each open
box for its lexicographic minimum, which is non-dominated (whatever dominates it lies in the
same box), so a solve either adds a point of the front or proves its box empty: no disjunction
of exclusions in any solve, which is what made the last proof of a front dear.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

Vector = tuple[int, ...]


@dataclass(frozen=True)
class Box:
    upper: Vector  # the box is every z with z < upper, objective by objective
    empty: bool = False  # proven to hold no feasible plan

    def holds(self, point: Sequence[int]) -> bool:
        return all(p < u for p, u in zip(point, self.upper, strict=True))

    def within(self, other: Box) -> bool:
        return all(a <= b for a, b in zip(self.upper, other.upper, strict=True))


@dataclass(frozen=True)
class Region:
    boxes: tuple[Box, ...]

    @property
    def open(self) -> tuple[Box, ...]:
        """The boxes still to search, smallest first in the first objective's bound."""
        return tuple(sorted((b for b in self.boxes if not b.empty), key=lambda b: b.upper))

    @property
    def searched(self) -> bool:
        """Every box is proven empty: the points hold the front."""
        return all(b.empty for b in self.boxes)


def whole_region(upper: Vector) -> Region:
    """Nothing found yet: one box below `upper` (beyond every plan's objectives)."""
    return Region((Box(tuple(upper)),))


def add_point(region: Region, point: Sequence[int]) -> Region:
    """The region without what `point` weakly dominates."""
    p = tuple(point)
    kept: list[Box] = []
    for box in region.boxes:
        if not box.holds(p):
            kept.append(box)
            continue
        for j in range(len(p)):
            kept.append(Box((*box.upper[:j], p[j], *box.upper[j + 1 :]), box.empty))
    return Region(_maximal(kept))


def add_points(region: Region, points: Iterable[Sequence[int]]) -> Region:
    for p in points:
        region = add_point(region, p)
    return region


def mark_empty(region: Region, box: Box) -> Region:
    """`box` holds no feasible plan; so does every box inside it."""
    done = Box(box.upper, empty=True)
    return Region(_maximal([done if b == box else b for b in region.boxes]))


def _maximal(boxes: Sequence[Box]) -> tuple[Box, ...]:
    """Without the boxes inside another (an open box inside an empty one is empty; any other
    box inside a larger one adds nothing to the union), one of each."""
    out: list[Box] = []
    for k, box in enumerate(boxes):
        inside = any(
            j != k
            and box.within(other)
            # of two equal boxes, the one proven empty stays, else the first
            and (box.upper != other.upper or (other.empty, -j) > (box.empty, -k))
            for j, other in enumerate(boxes)
        )
        if not inside:
            out.append(box)
    return tuple(out)
