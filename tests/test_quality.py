"""Front quality (kanoa/pareto/indicators.py, spec §9) against definitions written out here: the
hypervolume by inclusion-exclusion over the boxes, IGD+ and epsilon by their formulas."""

from __future__ import annotations

import itertools
import math
from operator import le

import pytest
from branches import reached
from hypothesis import given, settings
from hypothesis import strategies as st

from kanoa.pareto import Point, Quality, dominates, non_dominated, quality, same_point, scaling

# The exact front of four hospital copies (issue 13): failure 0.885614891 throughout.
F4 = 0.885614891
FOUR_COPIES = [
    (F4, 4.0, 228.0),
    (F4, 5.0, 227.0),
    (F4, 6.0, 226.0),
    (F4, 7.0, 225.0),
    (F4, 8.0, 224.0),
]


def scaled(points: list[Point], reference: list[Point]) -> list[tuple[float, ...]]:
    """Spec §9's scaling, written out: by the reference's ideal and nadir, divisor 1 where
    they are equal."""
    ideal = [min(r[i] for r in reference) for i in range(3)]
    nadir = [max(r[i] for r in reference) for i in range(3)]
    divisor = [(n - i) or 1.0 for n, i in zip(nadir, ideal, strict=True)]
    return [tuple((p[i] - ideal[i]) / divisor[i] for i in range(3)) for p in points]


def hypervolume(points: list[tuple[float, ...]], ref: float = 1.1) -> float:
    """The volume of the union of the boxes [p, ref], by inclusion-exclusion."""
    boxes = [p for p in points if all(x < ref for x in p)]
    total = 0.0
    for k in range(1, len(boxes) + 1):
        for subset in itertools.combinations(boxes, k):
            corner = [max(p[i] for p in subset) for i in range(3)]
            total += (-1) ** (k + 1) * math.prod(ref - c for c in corner)
    return total


def igd_plus(found: list[tuple[float, ...]], ref: list[tuple[float, ...]]) -> float:
    return sum(
        min(math.sqrt(sum(max(f[i] - r[i], 0.0) ** 2 for i in range(3))) for f in found)
        for r in ref
    ) / len(ref)


def epsilon(found: list[tuple[float, ...]], ref: list[tuple[float, ...]]) -> float:
    return max(min(max(f[i] - r[i] for i in range(3)) for f in found) for r in ref)


def test_a_front_with_one_of_five_points_scores_clearly_below_the_full_one() -> None:
    full = quality(FOUR_COPIES, FOUR_COPIES)
    assert full.hypervolume_ratio == pytest.approx(1.0)
    assert full.igd_plus == pytest.approx(0.0) and full.epsilon <= 1e-12
    assert (full.exact_points, full.reference_points) == (5, 5)
    one = quality(FOUR_COPIES[:1], FOUR_COPIES)
    assert one.hypervolume_ratio < 0.6 and one.igd_plus > 0.3 and one.epsilon == pytest.approx(1.0)
    assert (one.exact_points, one.reference_points) == (1, 5)
    # the old, fixed reference point could not tell them apart; this one does, by the oracle
    r = scaled(FOUR_COPIES, FOUR_COPIES)
    assert one.hypervolume_ratio == pytest.approx(
        hypervolume(scaled(FOUR_COPIES[:1], FOUR_COPIES)) / hypervolume(r)
    )


def test_points_match_within_the_spec_tolerances() -> None:
    near = [(F4 + 5e-10, 4.0 + 5e-7, 228.0), (F4 + 2e-9, 5.0, 227.0)]
    q = quality(near, FOUR_COPIES)
    assert q.exact_points == 1
    assert str(q).endswith("exact points 1/5")


def test_an_empty_front_and_a_dominated_reference() -> None:
    q = quality([], FOUR_COPIES)
    assert (q.hypervolume_ratio, q.igd_plus, q.epsilon, q.exact_points) == (0.0, None, None, 0)
    # dominated and repeated reference points do not count
    noisy = [*FOUR_COPIES, (F4, 9.0, 228.0), FOUR_COPIES[0]]
    assert quality(FOUR_COPIES, noisy).reference_points == 5
    assert non_dominated(noisy) == FOUR_COPIES
    with pytest.raises(ValueError) as raised:
        quality(FOUR_COPIES, [])
    assert str(raised.value) == "the reference front has no points"


