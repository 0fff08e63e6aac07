"""The search region (kanoa/region.py) against its definition on a small grid: its boxes hold
exactly the vectors that no point weakly dominates, whatever the points and their order; with
boxes proven empty on the way, the open boxes still hold every vector that may hold a plan, and
only vectors that no point weakly dominates."""

from __future__ import annotations

import itertools

from hypothesis import given
from hypothesis import strategies as st

from kanoa.region import Box, Region, add_point, add_points, mark_empty, whole_region

SIDE = 5  # the grid 0..4 in each objective, inside the whole region's box below 5
GRID = list(itertools.product(range(SIDE), repeat=3))
vectors = st.tuples(*[st.integers(0, SIDE - 1)] * 3)


def _inside(region: Region, z: tuple[int, ...], *, empty: bool) -> bool:
    return any(b.holds(z) for b in region.boxes if b.empty == empty)


def _weakly_dominated(z: tuple[int, ...], points: list[tuple[int, ...]]) -> bool:
    return any(all(p <= q for p, q in zip(pt, z, strict=True)) for pt in points)


@given(st.lists(vectors, max_size=8))
def test_the_open_boxes_hold_what_no_point_weakly_dominates(points) -> None:
    region = add_points(whole_region((SIDE,) * 3), points)
    for z in GRID:
        assert _inside(region, z, empty=False) == (not _weakly_dominated(z, points)), z
    # no box inside another
    for a, b in itertools.permutations(region.boxes, 2):
        assert not a.within(b), (a, b)


@given(st.lists(vectors, max_size=6), st.data())
def test_boxes_proven_empty_on_the_way(points, data) -> None:
    region = add_points(whole_region((SIDE,) * 3), points)
    gone: list[Box] = []
    while region.open and data.draw(st.booleans()):
        box = data.draw(st.sampled_from(region.open))
        gone.append(box)
        region = mark_empty(region, box)
        # a point added later (where the solver found one) splits the empty boxes too
        more = data.draw(st.lists(vectors, max_size=1))
        points = points + more
        region = add_points(region, more)
    for z in GRID:
        # what may still hold a plan is searched; what is searched may hold a new point
        possible = not _weakly_dominated(z, points) and not any(b.holds(z) for b in gone)
        if possible:
            assert _inside(region, z, empty=False), z
        if _inside(region, z, empty=False):
            assert not _weakly_dominated(z, points), z
    assert region.searched == (not region.open)


def test_one_point_leaves_three_boxes() -> None:
    region = add_point(whole_region((9, 9, 9)), (2, 3, 4))
    assert sorted(b.upper for b in region.boxes) == [(2, 9, 9), (9, 3, 9), (9, 9, 4)]
    assert [b.upper for b in region.open] == [(2, 9, 9), (9, 3, 9), (9, 9, 4)]
