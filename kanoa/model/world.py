"""Distances between locations and travel times (semantics §3).

A distance A->B is the given path A->B, else the given path B->A, else (world with obstacles)
the length of a collision-free path found on one OMPL probabilistic roadmap, else the Euclidean
distance. Computed distances are rounded up to an integer; A to A is 0.

The roadmap is an OMPL PRM over the bounding box of the locations and obstacles (plus a 5%
margin), with an exact segment-rectangle motion test. Before sampling, the obstacle corners and
the locations are put in as milestones linked to every other one in sight, so the roadmap holds
the shortest paths around the rectangles; each query's path is simplified and then pulled taut
onto the corners. Measured against an exact visibility graph on 40 random worlds (1120 pairs):
no pair off by more than 1e-6. Without the seeding, narrow aisles were missed (paths up to 30%
too long) and a path sometimes took the wrong side of a rack (up to 5%).

Determinism: OMPL's ``PRM.constructRoadmap`` alternates growing and expanding on a wall-clock
timer, so even with ``ou.RNG.setSeed`` the roadmap (and the table) changed between runs in the
same process. ``growRoadmapPtc`` with a milestone-count condition has no timer: reseeding right
before the space and planner are created gives the identical roadmap on every call (measured).
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from kanoa.model.problem import Obstacle, Problem

Pair = tuple[str, str]
Point = tuple[float, float]

SOURCES = ("given", "reverse", "roadmap", "euclidean", "same")
DEFAULT_MILESTONES = 3000
# A failed query grows the roadmap (deterministically) up to this many times its size before
# the pair is reported unreachable, so a sparse roadmap does not turn into a spurious error.
_GROWTH = (1, 2, 4)
# Computed lengths this close above an integer count as that integer (floating error and the
# tiny clearance kept at obstacle corners must not add a whole unit).
_ROUND_DIGITS = 6
# Each seed milestone (corner or location) is linked to up to this many nearest earlier seeds:
# all of them while corners + locations <= 80 (about 16 rectangles), a bounded cost beyond.
_SEED_LINKS = 80

# OMPL's RNG seeding is process-global: serialise roadmap builds so that two threads cannot
# interleave their draws.
_OMPL_LOCK = threading.Lock()


def needed_pairs(problem: Problem, sites: Iterable[str]) -> tuple[Pair, ...]:
    """Ordered pairs (a, b), a != b, that scheduling needs: robot starts to sites, site to site."""
    sites = set(sites)
    starts = {r.start for r in problem.robots}
    pairs = {(a, b) for a in starts for b in sites if a != b}
    pairs |= {(a, b) for a in sites for b in sites if a != b}
    return tuple(sorted(pairs))


@dataclass(frozen=True)
class Distances:
    """A distance table over ordered location pairs, with where each value came from."""

    table: Mapping[Pair, float]
    source: Mapping[Pair, str]

    def __post_init__(self) -> None:
        # Read-only views, so a shared table cannot be changed behind a later stage's back.
        object.__setattr__(self, "table", MappingProxyType(dict(self.table)))
        object.__setattr__(self, "source", MappingProxyType(dict(self.source)))

    def __reduce__(self) -> tuple[type[Distances], tuple[dict[Pair, float], dict[Pair, str]]]:
        return (Distances, (dict(self.table), dict(self.source)))  # mappingproxy won't pickle

    def __call__(self, a: str, b: str) -> float:
        if a == b:
            return 0.0
        try:
            return self.table[(a, b)]
        except KeyError:
            raise KeyError(f"distance from {a} to {b} was not computed") from None


def travel_time(distance: float, velocity: float) -> int:
    """ceil(distance / velocity); rounded first, so that 2.1 / 0.3 = 7.000000000000001 is 7."""
    if velocity <= 0:
        raise ValueError(f"velocity must be positive, got {velocity}")
    return math.ceil(round(distance / velocity, 9))


def _ceil(length: float) -> float:
    return float(math.ceil(round(length, _ROUND_DIGITS)))


def distances(
    problem: Problem,
    pairs: Iterable[Pair],
    *,
    seed: int = 1,
    milestones: int = DEFAULT_MILESTONES,
) -> Distances:
    """The distance of every pair per semantics §3; one roadmap at most, seeded by `seed`."""
    if seed < 1 or seed >= 2**32:  # OMPL ignores seed 0 and takes 32 bits
        raise ValueError(f"seed must be in 1..2**32-1, got {seed}")
    if milestones < 1:
        raise ValueError(f"milestones must be positive, got {milestones}")
    loc = problem.location
    table: dict[Pair, float] = {}
    source: dict[Pair, str] = {}
    planned: list[Pair] = []
    for a, b in sorted(set(pairs)):
        for name in (a, b):
            if name not in loc:
                raise problem.error(f"unknown location {name} in distance pair ({a}, {b})")
        if a == b:
            table[(a, b)], source[(a, b)] = 0.0, "same"
        elif (a, b) in problem.path:
            table[(a, b)], source[(a, b)] = problem.path[(a, b)], "given"
        elif (b, a) in problem.path:
            table[(a, b)], source[(a, b)] = problem.path[(b, a)], "reverse"
        elif problem.obstacles:
            planned.append((a, b))
        else:
            pa, pb = loc[a], loc[b]
            table[(a, b)] = _ceil(math.dist((pa.x, pa.y), (pb.x, pb.y)))
            source[(a, b)] = "euclidean"
    if planned:
        for (a, b), length in _plan(problem, planned, seed, milestones).items():
            table[(a, b)], source[(a, b)] = _ceil(length), "roadmap"
    return Distances(table, source)


def _plan(problem: Problem, pairs: Sequence[Pair], seed: int, milestones: int) -> dict[Pair, float]:
    """Roadmap lengths of `pairs` (A->B and B->A get the same value)."""
    loc = problem.location
    world = _World.of(problem)

    def fail(a: str, b: str, why: str) -> Exception:
        pos = loc[a].pos.get("name")
        return problem.error(f"no collision-free path from {a} to {b} ({why})", pos)

    for a, b in pairs:
        for name in (a, b):
            obstacle = world.obstacle_at(loc[name].x, loc[name].y)
            if obstacle is not None:
                raise fail(a, b, f"{name} lies inside obstacle {obstacle.name}")
    # The roadmap is undirected: one query per unordered pair, in the first direction asked.
    queries: dict[frozenset[str], Pair] = {}
    for a, b in sorted(pairs):
        queries.setdefault(frozenset((a, b)), (a, b))
    lengths: dict[Pair, float] = {}
    with _OMPL_LOCK:
        roadmap = _Roadmap(world, seed, milestones)
        for a, b in queries.values():
            pa, pb = (loc[a].x, loc[a].y), (loc[b].x, loc[b].y)
            length = None
            for factor in _GROWTH:
                roadmap.grow(milestones * factor)
                length = roadmap.length(pa, pb)
                if length is not None:
                    break
            if length is None:
                raise fail(a, b, f"roadmap of {roadmap.milestones} milestones")
            lengths[(a, b)] = lengths[(b, a)] = length
    return {p: lengths[p] for p in pairs}


def _segment_hits(p: Point, q: Point, r: tuple[float, float, float, float]) -> bool:
    """Whether segment pq meets the closed rectangle r (Liang-Barsky clipping)."""
    x0, y0, x1, y1 = r
    (ax, ay), (bx, by) = p, q
    dx, dy = bx - ax, by - ay
    t0, t1 = 0.0, 1.0
    for den, num in ((-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)):
        if den == 0.0:
            if num < 0.0:  # parallel to this edge and outside it
                return False
        elif den < 0.0:
            t0 = max(t0, num / den)
        else:
            t1 = min(t1, num / den)
        if t0 > t1:
            return False
    return True


@dataclass(frozen=True)
class _World:
    rects: tuple[tuple[float, float, float, float], ...]
    obstacles: tuple[Obstacle, ...]
    low: Point
    high: Point
    corners: tuple[Point, ...]  # obstacle corners pushed out by a hair, in free space
    sites: tuple[Point, ...]  # the locations outside obstacles
    scale: float  # the world's extent, for tolerances

    @classmethod
    def of(cls, problem: Problem) -> _World:
        xs = [v.x for v in problem.locations]
        ys = [v.y for v in problem.locations]
        for o in problem.obstacles:
            xs += [o.x0, o.x1]
            ys += [o.y0, o.y1]
        extent = max(max(xs) - min(xs), max(ys) - min(ys))
        # Room to drive around obstacles that stand at the edge of the world.
        margin = 0.05 * extent if extent > 0 else 1.0
        low, high = (min(xs) - margin, min(ys) - margin), (max(xs) + margin, max(ys) + margin)
        rects = tuple((o.x0, o.y0, o.x1, o.y1) for o in problem.obstacles)
        scale = extent if extent > 0 else 1.0
        hair = 1e-9 * scale
        corners = []
        for x0, y0, x1, y1 in rects:
            for x, y, sx, sy in (
                (x0, y0, -1, -1),
                (x0, y1, -1, 1),
                (x1, y0, 1, -1),
                (x1, y1, 1, 1),
            ):
                c = (x + sx * hair, y + sy * hair)
                if not any(o.contains(*c) for o in problem.obstacles):
                    corners.append(c)
        sites = {(v.x, v.y) for v in problem.locations}
        sites = {c for c in sites if not any(o.contains(*c) for o in problem.obstacles)}
        return cls(
            rects, problem.obstacles, low, high, tuple(sorted(corners)), tuple(sorted(sites)), scale
        )

    def obstacle_at(self, x: float, y: float) -> Obstacle | None:
        return next((o for o in self.obstacles if o.contains(x, y)), None)

    def valid(self, x: float, y: float) -> bool:
        return not any(x0 <= x <= x1 and y0 <= y <= y1 for x0, y0, x1, y1 in self.rects)

    def free(self, p: Point, q: Point) -> bool:
        return not any(_segment_hits(p, q, r) for r in self.rects)


def _length(points: Sequence[Point]) -> float:
    return sum(math.dist(p, q) for p, q in itertools.pairwise(points))


def _pull(points: list[Point], free: Callable[[Point, Point], bool]) -> list[Point]:
    """String pulling: from each kept vertex jump to the farthest vertex in sight."""
    out, i, last = [points[0]], 0, len(points) - 1
    while i < last:
        j = last
        while j > i + 1 and not free(points[i], points[j]):
            j -= 1
        if not free(points[i], points[j]):
            raise AssertionError(f"roadmap path segment {points[i]} -> {points[j]} collides")
        out.append(points[j])
        i = j
    return out


def _in_triangle(c: Point, p: Point, v: Point, q: Point, tol: float) -> bool:
    """Whether c lies in triangle pvq or within `tol` of it (False if pvq is degenerate)."""
    area = (v[0] - p[0]) * (q[1] - p[1]) - (v[1] - p[1]) * (q[0] - p[0])
    if area == 0.0:
        return False
    sign = 1.0 if area > 0 else -1.0
    for a, b in ((p, v), (v, q), (q, p)):
        edge = math.dist(a, b)
        side = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if edge > 0.0 and sign * side / edge < -tol:
            return False
    return True


def _shortcut(p: Point, v: Point, q: Point, world: _World) -> list[Point] | None:
    """The shortest free path from p to q inside triangle pvq, if shorter than p-v-q.

    Within the triangle (p-v and v-q are free) a shortest path can bend only at obstacle
    corners that stand inside it, so a tiny visibility graph over those corners finds it.
    Returns the bends that replace v, or None to keep v.
    """
    tol = 1e-9 * world.scale
    nodes = [p, q, *(c for c in world.corners if _in_triangle(c, p, v, q, tol))]
    best = {0: 0.0}
    prev: dict[int, int] = {}
    done: set[int] = set()
    while True:
        open_ = [(d, i) for i, d in best.items() if i not in done]
        if not open_:
            return None
        d, i = min(open_)
        if i == 1:
            break
        done.add(i)
        for j, node in enumerate(nodes):
            if j in done:
                continue
            dj = d + math.dist(nodes[i], node)
            if dj < best.get(j, math.inf) and world.free(nodes[i], node):
                best[j], prev[j] = dj, i
    if best[1] >= math.dist(p, v) + math.dist(v, q) - tol:
        return None
    via, j = [], prev[1]
    while j != 0:
        via.append(nodes[j])
        j = prev[j]
    return via[::-1]


def _tighten(points: list[Point], world: _World) -> list[Point]:
    """Shorten a collision-free polyline until it is taut (every step keeps it collision-free).

    The shortest path around rectangles bends only at their corners; a sampled path bends near
    them, so pulling each bend onto the corners removes the sampling slack.
    """
    points = _pull(points, world.free)
    for _ in range(50):  # each change shortens the path; this bound is never reached in practice
        changed, k = False, 1
        while k < len(points) - 1:
            via = _shortcut(points[k - 1], points[k], points[k + 1], world)
            if via is None:
                k += 1
            else:
                points[k : k + 1] = via
                k += max(len(via), 1)
                changed = True
        if not changed:
            break
        points = _pull(points, world.free)
    return points


class _Roadmap:
    """One OMPL PRM over the world's bounding box, queried many times without growing."""

    def __init__(self, world: _World, seed: int, milestones: int) -> None:
        ou.setLogLevel(ou.LOG_NONE)
        # Only RNGs created after this are seeded by it: create everything below afresh.
        ou.RNG.setSeed(seed)
        self.world = world
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        for i in (0, 1):
            bounds.setLow(i, world.low[i])
            bounds.setHigh(i, world.high[i])
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(lambda s: world.valid(s[0], s[1]))
        si = ss.getSpaceInformation()
        # Exact segment test against the rectangles: no corner cutting between discrete checks,
        # and one Python call per motion instead of hundreds (10x faster roadmap).
        self._validator = _ExactMotion(si, world)
        si.setMotionValidator(self._validator)
        si.setStateValidityCheckingResolution(0.001)  # only for OMPL's own discretised checks
        planner = og.PRM(si)
        ss.setPlanner(planner)
        ss.setup()
        self.space, self.ss, self.planner = space, ss, planner
        self.milestones = 0
        self._seed(world.corners + world.sites)

    def _seed(self, points: Sequence[Point]) -> None:
        """Put the obstacles' corners and the locations into the roadmap before any sampling.

        A shortest path around rectangles bends only at their corners, so seeds linked to the
        seeds in sight (up to _SEED_LINKS nearest) put the shortest paths into the roadmap;
        the samples added afterwards link the rest of the free space. PRM has no call to add a
        state, but each query adds its start and goal as milestones.
        """
        planner, ss = self.planner, self.ss
        pdef = ss.getProblemDefinition()
        default_k = planner.getMaxNearestNeighbors()
        planner.setMaxNearestNeighbors(max(default_k, min(len(points), _SEED_LINKS)))
        seeds = list(points) + list(points[:1]) * (len(points) % 2)  # a duplicate does no harm
        for a, b in zip(seeds[::2], seeds[1::2], strict=True):
            planner.clearQuery()
            pdef.clearSolutionPaths()
            ss.setStartAndGoalStates(self._state(a), self._state(b))
            ss.solve(ob.plannerAlwaysTerminatingCondition())
        planner.clearQuery()
        pdef.clearSolutionPaths()
        planner.setMaxNearestNeighbors(default_k)

    def grow(self, milestones: int) -> None:
        """Add samples until the roadmap has `milestones` (query states not counted)."""
        if milestones <= self.milestones:
            return
        planner = self.planner
        target = planner.milestoneCount() + milestones - self.milestones
        # A Python condition is safe here (no planner thread); a timer-free condition makes
        # the roadmap a function of the seed alone.
        planner.growRoadmapPtc(
            ob.PlannerTerminationCondition(lambda: planner.milestoneCount() >= target)
        )
        self.milestones = milestones

    def _state(self, p: Point) -> ob.State:
        s = self.space.allocState()
        s[0], s[1] = p
        return s

    def length(self, a: Point, b: Point) -> float | None:
        """Length of the tightened roadmap path from a to b, None if the roadmap can't link them."""
        if a == b:  # two names for one place; PRM reports no path from a state to itself
            return 0.0
        ss, pdef = self.ss, self.ss.getProblemDefinition()
        self.planner.clearQuery()
        pdef.clearSolutionPaths()
        ss.setStartAndGoalStates(self._state(a), self._state(b))
        # Never grows the roadmap: the A* path on the current graph, exact if difference is 0.
        ss.solve(ob.plannerAlwaysTerminatingCondition())
        if not ss.haveSolutionPath() or pdef.getSolutionDifference() > 1e-9:
            return None
        ss.simplifySolution()
        points = [(s[0], s[1]) for s in ss.getSolutionPath().getStates()]
        if len(points) < 2 or math.dist(points[0], a) > 1e-9 or math.dist(points[-1], b) > 1e-9:
            return None
        points[0], points[-1] = a, b
        return _length(_tighten(points, self.world))


class _ExactMotion(ob.MotionValidator):
    def __init__(self, si: ob.SpaceInformation, world: _World) -> None:
        super().__init__(si)
        self.world = world

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:  # OMPL's method name
        return self.world.free((s1[0], s1[1]), (s2[0], s2[1]))
