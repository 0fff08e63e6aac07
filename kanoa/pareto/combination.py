"""Fronts of independent parts combined: a plan of the problem is one plan per part, its success
the product of theirs, its idle and travel their sums (kanoa.schedule.parts). The combined front is
the non-dominated set of those sums; what each point carries (a payload, a tuple) is concatenated,
part after part.

Points are compared within spec §9's tolerances: products of the same factors in another order
differ in their last bits, and must not make a dominated point look better.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

# success (maximised), idle, travel, payload (a tuple, concatenated when points combine)
PartPoint = tuple[float, float, float, tuple[Any, ...]]


def key(success: float, idle: float, travel: float) -> tuple[float, float, float]:
    """A point as compared (all minimised)."""
    return (round(-success, 12), round(idle, 9), round(travel, 9))


def part_front(points: Iterable[PartPoint]) -> list[PartPoint]:
    """Points no other dominates (more success, less idle, less travel), the first of each
    value, by failure, then idle, then travel."""
    unique: dict[tuple[float, float, float], PartPoint] = {}
    for p in points:
        unique.setdefault(key(p[0], p[1], p[2]), p)
    kept: list[tuple[float, float, float]] = []
    for k in sorted(unique):  # sorted: a point can only be dominated by one before it
        if not any(q[0] <= k[0] and q[1] <= k[1] and q[2] <= k[2] for q in kept):
            kept.append(k)
    return [unique[k] for k in kept]


def combine(fronts: Sequence[Sequence[PartPoint]]) -> list[PartPoint]:
    """The non-dominated combinations of one point per front (none if a front is empty)."""
    combined: list[PartPoint] = [(1.0, 0.0, 0.0, ())]
    for front in fronts:
        combined = part_front(
            (s * s2, i + i2, t + t2, p + p2) for s, i, t, p in combined for s2, i2, t2, p2 in front
        )
        if not combined:
            break
    return combined
