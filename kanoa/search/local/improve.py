"""Better robot orders for a fixed allocation: the search's local step (a memetic step).

With the allocation fixed, every cluster's orders can be improved on their own: clusters share
no robot and no rule. Under the `kanoa` semantics the earliest-start schedule (spec §4) gives a
cluster's idle, travel and end exactly, so moves are scored without a model; whatever this
module proposes is then checked by Storm like any other candidate.

- A cluster of one robot has no idle: its best order is the cheapest route that keeps the
  rules, found exactly by `RouteCosts` (a dynamic programme) when the robot's instances are
  few enough, else by 2-opt and or-opt of its blocks, then the moves below.
- A larger cluster is improved by first-improvement local search over its joint order (its
  instances by earliest start; each robot's order is its part of it, so a joint instance moves
  for all its robots at once): move one unit (a run of one mission task's instances, or one
  instance) to another place, cheapest routes first. A move is taken when it brings the
  cluster nearer to fitting the time available and max idle, or, when the cluster fits, when
  it lowers idle or travel without raising the other.

Moves of work between robots, which change the allocation too, are in `kanoa.search.local.reassign`.

Under `kanoa-2022`, whose schedules depend on the firing order, nothing is changed.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from kanoa.model import Distances, Mission, Problem
from kanoa.schedule import (
    Allocation,
    Cluster,
    Job,
    Orders,
    RouteCosts,
    Semantics,
    cluster_robots,
    earliest_schedule,
    lateness,
    make_job,
    robot_steps,
)

EXACT_STATES = 20_000  # most states of a robot's route programme before moves take over
EPS = 1e-9


@dataclass(frozen=True)
class Score:
    """A cluster's orders as the earliest schedule has them."""

    excess: float  # how far over the time available and max idle (0: fits)
    idle: float
    travel: float

    def better_than(self, other: Score) -> bool:
        if self.excess < other.excess - EPS:
            return True
        if self.excess > other.excess + EPS:
            return False
        return (
            self.idle <= other.idle + EPS
            and self.travel <= other.travel + EPS
            and (self.idle < other.idle - EPS or self.travel < other.travel - EPS)
        )


def score(job: Job) -> Score | None:
    """None when the orders wait on each other (a deadlock)."""
    schedule = earliest_schedule(job)
    if schedule is None:
        return None
    idles = [sum(t.start - t.arrive for t in steps) for steps in schedule.values()]
    excess = lateness(job, schedule)
    if job.max_idle is not None:
        excess += max(max(idles, default=0) - job.max_idle, 0) / max(job.max_idle, 1)
    return Score(excess, float(sum(idles)), job.travel_cost)


