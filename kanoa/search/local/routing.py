"""Shorter routes for the robots that work alone: the vehicle-routing part of a plan.

Robots in clusters of one wait for nobody and nobody waits for them, so their part of a plan
is an open vehicle routing problem: each robot starts where it stands, does its units of work
(each kept whole, in its own order) one after the other, ends anywhere, and must finish within
the time available. When a unit goes only to robots exactly as likely to succeed at it as the
one that has it, the plan's failure probability stays, and lone robots never idle: a shorter
total route is a plan that dominates the one it came from.

The routes are shortened by slack induction by string removals (SISR; Christiaens and Vanden
Berghe, Transportation Science 2020), a ruin and recreate that is simple and among the best on
vehicle routing benchmarks: remove strings of consecutive units from routes near a unit drawn
at random, put each back at its cheapest place (skipping a place now and then, the "blinks"),
and accept the result by simulated annealing. Travel here is what the objective counts; time
is each robot's own (its velocity, its task durations), checked against the time available.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass

EPS = 1e-9
MEAN_REMOVED = 10  # units a ruin removes on average, at most (SISR's c-bar)
MAX_STRING = 10  # longest string removed from one route (SISR's L-max)
BLINK = 0.01  # chance that a place is skipped when a unit is put back
COOLING = 100.0  # the temperature falls by this factor over the iterations


@dataclass(frozen=True)
class Fleet:
    """An open vehicle routing problem, numbered: units of work, robots, what each may take
    and what it costs. Travel is what the objective counts; time is each robot's own."""

    enter: tuple[tuple[float, ...], ...]  # per robot, per unit: travel from its start
    link: tuple[tuple[float, ...], ...]  # per unit, per unit: travel from one to the next
    enter_time: tuple[tuple[int, ...], ...]  # per robot, per unit: time from its start
    link_time: tuple[tuple[tuple[int, ...], ...], ...]  # per robot, unit, unit
    time: tuple[tuple[int | None, ...], ...]  # per robot, per unit: its time (None: may not)
    limit: float  # time available, per robot

    @staticmethod
    def build(
        first: Sequence[str],
        last: Sequence[str],
        start: Sequence[str],
        time: Sequence[Sequence[int | None]],
        hop: Callable[[str, str], float],
        hop_time: Callable[[int, str, str], int],
        limit: float,
    ) -> Fleet:
        """From where each unit starts and ends, where each robot stands, each robot's time for
        each unit, and the costs of hops between places."""
        units, robots = range(len(first)), range(len(start))
        return Fleet(
            tuple(tuple(hop(start[r], first[u]) for u in units) for r in robots),
            tuple(tuple(hop(last[u], first[v]) for v in units) for u in units),
            tuple(tuple(hop_time(r, start[r], first[u]) for u in units) for r in robots),
            tuple(
                tuple(tuple(hop_time(r, last[u], first[v]) for v in units) for u in units)
                for r in robots
            ),
            tuple(tuple(row) for row in time),
            limit,
        )

    def route_travel(self, r: int, route: Sequence[int]) -> float:
        if not route:
            return 0.0
        link = self.link
        return self.enter[r][route[0]] + sum(link[a][b] for a, b in itertools.pairwise(route))

    def route_time(self, r: int, route: Sequence[int]) -> float:
        if not route:
            return 0.0
        time, link = self.time[r], self.link_time[r]
        if any(time[u] is None for u in route):
            return math.inf
        return (
            self.enter_time[r][route[0]]
            + sum(time[u] for u in route)  # type: ignore[misc]
            + sum(link[a][b] for a, b in itertools.pairwise(route))
        )


