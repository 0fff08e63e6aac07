"""Meetings aligned: plans where the robots of a joint task arrive together.

A joint task starts when the last of its robots arrives; the others wait, and under the
earliest schedule that wait is idle (spec §4). On a connected mission the plans with least idle
are those where the early robots fill the wait with work of their own on the way: a few single
tasks taken from other robots, whose detour makes them arrive exactly when the last one does.
Such a plan is many moves away from one whose robots go straight (each lone move adds travel
and leaves the wait, so nothing on the way there is non-dominated), and a search rarely finds
it: on `floor24` no search with 20 times the default budget did, and this move finds idle 0
at travel 286 from the default front.

`MeetingImprover.aligned_meetings` builds them: for each joint instance some robot waits at,
each of its robots may take a chain of up to CHAIN units of other robots' work (the POOL
nearest to its way there, each unit as `FrontImprover` hands them on) just before it; for
each arrival time some robot can reach, each robot takes the chain arriving latest by then
(the cheapest of those), and the plan is scored by the earliest schedule, like every
neighbour of the Pareto local search (`kanoa.search.local.pareto_local`), which offers them to its
archive.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

from kanoa.schedule import (
    Allocation,
    Cluster,
    Orders,
    Rules,
    Timing,
    cluster_robots,
    earliest_schedule,
    make_job,
)
from kanoa.search.local.improve import EPS
from kanoa.search.local.reassign import PlanImprover

CHAIN = 3  # most units a robot takes on its way to a meeting
POOL = 8  # units it chooses them from: the nearest to its way
TARGETS = 24  # arrival times tried per meeting, the earliest first

Unit = tuple[str, ...]
Chain = tuple[tuple[str, Unit], ...]  # (robot that held it, unit) in the order done


@dataclass(frozen=True)
class Way:
    """A robot's way to a meeting: from the step after its last joint one before (or from its
    start), where it is then and when it leaves."""

    robot: str
    first: int  # index in its order where the way begins
    index: int  # index of the meeting in its order
    here: str
    leaves: int


@dataclass(frozen=True)
class Meeting:
    instance: str  # joint
    ways: tuple[Way, ...]


class MeetingImprover(PlanImprover):
    """`PlanImprover` with plans whose robots fill their waits at joint tasks with work."""

    def aligned_meetings(
        self, allocation: Allocation, orders: Orders, rules: Rules
    ) -> list[tuple[Allocation, Orders, tuple[float, float, float]]]:
        """Plans where the robots of a joint instance that some robot waits at each do up to
        CHAIN units of other robots' work on their way to it, arriving no later than a common
        time; each with the whole plan's objectives by the earliest schedule. None under a
        semantics whose schedule the earliest one does not give, or from a plan over its
        limits."""
        if self.semantics.predecessor_clock:
            return []
        base = self._plan_score(allocation, orders, frozenset(orders.of))
        if base is None or base[0] > EPS:
            return []
        options = dict(zip(rules.instances, rules.options, strict=True))
        units = [
            (r, u)
            for r, u in self._units(orders)
            if not any(self.mission.instance[x].joint for x in u)
        ]
        plans: list[tuple[Allocation, Orders, frozenset[str], frozenset[str]]] = []
        seen: set[Orders] = set()
        for cluster in cluster_robots(self.mission, allocation):
            for meeting in self._waits(allocation, orders, cluster):
                for seqs in self._aligned(meeting, units, options, orders):
                    new_alloc, new_orders = self._handed(allocation, orders, seqs)
                    if new_orders in seen:
                        continue
                    seen.add(new_orders)
                    changed = frozenset(new_orders.of) | frozenset(orders.of)
                    plans.append((new_alloc, new_orders, changed, frozenset(seqs)))
        return self._scored(allocation, orders, rules, base, plans)

    def _waits(self, allocation: Allocation, orders: Orders, cluster: Cluster) -> list[Meeting]:
        """The joint instances of the cluster that some robot waits at, in order of start."""
        job = make_job(
            self.problem, self.mission, self.distances, allocation, cluster, orders, self.semantics
        )
        schedule = earliest_schedule(job)
        if schedule is None:
            return []
        out: list[tuple[int, Meeting]] = []
        for x in job.instances:
            robots = job.partners.get(x, ())
            if len(robots) < 2:
                continue
            ways = []
            waited = False
            start = 0
            for r in robots:
                k, _ = job.step_of[r, x]
                timing: Sequence[Timing] = schedule[r]
                waited |= timing[k].start > timing[k].arrive
                start = timing[k].start
                mine = next(s for s in job.robots if s.robot == r)
                # its way there: from the step after its last joint one (or from its start)
                first = max(
                    (j + 1 for j in range(k) if len(job.partners[mine.steps[j].instance]) > 1),
                    default=0,
                )
                here = mine.steps[first - 1].location if first else mine.start
                leaves = timing[first - 1].end if first else mine.available
                ways.append(Way(r, first, k, here, leaves))
            if waited:
                out.append((start, Meeting(x, tuple(ways))))
        out.sort(key=lambda w: w[0])
        return [m for _, m in out]

    def _aligned(
        self,
        meeting: Meeting,
        units: list[tuple[str, Unit]],
        options: dict[str, tuple[tuple[str, ...], ...]],
        orders: Orders,
    ) -> list[dict[str, tuple[str, ...]]]:
        """New orders of the meeting's robots (and of those whose units they take): per
        arrival time some robot can reach, each robot's chain arriving latest by then."""
        at = self.mission.instance[meeting.instance].location
        partners = {w.robot for w in meeting.ways}
        reach: dict[str, dict[int, tuple[float, int, Chain]]] = {}
        for w in meeting.ways:
            mine = [
                (q, u)
                for q, u in units
                if q not in partners and all((w.robot,) in options[x] for x in u)
            ]
            mine.sort(key=lambda qu: self._detour(w.here, qu[1], at))
            reach[w.robot] = self._arrivals(w, orders.of[w.robot], at, mine[:POOL])
        times = sorted({t for arrivals in reach.values() for t in arrivals})
        # the meeting as it is: each robot on its way with nothing more
        latest = max(
            min(t for t, (_, _, chain) in arrivals.items() if not chain)
            for arrivals in reach.values()
        )
        out = []
        for target in [t for t in times if t >= latest][:TARGETS]:
            taken: set[str] = set()
            chains: dict[str, tuple[int, Chain]] = {}
            for r, arrivals in reach.items():
                # the latest arrival by then (least wait), the cheapest chain for it
                fits = [
                    (t, -cost, at_, chain)
                    for t, (cost, at_, chain) in arrivals.items()
                    if t <= target and not any(x in taken for _, u in chain for x in u)
                ]
                if fits:
                    _, _, place, chain = max(fits, key=lambda f: f[:2])
                    chains[r] = (place, chain)
                    taken.update(x for _, u in chain for x in u)
            if not any(chain for _, chain in chains.values()):
                continue
            seqs = dict(orders.of)
            for _, chain in chains.values():
                for q, u in chain:
                    seqs[q] = tuple(x for x in seqs[q] if x not in u)
            for r, (place, chain) in chains.items():
                seq = seqs[r]
                seqs[r] = (*seq[:place], *(x for _, u in chain for x in u), *seq[place:])
            changed = {r for r in seqs if seqs[r] != orders.of.get(r)}
            out.append({r: seqs[r] for r in changed})
        return out

    def _arrivals(
        self, way: Way, seq: tuple[str, ...], at: str, pool: list[tuple[str, Unit]]
    ) -> dict[int, tuple[float, int, Chain]]:
        """Arrival time at `at` -> (travel cost, place in the robot's order, chain) of the
        cheapest way there with a chain of units from `pool` inserted somewhere on it, as if
        nothing on the way waited."""
        out: dict[int, tuple[float, int, Chain]] = {}
        robot = way.robot
        for n in range(CHAIN + 1):
            for chain in itertools.permutations(pool, n):
                inserted = [x for _, u in chain for x in u]
                for place in range(way.first, way.index + 1) if chain else (way.index,):
                    path = [*seq[way.first : place], *inserted, *seq[place : way.index]]
                    time, cost, loc = way.leaves, 0.0, way.here
                    for x in path:
                        there = self.mission.instance[x].location
                        time += self._hop_time(robot, loc, there) + self._duration(robot, x)
                        cost += self.hop(loc, there)
                        loc = there
                    time += self._hop_time(robot, loc, at)
                    cost += self.hop(loc, at)
                    if time not in out or cost < out[time][0]:
                        out[time] = (cost, place, chain)
        return out

    def _detour(self, here: str, unit: Unit, at: str) -> float:
        first = self.mission.instance[unit[0]].location
        last = self.mission.instance[unit[-1]].location
        return self.hop(here, first) + self.hop(last, at) - self.hop(here, at)

    def _hop_time(self, robot: str, a: str, b: str) -> int:
        return self.semantics.travel_time(self.distances(a, b), self.problem.robot[robot].velocity)

    def _duration(self, robot: str, instance: str) -> int:
        inst = self.mission.instance[instance]
        return self.semantics.duration(self.problem.robot[robot].skills[inst.type].time)