def test_scaling_divides_by_the_span_and_by_one_where_there_is_none() -> None:
    ideal, divisor = scaling([(0.2, 0.0, 10.0), (0.6, 4.0, 10.0), (0.4, 1.0, 10.0)])
    assert list(ideal) == [0.2, 0.0, 10.0]
    assert list(divisor) == pytest.approx([0.4, 4.0, 1.0])


def test_dominance_and_sameness_at_the_tolerances() -> None:
    """Worse by exactly the tolerance is still no worse; better by exactly it is not better;
    a point never dominates itself; points of the wrong length are an error."""
    e = 1e-6
    assert dominates((0.0, 0.0, 2 * e), (0.5, 0.0, e))  # travel worse by e: no worse
    assert not dominates((0.0, 0.0, 0.0), (0.0, 0.0, e))  # travel better by e: not better
    assert not dominates((0.0, 0.0, 0.0), (1e-9, 0.0, 0.0))
    assert dominates((0.0, 0.0, 0.0), (0.0, 0.0, 3 * e))
    assert not dominates((0.3, 1.0, 2.0), (0.3, 1.0, 2.0))
    assert same_point((0.0, 0.0, 0.0), (1e-12, 1e-7, 1e-7))
    assert not same_point((0.0, 0.0, 0.0), (0.0, 0.0, 1e-5))
    assert not same_point((0.0, 0.0, 0.0), (0.0, 1e-5, 0.0))
    assert not same_point((0.0, 0.0, 0.0), (1e-8, 0.0, 0.0))
    with pytest.raises(ValueError):  # even where the shorter one would dominate
        dominates((0.0, 0.0), (0.0, 1.0, 0.0))  # type: ignore[arg-type]


def test_a_quality_reads_as_its_figures() -> None:
    q = Quality(0.5, 0.25, 0.125, 2, 5, 1)
    assert q.to_json() == {
        "hypervolume_ratio": 0.5,
        "igd_plus": 0.25,
        "epsilon": 0.125,
        "exact_points": 2,
        "reference_points": 5,
        "beyond_reference": 1,
    }
    assert str(q) == (
        "hypervolume ratio 0.500000, IGD+ 0.250000, epsilon 0.125000, exact points 2/5; "
        "1 beyond the reference (it is not the exact front)"
    )
    assert str(Quality(0.0, None, None, 0, 3)) == (
        "hypervolume ratio 0.000000, IGD+ -, epsilon -, exact points 0/3"
    )


POINTS = st.tuples(
    st.sampled_from([0.1, 0.25, 0.5, 0.9]),
    st.integers(0, 6).map(float),
    st.integers(10, 16).map(float),
)


@st.composite
def reference_and_found(draw: st.DrawFn) -> tuple[list[Point], list[Point]]:
    """A reference front and a found one (up to 6 points each) that often holds some of the
    reference's own points: exact points, and a found front with the whole reference."""
    reference = draw(st.lists(POINTS, min_size=1, max_size=6))
    shared = draw(st.lists(st.sampled_from(reference), unique=True, max_size=len(reference)))
    others = draw(st.lists(POINTS, max_size=6 - len(shared)))
    return reference, draw(st.permutations(shared + others))


@settings(max_examples=200, deadline=None)
@given(reference_and_found())
def test_the_indicators_follow_their_definitions(case: tuple[list[Point], list[Point]]) -> None:
    reference, found = case
    ref = non_dominated(reference)
    q = quality(found, reference)
    assert q.reference_points == len(ref)
    assert q.exact_points == sum(p in found for p in ref)
    # the found front's points that no reference point weakly dominates
    front = {p for p in found if not any(o != p and all(map(le, o, p)) for o in found)}
    assert q.beyond_reference == sum(not any(all(map(le, r, p)) for r in ref) for p in front)
    if not found:
        reached(False, "a found front with volume")
        return
    r, f = scaled(ref, ref), scaled(found, ref)
    # a found front wholly beyond the reference point scores 0 whatever the volume's code does
    reached(hypervolume(f) > 0, "a found front with volume")
    assert q.hypervolume_ratio == pytest.approx(hypervolume(f) / hypervolume(r), abs=1e-9)
    assert q.igd_plus == pytest.approx(igd_plus(f, r), abs=1e-9)
    assert q.epsilon == pytest.approx(epsilon(f, r), abs=1e-9)
    if set(ref) <= set(found):
        assert q.hypervolume_ratio >= 1 - 1e-9 and q.igd_plus == pytest.approx(0.0)
        assert q.epsilon <= 1e-12
