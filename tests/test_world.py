"""Distances (semantics §3): given, reverse, Euclidean, roadmap around obstacles; travel times."""

from __future__ import annotations

import heapq
import math
import pickle
import subprocess
import sys
from pathlib import Path as FilePath

import pytest
from conftest import PROBLEMS, reference

from kanoa.language import parse_file
from kanoa.model import (
    Distances,
    Location,
    Obstacle,
    Path,
    Pos,
    Problem,
    ProblemError,
    Robot,
    distances,
    expand_mission,
    needed_pairs,
    travel_time,
)
from kanoa.model import world as world


def make(locations, paths=(), obstacles=None, robots=None) -> Problem:
    obstacles, robots = obstacles or {}, robots or {}
    return Problem(
        name="t",
        locations=tuple(
            Location(n, x, y, pos={"name": Pos(i + 1, 5, n)})
            for i, (n, (x, y)) in enumerate(locations.items())
        ),
        paths=tuple(Path(a, b, d) for a, b, d in paths),
        obstacles=tuple(Obstacle(n, *r) for n, r in obstacles.items()),
        tasks=(),
        robots=tuple(Robot(n, s, 1.0, ()) for n, s in robots.items()),
        mission=(),
    )


# One block between west and east; north and south pass over and under it freely.
BLOCK = {"block": (4.0, 1.0, 6.0, 5.0)}
BLOCK_POINTS = {"west": (0.0, 3.0), "east": (10.0, 3.0), "nw": (0.0, 8.0), "ne": (10.0, 8.0)}
# Around the block: (0,3) -> (4,5) -> (6,5) -> (10,3).
AROUND_BLOCK = 2 * math.hypot(4.0, 2.0) + 2.0  # 10.944

# Three rectangles, two of them at the edge of the locations' box.
THREE = {"o1": (3.0, 0.0, 4.0, 7.0), "o2": (6.0, 3.0, 7.0, 10.0), "o3": (1.0, 8.5, 2.5, 9.5)}
THREE_POINTS = {
    "a": (1.0, 1.0),
    "b": (9.0, 9.0),
    "c": (5.0, 9.0),
    "d": (9.0, 1.0),
    "e": (1.0, 9.9),
    "f": (0.3, 4.7),
    "g": (4.7, 2.5),
    "h": (8.4, 7.6),
}


def three_problem() -> Problem:
    return make(THREE_POINTS, obstacles=THREE)


def all_pairs(problem: Problem) -> list[tuple[str, str]]:
    names = [v.name for v in problem.locations]
    return [(a, b) for a in names for b in names if a != b]


def exact_shortest(a, b, rects) -> float:
    """Shortest path around rectangles: Dijkstra over the visibility graph of their corners."""
    nodes = [
        a,
        b,
        *[c for x0, y0, x1, y1 in rects for c in ((x0, y0), (x0, y1), (x1, y0), (x1, y1))],
    ]
    # Open rectangles: a path may run along an edge or through a corner (the infimum).
    shrunk = [(x0 + 1e-9, y0 + 1e-9, x1 - 1e-9, y1 - 1e-9) for x0, y0, x1, y1 in rects]

    def visible(p, q):
        return not any(world._segment_hits(p, q, r) for r in shrunk)

    best, queue, done = {0: 0.0}, [(0.0, 0)], set()
    while queue:
        d, i = heapq.heappop(queue)
        if i == 1:
            return d
        if i in done:
            continue
        done.add(i)
        for j, n in enumerate(nodes):
            if j not in done and visible(nodes[i], n):
                dj = d + math.dist(nodes[i], n)
                if dj < best.get(j, math.inf):
                    best[j] = dj
                    heapq.heappush(queue, (dj, j))
    raise AssertionError("unreachable")


# --- sources without a roadmap ----------------------------------------------------------------


def test_given_reverse_euclidean_and_same() -> None:
    p = make({"a": (0, 0), "b": (3, 4), "c": (1, 1)}, paths=[("a", "b", 17.5)])
    d = distances(p, [("a", "b"), ("b", "a"), ("a", "c"), ("c", "b"), ("a", "a")])
    assert d.table == {
        ("a", "b"): 17.5,  # given values are kept as given, not rounded
        ("b", "a"): 17.5,
        ("a", "c"): 2.0,  # sqrt(2) rounded up
        ("c", "b"): 4.0,  # sqrt(13) = 3.61 rounded up
        ("a", "a"): 0.0,
    }
    assert d.source == {
        ("a", "b"): "given",
        ("b", "a"): "reverse",
        ("a", "c"): "euclidean",
        ("c", "b"): "euclidean",
        ("a", "a"): "same",
    }
    assert d("b", "a") == 17.5
    assert d("c", "c") == 0.0  # A to A is 0 even when not asked for
    with pytest.raises(KeyError, match="from c to a"):
        d("c", "a")