class OrderImprover:
    """Improves orders for one problem; keeps what repeats across candidates (each robot's
    route programme per instance set, the steps of its hops)."""

    def __init__(
        self,
        problem: Problem,
        mission: Mission,
        distances: Distances,
        semantics: Semantics,
        *,
        budget: int = 60,
    ) -> None:
        self.problem, self.mission, self.distances = problem, mission, distances
        self.semantics = semantics
        self.budget = budget  # schedules computed per cluster
        self._routes: dict[tuple[str, frozenset[str]], RouteCosts] = {}
        self._hop: dict[tuple[str, str], float] = {}
        # per robot, the fewest instances whose route programme grew past EXACT_STATES
        self._too_many: dict[str, int] = {}

    def hop(self, a: str, b: str) -> float:
        got = self._hop.get((a, b))
        if got is None:
            got = self._hop[a, b] = self.semantics.hop_cost(self.distances(a, b))
        return got

    def route_cost(self, robot: str, seq: Sequence[str]) -> float:
        here, cost = self.problem.robot[robot].start, 0.0
        for x in seq:
            at = self.mission.instance[x].location
            cost += self.hop(here, at)
            here = at
        return cost

    def routes(self, robot: str, seq: Sequence[str]) -> RouteCosts:
        key = (robot, frozenset(seq))
        got = self._routes.get(key)
        if got is None:
            got = self._routes[key] = RouteCosts(
                self.mission,
                robot,
                seq,
                self.problem.robot[robot].start,
                self.hop,
                consecutive=self.semantics.consecutive,
                max_states=EXACT_STATES,
            )
        return got

    def improve(self, allocation: Allocation, orders: Orders) -> Orders:
        """Orders at least as good as `orders` in every cluster (the same when none is
        found)."""
        if self.semantics.predecessor_clock:  # kanoa-2022: not the earliest schedule's
            return orders
        new = dict(orders.of)
        for cluster in cluster_robots(self.mission, allocation):
            new.update(self._cluster(allocation, cluster, new))
        return Orders(tuple((r, tuple(new[r])) for r, _ in orders.sequences))

    def _cluster(
        self, allocation: Allocation, cluster: Cluster, orders: dict[str, tuple[str, ...]]
    ) -> dict[str, tuple[str, ...]]:
        mine = {r: orders[r] for r in cluster.robots if r in orders}
        job = self._cluster_job(allocation, cluster, mine)
        best = score(job)
        if best is None:
            return mine
        if len(mine) == 1:  # no idle: the cheapest route that keeps the rules, if it is known
            ((r, seq),) = mine.items()
            cheapest = None
            if len(seq) < self._too_many.get(r, len(self.mission.instances) + 1):
                try:
                    cheapest = next(self.routes(r, seq).sequences(seq), None)
                except OverflowError:  # sets as large as this one go to the moves below
                    self._routes.pop((r, frozenset(seq)), None)
                    self._too_many[r] = len(seq)
            if cheapest is not None:
                if cheapest[1] == seq:
                    return mine
                trial = self._with(job, r, cheapest[1])
                s = score(trial)
                return {r: cheapest[1]} if s is not None and s.better_than(best) else mine
            shorter = self._block_route(r, seq)
            if shorter != seq:  # then the moves below, from there
                trial = self._with(job, r, shorter)
                s = score(trial)
                if s is not None and s.better_than(best):
                    mine, best, job = {r: shorter}, s, trial
        # first improvement over moves of the cluster's joint order, cheapest first; the
        # schedule decides
        spent = 0
        improved = True
        while improved and spent < self.budget:
            improved = False
            for seqs in self._cluster_moves(job, mine):
                spent += 1
                trial = job
                for r, seq in seqs.items():
                    trial = self._with(trial, r, seq)
                s = score(trial)
                if s is not None and s.better_than(best):
                    mine, best, job, improved = {**mine, **seqs}, s, trial, True
                    break
                if spent >= self.budget:
                    break
        return mine

    def _cluster_job(
        self, allocation: Allocation, cluster: Cluster, mine: Mapping[str, tuple[str, ...]]
    ) -> Job:
        """The cluster with its robots doing these orders, as the earliest schedule takes it."""
        return make_job(
            self.problem,
            self.mission,
            self.distances,
            allocation,
            cluster,
            Orders.of_mapping(mine),
            self.semantics,
        )

    def _block_route(self, robot: str, seq: tuple[str, ...]) -> tuple[str, ...]:
        """A shorter route for a lone robot too large for its exact programme: its blocks (runs
        of one mission task's instances, kept as they are) reordered by 2-opt (a run of
        blocks reversed) and or-opt (one block moved), the two classic moves of travelling
        salesman local search, until neither shortens the route; `seq` when they do not, or
        when the result breaks the robot's rules."""
        blocks = self._blocks(seq)
        if len(blocks) < 3:
            return seq
        loc = self.mission.instance
        start = self.problem.robot[robot].start

        def cost(order: Sequence[tuple[str, ...]]) -> float:
            here, total = start, 0.0
            for b in order:
                total += self.hop(here, loc[b[0]].location)
                here = loc[b[-1]].location
            return total

        best, best_cost = list(blocks), cost(blocks)
        improved = True
        while improved:
            improved = False
            n = len(best)
            trials = [
                best[:i] + best[i:j][::-1] + best[j:] for i in range(n) for j in range(i + 2, n + 1)
            ]
            trials += [
                [*rest[:p], best[k], *rest[p:]]
                for k in range(n)
                for rest in [best[:k] + best[k + 1 :]]
                for p in range(n)
                if p != k
            ]
            for t in trials:
                c = cost(t)
                if c < best_cost - EPS:
                    best, best_cost, improved = t, c, True
                    break
        shorter = tuple(x for b in best for x in b)
        if shorter == seq or not keeps_own_rules(self.routes(robot, seq), shorter):
            return seq
        return shorter

    def _cluster_moves(
        self, job: Job, mine: dict[str, tuple[str, ...]], *, longer: bool = False
    ) -> list[dict[str, tuple[str, ...]]]:
        """Orders made by moving one unit (one instance, or one mission task's run of
        instances) elsewhere in the cluster's joint order (its instances by earliest start,
        keeping every robot's order); each robot's order is its part of the joint order, so
        a joint instance moves for all its robots at once and no move makes robots wait on
        each other. Those that keep each robot's rules and do not lengthen the routes (with
        `longer`, also those that do: they may wait less), most travel saved first."""
        schedule = earliest_schedule(job)
        if schedule is None:
            return []
        start = {
            step.instance: t.start
            for r in job.robots
            for step, t in zip(r.steps, schedule[r.robot], strict=True)
        }
        joint = joint_order(start, list(mine.values()), job.predecessors)
        owners: dict[str, list[str]] = {}
        for r, seq in mine.items():
            for x in seq:
                owners.setdefault(x, []).append(r)
        runs = self._blocks(tuple(joint))
        units = [u for u in runs if len(u) > 1] + [(x,) for x in joint]
        found: dict[tuple[tuple[str, tuple[str, ...]], ...], float] = {}
        for unit in units:
            inside = set(unit)
            robots = sorted({r for x in unit for r in owners[x]})
            rests = {r: tuple(x for x in mine[r] if x not in inside) for r in robots}
            parts = {r: tuple(x for x in mine[r] if x in inside) for r in robots}
            rest = [x for x in joint if x not in inside]
            base = sum(self.route_cost(r, mine[r]) for r in robots)
            rest_cost = {r: self.route_cost(r, rests[r]) for r in robots}
            inner = {r: self.route_cost(r, parts[r]) - self._first_hop(r, parts[r]) for r in robots}
            # the place in each robot's remaining order that each place in the joint order gives
            at = dict.fromkeys(robots, 0)
            places: set[tuple[int, ...]] = set()
            for p in range(len(rest) + 1):
                places.add(tuple(at[r] for r in robots))
                if p < len(rest):
                    for r in owners[rest[p]]:
                        if r in at:
                            at[r] += 1
            for place in places:
                seqs = {
                    r: (*rests[r][:k], *parts[r], *rests[r][k:])
                    for r, k in zip(robots, place, strict=True)
                }
                if all(seqs[r] == mine[r] for r in robots):
                    continue
                key = tuple(sorted(seqs.items()))
                if key in found:
                    continue
                delta = (
                    sum(
                        rest_cost[r] + inner[r] + self._insertion(r, rests[r], parts[r], k)
                        for r, k in zip(robots, place, strict=True)
                    )
                    - base
                )
                if (longer or delta <= EPS) and all(
                    keeps_own_rules(self.routes(r, mine[r]), seq) for r, seq in seqs.items()
                ):
                    found[key] = delta
        return [dict(k) for k, _ in sorted(found.items(), key=lambda kv: kv[1])]

    def _first_hop(self, robot: str, seq: Sequence[str]) -> float:
        return self.hop(self.problem.robot[robot].start, self.mission.instance[seq[0]].location)

    def _insertion(self, robot: str, rest: Sequence[str], part: Sequence[str], k: int) -> float:
        """What inserting `part` at place `k` of `rest` adds to the route, its inner hops
        aside."""
        loc = self.mission.instance
        before = loc[rest[k - 1]].location if k else self.problem.robot[robot].start
        cost = self.hop(before, loc[part[0]].location)
        if k < len(rest):
            after = loc[rest[k]].location
            cost += self.hop(loc[part[-1]].location, after) - self.hop(before, after)
        return cost

    def _blocks(self, seq: tuple[str, ...]) -> list[tuple[str, ...]]:
        """A robot's order as runs of one mission task's instances."""
        blocks: list[tuple[str, ...]] = []
        for x in seq:
            task = self.mission.instance[x].mission_task
            if blocks and self.mission.instance[blocks[-1][0]].mission_task == task:
                blocks[-1] = (*blocks[-1], x)
            else:
                blocks.append((x,))
        return blocks

    def _with(self, job: Job, robot: str, order: tuple[str, ...]) -> Job:
        """`job` with `robot` doing the same instances in `order` (the same partners and
        predecessors)."""
        fresh = robot_steps(
            self.problem, self.mission, self.distances, robot, order, self.semantics
        )
        robots = tuple(fresh if r.robot == robot else r for r in job.robots)
        return dataclasses.replace(job, robots=robots)


