"""The search region (kanoa/pareto/region.py) against its definition on a small grid: its boxes hold
exactly the vectors that no point weakly dominates, whatever the points and their order; with
boxes proven empty on the way, the open boxes still hold every vector that may hold a plan, and
only vectors that no point weakly dominates."""

from __future__ import annotations

import itertools

from branches import reached
from hypothesis import given
from hypothesis import strategies as st

from kanoa.pareto import Box, Region, add_point, add_points, mark_empty, whole_region

SIDE = 5  # the grid 0..4 in each objective, inside the whole region's box below 5
GRID = list(itertools.product(range(SIDE), repeat=3))
vectors = st.tuples(*[st.integers(0, SIDE - 1)] * 3)


def _inside(region: Region, z: tuple[int, ...], *, empty: bool) -> bool:
    return any(b.holds(z) for b in region.boxes if b.empty == empty)


def _weakly_dominated(z: tuple[int, ...], points: list[tuple[int, ...]]) -> bool:
    return any(all(p <= q for p, q in zip(pt, z, strict=True)) for pt in points)


def _incomparable(points: list[tuple[int, ...]]) -> bool:
    return any(
        not _weakly_dominated(a, [b]) and not _weakly_dominated(b, [a])
        for a in points
        for b in points
    )


# two lists in three have three points or more: one point, or a chain, only cuts a corner
# off the whole box, and the boxes interact once two points are incomparable (sampled_from,
# not one_of: one_of counts a strategy repeated once)
_MANY = st.lists(vectors, min_size=3, max_size=8)


@given(st.sampled_from([st.lists(vectors, max_size=8), _MANY, _MANY]).flatmap(lambda p: p))
def test_the_open_boxes_hold_what_no_point_weakly_dominates(points) -> None:
    region = add_points(whole_region((SIDE,) * 3), points)
    reached(_incomparable(points), "two incomparable points")
    for z in GRID:
        assert _inside(region, z, empty=False) == (not _weakly_dominated(z, points)), z
    # no box inside another
    for a, b in itertools.permutations(region.boxes, 2):
        assert not a.within(b), (a, b)


def _inside_box(box: Box) -> st.SearchStrategy[tuple[int, ...]]:
    """A vector of the grid that `box` holds (the boxes overlap: a point found in an open box
    may lie in one proven empty too)."""
    return st.tuples(*[st.integers(0, min(u, SIDE) - 1) for u in box.upper])


@given(st.lists(vectors, max_size=6), st.data())
def test_boxes_proven_empty_on_the_way(points, data) -> None:
    region = add_points(whole_region((SIDE,) * 3), points)
    gone: list[Box] = []
    split_empty = False
    for _ in range(data.draw(st.integers(1, 3))):
        if not region.open:
            break
        # mostly a box that holds some vector (open is sorted: the ones that hold nothing,
        # a bound 0, come first, and hypothesis draws the first most)
        holding = [b for b in region.open if min(b.upper) > 0]
        box = data.draw(st.sampled_from(holding or region.open))
        gone.append(box)
        region = mark_empty(region, box)
        # a point added later (where the solver found one) splits the empty boxes too: half the
        # time one inside a box proven empty, else one anywhere or none (sampled_from, not
        # one_of: one_of counts a strategy repeated once)
        proven = [b for b in region.boxes if b.empty and min(b.upper) > 0]
        inside = [st.sampled_from(proven).flatmap(_inside_box)] * 2 if proven else []
        more = data.draw(st.sampled_from([*inside, vectors, st.none()]).flatmap(lambda p: p))
        more = [] if more is None else [more]
        split_empty |= any(b.empty and b.holds(p) for b in region.boxes for p in more)
        points = points + more
        region = add_points(region, more)
    reached(split_empty, "a point added inside a box proven empty")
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