def test_a_directed_path_beats_its_reverse() -> None:
    p = make({"a": (0, 0), "b": (1, 0)}, paths=[("a", "b", 5.0), ("b", "a", 7.0)])
    d = distances(p, [("a", "b"), ("b", "a")])
    assert (d("a", "b"), d("b", "a")) == (5.0, 7.0)
    assert set(d.source.values()) == {"given"}


def test_euclidean_is_rounded_up_but_exact_integers_stay() -> None:
    p = make({"o": (0.0, 0.0), "p": (0.3, 0.4), "q": (3.0, 4.0), "r": (0.1, 0.0)})
    d = distances(p, [("o", "p"), ("o", "q"), ("o", "r")])
    assert (d("o", "p"), d("o", "q"), d("o", "r")) == (1.0, 5.0, 1.0)


def test_given_paths_need_no_roadmap(monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise AssertionError("roadmap built although every pair was given")

    monkeypatch.setattr(world, "_Roadmap", boom)
    p = make(BLOCK_POINTS, paths=[("west", "east", 12.0)], obstacles=BLOCK)
    d = distances(p, [("west", "east"), ("east", "west"), ("west", "west")])
    assert d.source == {
        ("west", "east"): "given",
        ("east", "west"): "reverse",
        ("west", "west"): "same",
    }


def test_unknown_location_is_a_problem_error() -> None:
    with pytest.raises(ProblemError, match="unknown location zz"):
        distances(make({"a": (0, 0)}), [("a", "zz")])


def test_distances_pickle_and_are_read_only() -> None:
    d = distances(make({"a": (0, 0), "b": (3, 4)}), [("a", "b")])
    assert pickle.loads(pickle.dumps(d)) == d
    with pytest.raises(TypeError):
        d.table[("a", "b")] = 1.0  # type: ignore[index]
    assert Distances({("x", "y"): 2.0}, {("x", "y"): "given"})("x", "y") == 2.0


# --- roadmap ----------------------------------------------------------------------------------


def test_roadmap_goes_around_the_block() -> None:
    p = make(BLOCK_POINTS, obstacles=BLOCK)
    d = distances(p, all_pairs(p))
    assert set(d.source.values()) == {"roadmap"}
    assert d("west", "east") == math.ceil(AROUND_BLOCK) == 11.0  # straight line: 10
    assert d("east", "west") == d("west", "east")
    assert d("nw", "ne") == 10.0  # free straight line: exactly the Euclidean distance
    for (a, b), value in d.table.items():
        pa, pb = BLOCK_POINTS[a], BLOCK_POINTS[b]
        assert value >= math.ceil(math.dist(pa, pb))
    raw = world._plan(p, [("west", "east"), ("nw", "east")], 1, world.DEFAULT_MILESTONES)
    assert raw[("west", "east")] > math.dist(BLOCK_POINTS["west"], BLOCK_POINTS["east"]) + 0.5
    assert raw[("west", "east")] == pytest.approx(AROUND_BLOCK, rel=0.01)
    assert raw[("nw", "east")] == pytest.approx(math.dist((0, 8), (10, 3)), abs=1e-9)


def test_a_bend_off_the_corners_is_pulled_onto_them() -> None:
    """A path the roadmap might sample, west -> (5, 9) -> east over the block: tightened, it
    bends at the block's two top corners (a hair out), the shortest way round. The roadmap's
    own paths bend at the corners it is seeded with, so only a path given here has a bend to
    replace by several."""
    w = world._World.of(make(BLOCK_POINTS, obstacles=BLOCK))
    west, east = BLOCK_POINTS["west"], BLOCK_POINTS["east"]
    taut = world._tighten([west, (5.0, 9.0), east], w)
    assert len(taut) == 4 and (taut[0], taut[-1]) == (west, east)
    assert taut[1] == pytest.approx((4.0, 5.0), abs=1e-6)
    assert taut[2] == pytest.approx((6.0, 5.0), abs=1e-6)
    assert world._length(taut) == pytest.approx(AROUND_BLOCK, abs=1e-6)


def test_roadmap_lengths_are_close_to_the_true_shortest_paths() -> None:
    p = three_problem()
    pairs = sorted({(a, b) for a, b in all_pairs(p) if a < b})
    raw = world._plan(p, pairs, 1, world.DEFAULT_MILESTONES)
    blocked = 0
    for a, b in pairs:
        pa, pb = THREE_POINTS[a], THREE_POINTS[b]
        exact = exact_shortest(pa, pb, list(THREE.values()))
        assert raw[(a, b)] >= exact - 1e-6  # a real path can't beat the shortest one
        assert raw[(a, b)] <= exact * 1.001  # within a few % asked; exact measured
        if exact > math.dist(pa, pb) + 1e-6:
            blocked += 1
            assert raw[(a, b)] > math.dist(pa, pb)
    assert blocked >= 15
    # (1,1) -> (3,0) -> (4,0) -> (7,3) -> (9,9): under o1 through the margin of the world's box
    # (o1 stands on its edge), then under o2.
    under = math.hypot(2, 1) + 1 + math.hypot(3, 3) + math.hypot(2, 6)
    assert raw[("a", "b")] == pytest.approx(under, rel=0.01)
    # (1,1) -> (3,7) -> (5,9): over o1, bending at one corner only.
    assert raw[("a", "c")] == pytest.approx(math.hypot(2, 6) + math.hypot(2, 2), rel=0.01)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_narrow_aisle_between_two_racks(seed) -> None:
    # A 0.2 wide, 3 long aisle in a 33 wide world: random samples alone missed it for seeds 2
    # and 3 (36.2 around both racks); seeding the roadmap with the corners finds it.
    racks = {"west": (0.0, 10.0, 14.9, 13.0), "east": (15.1, 10.0, 30.0, 13.0)}
    p = make({"north": (12.0, 20.0), "south": (18.0, 3.0)}, obstacles=racks)
    exact = exact_shortest((12.0, 20.0), (18.0, 3.0), list(racks.values()))
    assert exact == pytest.approx(18.161, abs=1e-3)
    assert distances(p, [("north", "south")], seed=seed)("north", "south") == 19.0


def roadmap_fingerprint(problem: Problem, seed: int) -> tuple:
    """What the random part of a roadmap decides: its graph size and a raw (untightened) path."""
    rm = world._Roadmap(world._World.of(problem), seed, 1000)
    rm.grow(1000)
    rm.ss.setStartAndGoalStates(rm._state((0.5, 5.0)), rm._state((9.5, 5.5)))
    rm.ss.solve(world.ob.plannerAlwaysTerminatingCondition())
    path = tuple((s[0], s[1]) for s in rm.ss.getSolutionPath().getStates())
    return rm.planner.milestoneCount(), rm.planner.edgeCount(), path


def test_same_roadmap_and_table_on_every_call_in_process() -> None:
    p = three_problem()
    pairs = all_pairs(p)
    first, other, again = (distances(p, pairs, seed=s) for s in (1, 7, 1))
    assert again == first
    # Another seed gives a valid table too: every value at least the straight line.
    assert other.table.keys() == first.table.keys()
    for (a, b), value in other.table.items():
        assert value >= math.ceil(math.dist(THREE_POINTS[a], THREE_POINTS[b]))
        assert value == float(int(value))
        assert abs(value - first(a, b)) <= 1.0
    # The table hardly depends on the samples (the corners decide), so check the roadmap itself.
    prints = [roadmap_fingerprint(p, s) for s in (1, 7, 1)]
    assert prints[0] == prints[2]
    assert prints[0][1:] != prints[1][1:]


def test_same_roadmap_and_table_in_a_fresh_process() -> None:
    here = FilePath(__file__).resolve().parent
    code = (
        f"import sys; sys.path.insert(0, {str(here)!r})\n"
        "from test_world import all_pairs, roadmap_fingerprint, three_problem\n"
        "from kanoa.model.world import distances\n"
        "p = three_problem()\n"
        "print(sorted(distances(p, all_pairs(p)).table.items()))\n"
        "print(roadmap_fingerprint(p, 1))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    p = three_problem()
    table = str(sorted(distances(p, all_pairs(p)).table.items()))
    assert out.stdout.splitlines() == [table, str(roadmap_fingerprint(p, 1))]
    assert "leaked" not in out.stderr  # OMPL objects are freed, no nanobind noise at exit


def test_two_names_for_one_place() -> None:
    p = make({"a": (0.0, 3.0), "a2": (0.0, 3.0), "b": (10.0, 3.0)}, obstacles=BLOCK)
    d = distances(p, [("a", "a2"), ("a2", "b"), ("a", "b")])
    assert d("a", "a2") == 0.0 and d.source[("a", "a2")] == "roadmap"
    assert d("a2", "b") == d("a", "b") == 11.0


def test_location_inside_an_obstacle() -> None:
    p = make({"west": (0.0, 3.0), "inside": (5.0, 3.0)}, obstacles=BLOCK)
    with pytest.raises(ProblemError) as err:
        distances(p, [("west", "inside")])
    assert "west" in err.value.message and "inside" in err.value.message
    assert "inside obstacle block" in err.value.message
    assert err.value.line == 1  # at the first location's name


def test_enclosed_location_is_unreachable() -> None:
    walls = {
        "south": (20.0, 20.0, 30.0, 21.0),
        "north": (20.0, 29.0, 30.0, 30.0),
        "west": (20.0, 20.0, 21.0, 30.0),
        "east": (29.0, 20.0, 30.0, 30.0),
    }
    p = make({"yard": (0.0, 0.0), "cell": (25.0, 25.0)}, obstacles=walls)
    with pytest.raises(ProblemError, match=r"no collision-free path from yard to cell") as err:
        distances(p, [("yard", "cell")], milestones=300)
    assert "roadmap of 1200 milestones" in err.value.message  # grown 4x before giving up
    assert err.value.line == 1  # at the first location's name


def test_warehouse_example() -> None:
    p = parse_file(PROBLEMS / "warehouse.mydsl")
    assert p.obstacles and not p.paths
    sites = ["dock", "shelf_a", "shelf_b", "shelf_c", "shelf_d", "packing"]
    d = distances(p, needed_pairs(p, sites))
    assert set(d.source.values()) == {"roadmap"}
    assert d("dock", "packing") == 28.0  # over both racks: 5 + 18 + 5; straight line 26
    assert d("shelf_a", "shelf_b") == math.ceil(2 * math.hypot(3, 3) + 6)  # around rack_west
    assert d("shelf_a", "shelf_c") == math.ceil(2 * math.hypot(5.5, 2) + 1)  # over the pillar
    loc = p.location
    crossing = [
        (a, b)
        for a, b in d.table
        if not world._World.of(p).free((loc[a].x, loc[a].y), (loc[b].x, loc[b].y))
    ]
    assert ("dock", "packing") in crossing
    for a, b in d.table:
        straight = math.dist((loc[a].x, loc[a].y), (loc[b].x, loc[b].y))
        assert d(a, b) >= straight
    longer = [
        (a, b)
        for a, b in crossing
        if d(a, b) > math.ceil(math.dist((loc[a].x, loc[a].y), (loc[b].x, loc[b].y)))
    ]
    assert ("dock", "packing") in longer and len(longer) >= 10, longer
    assert distances(p, needed_pairs(p, sites)).table == d.table  # the same table every run


def test_warehouse_table_is_the_same_in_a_fresh_process() -> None:
    code = (
        "from kanoa.language.parser import parse_file\n"
        "from kanoa.model.instances import expand_mission\n"
        "from kanoa.model.world import distances, needed_pairs\n"
        f"p = parse_file({str(PROBLEMS / 'warehouse.mydsl')!r})\n"
        "print(sorted(distances(p, needed_pairs(p, expand_mission(p).sites)).table.items()))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    p = parse_file(PROBLEMS / "warehouse.mydsl")
    table = distances(p, needed_pairs(p, expand_mission(p).sites)).table
    assert out.stdout.strip() == str(sorted(table.items()))


@pytest.mark.parametrize("which", ["project", "reference"])
def test_hospital_distances_are_the_files_paths(which: str) -> None:
    path = (
        PROBLEMS / "hospital.mydsl"
        if which == "project"
        else reference("hospital", "hospital.mydsl")
    )
    p = parse_file(path)
    pairs = needed_pairs(p, expand_mission(p).sites)
    d = distances(p, pairs)
    assert len(pairs) >= 60 and set(d.table) == set(pairs)
    given = {(x.source, x.target): x.distance for x in p.paths}
    for a, b in pairs:
        if a == b:
            assert d(a, b) == 0.0
        else:
            assert d.source[(a, b)] in ("given", "reverse"), (a, b)
            assert d(a, b) == given.get((a, b), given.get((b, a))), (a, b)


# --- pairs and travel times -------------------------------------------------------------------


def test_needed_pairs() -> None:
    p = make(
        {"dock": (0, 0), "s": (1, 0), "a": (2, 0), "b": (3, 0)},
        robots={"r1": "dock", "r2": "dock", "r3": "a"},
    )
    assert needed_pairs(p, ["b", "a", "b"]) == (
        ("a", "b"),
        ("b", "a"),
        ("dock", "a"),
        ("dock", "b"),
    )
    assert needed_pairs(p, []) == ()


def test_travel_time() -> None:
    assert travel_time(10.0, 1.0) == 10
    assert travel_time(10.0, 3.0) == 4
    assert travel_time(2.1, 0.3) == 7  # 7.000000000000001 in floating point
    assert travel_time(17.0, 2.0) == 9
    assert travel_time(0.0, 0.8) == 0
    with pytest.raises(ValueError):
        travel_time(1.0, 0.0)