def shorter_routes(
    fleet: Fleet, routes: Sequence[Sequence[int]], rng: random.Random, iterations: int
) -> list[list[int]] | None:
    """Routes (per robot, the units in order) that travel less than `routes` and fit the time
    available, by SISR for `iterations` ruins; None when none was found."""
    current = [list(r) for r in routes]
    if sum(map(len, current)) < 2:
        return None
    cost = [fleet.route_travel(r, route) for r, route in enumerate(current)]
    span = [fleet.route_time(r, route) for r, route in enumerate(current)]
    if any(s > fleet.limit + EPS for s in span):
        return None
    start_total = best_total = total = sum(cost)
    best: list[list[int]] | None = None
    n = sum(map(len, current))
    near = _neighbours(fleet, n)
    # at least two units a ruin: one unit taken out and put back cheapest is where it was
    removed_mean = min(MEAN_REMOVED, max(2, n // 4))
    # the starting temperature, half the start's travel per unit: a route a hop or so longer
    # is often accepted at first and hardly ever at the end (a nearest hop can be 0)
    hot = max(EPS, 0.5 * start_total / n)
    for k in range(iterations):
        temperature = hot * COOLING ** (-k / max(1, iterations))
        trial = [list(r) for r in current]
        out = _ruin(trial, near, removed_mean, rng)
        if not _recreate(fleet, trial, out, rng):
            continue
        trial_cost = [fleet.route_travel(r, route) for r, route in enumerate(trial)]
        trial_total = sum(trial_cost)
        if trial_total < total - temperature * math.log(1.0 - rng.random()):
            current, total = trial, trial_total
            if total < best_total - EPS:
                best, best_total = [list(r) for r in current], total
    return best if best is not None and best_total < start_total - EPS else None


def _neighbours(fleet: Fleet, n: int) -> list[list[int]]:
    """Per unit, the other units nearest first (from where it ends to where they start)."""
    return [
        sorted(
            (v for v in range(n) if v != u),
            key=lambda v, u=u: fleet.link[u][v],
        )
        for u in range(n)
    ]


def _ruin(
    routes: list[list[int]], near: list[list[int]], removed_mean: int, rng: random.Random
) -> list[int]:
    """Strings of consecutive units removed from routes near a unit drawn at random."""
    where = {u: r for r, route in enumerate(routes) for u in route}
    filled = [route for route in routes if route]
    mean_len = sum(map(len, filled)) / max(1, len(filled))
    # SISR caps strings at the mean route's length, and draws their number from it; here a
    # string may be as long as the longest route, since on small fleets the way out of a local
    # optimum can be a whole route moved at once (on 525 random fleets of 2-7 units and 1-3
    # robots that could be shortened, the mean missed the optimum on 10 and this on 1, both
    # in 2000 ruins)
    strings = int(rng.uniform(1, 4 * removed_mean / (1 + min(MAX_STRING, mean_len))))
    longest = min(MAX_STRING, max(map(len, filled), default=1))
    seed = rng.choice(list(where))
    out: list[int] = []
    ruined: set[int] = set()
    for u in [seed, *near[seed]]:
        if len(ruined) >= max(1, strings):
            break
        r = where.get(u)
        if r is None or r in ruined or u in out:
            continue
        route = routes[r]
        length = int(rng.uniform(1, min(len(route), longest) + 1))
        at = route.index(u)
        first = rng.randint(max(0, at - length + 1), min(at, len(route) - length))
        out += route[first : first + length]
        del route[first : first + length]
        ruined.add(r)
    return out


def _recreate(fleet: Fleet, routes: list[list[int]], out: list[int], rng: random.Random) -> bool:
    """Each removed unit put back where it adds least travel and its route still fits the time
    available; False when one fits nowhere."""
    span = [fleet.route_time(r, route) for r, route in enumerate(routes)]
    link, limit = fleet.link, fleet.limit + EPS
    for u in _sorted_for_insertion(fleet, out, rng):
        best: tuple[float, int, int, float] | None = None
        to_u = [row[u] for row in link]
        from_u = link[u]
        for r, route in enumerate(routes):
            duration = fleet.time[r][u]
            if duration is None:
                continue
            enter, ltime = fleet.enter[r], fleet.link_time[r]
            to_u_time = [row[u] for row in ltime]
            from_u_time = ltime[u]
            for p in range(len(route) + 1):
                if rng.random() < BLINK:
                    continue
                if p == 0:
                    added, took = enter[u], fleet.enter_time[r][u] + duration
                else:
                    before = route[p - 1]
                    added, took = to_u[before], to_u_time[before] + duration
                if p < len(route):
                    after = route[p]
                    added += from_u[after]
                    took += from_u_time[after]
                    if p == 0:
                        added -= enter[after]
                        took -= fleet.enter_time[r][after]
                    else:
                        added -= link[route[p - 1]][after]
                        took -= ltime[route[p - 1]][after]
                if (best is None or added < best[0] - EPS) and span[r] + took <= limit:
                    best = (added, r, p, span[r] + took)
        if best is None:
            return False
        _, r, p, span[r] = best
        routes[r].insert(p, u)
    return True


def _sorted_for_insertion(fleet: Fleet, out: list[int], rng: random.Random) -> list[int]:
    """SISR's orders for putting units back: at random most often, else farthest from the
    robots' starts first, or nearest first."""
    draw = rng.random()
    order = list(out)
    if draw < 0.5:
        rng.shuffle(order)
        return order
    order.sort(key=lambda u: min(row[u] for row in fleet.enter), reverse=draw < 0.8)
    return order