def keeps_own_rules(routes: RouteCosts, seq: Sequence[str]) -> bool:
    """The robot's own rules (predecessors first, consecutive groups unbroken) hold."""
    left = (1 << len(routes.universe)) - 1
    last = -1
    for x in seq:
        k = routes.index[x]
        if k not in routes.next_steps(left, last):
            return False
        left &= ~(1 << k)
        last = k
    return True


def order_priorities(
    problem: Problem,
    mission: Mission,
    distances: Distances,
    allocation: Allocation,
    orders: Orders,
    semantics: Semantics,
) -> dict[str, float] | None:
    """Priority keys in [0, 1) under which `kanoa.schedule.orders.orders_by_priority` decodes
    `orders`: an order of the instances that keeps every robot's order and every predecessor first
    (instances that start alike, at no cost, would otherwise tie), earliest start first; None
    on a deadlock."""
    start: dict[str, int] = {}
    for cluster in cluster_robots(mission, allocation):
        job = make_job(problem, mission, distances, allocation, cluster, orders, semantics)
        schedule = earliest_schedule(job)
        if schedule is None:
            return None
        for r in job.robots:
            for step, t in zip(r.steps, schedule[r.robot], strict=True):
                start[step.instance] = t.start
    start = {i.id: start[i.id] for i in mission.instances if i.id in start}  # ties: mission order
    ranked = joint_order(start, [seq for _, seq in orders.sequences], mission.predecessors)
    if ranked is None:  # the orders wait on each other
        return None
    n = max(len(ranked), 1)
    return {i: (k + 0.5) / n for k, i in enumerate(ranked)}


def joint_order(
    start: dict[str, int],
    sequences: Sequence[Sequence[str]],
    predecessors: Mapping[str, frozenset[str]],
) -> list[str] | None:
    """The instances of `start` in one order that keeps every robot's order and every
    predecessor first, earliest start first (instances that start alike, at no cost, would
    otherwise tie); None when the orders wait on each other."""
    after: dict[str, set[str]] = {i: set() for i in start}  # what must come before each
    for seq in sequences:
        for a, b in itertools.pairwise(seq):
            after[b].add(a)
    for i in start:
        after[i] |= {p for p in predecessors.get(i, ()) if p in start}
    place = {i: k for k, i in enumerate(start)}
    waiting = {i: len(before) for i, before in after.items()}
    then: dict[str, list[str]] = {i: [] for i in start}
    for i, before in after.items():
        for p in before:
            then[p].append(i)
    ready = [(start[i], place[i], i) for i, w in waiting.items() if w == 0]
    heapq.heapify(ready)
    ranked: list[str] = []
    while ready:
        _, _, i = heapq.heappop(ready)
        ranked.append(i)
        for j in then[i]:
            waiting[j] -= 1
            if waiting[j] == 0:
                heapq.heappush(ready, (start[j], place[j], j))
    return ranked if len(ranked) == len(start) else None
