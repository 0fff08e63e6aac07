"""Pareto local search to a local optimum of the front: the search's last step before it stops.

NSGA-II finds the region of the front; its last few units of travel are routing, which
vehicle-routing local search does better than crossover. From the plans of the front, every
neighbour (`FrontImprover.neighbours` with no random draw: each unit of work handed to each
robot that may do it, each 2-opt* exchange of route tails, and each unit moved in the joint
order of a cluster of several robots, where waiting trades against travel) is scored by the
earliest schedule, which under `kanoa` gives the plan's objectives exactly (spec §4), with no
model. A neighbour that no plan of the archive weakly dominates gets its orders improved and
joins the archive, pushing out what it dominates; it is explored in its turn, until nothing
new is found or the budget of scored neighbours is spent (Paquete, Chiarandini and Stützle's
Pareto local search). Exchanges of two lone robots' whole routes that change no objective
(robots better at one task and worse at another) are explored too, once: from there a move
that was a loss can be a gain. Joint work moves by partner swaps (two robots' whole routes
exchanged where one of them works on joint instances: each takes the other's place). Before a
plan is explored, the routes of its lone robots are
shortened as a vehicle routing problem (`FrontImprover.rerouted`, `kanoa.search.local.routing`):
what neighbours cannot do one move at a time (three routes exchanging rooms at once) would
otherwise cost travel on every point of the front. At a local optimum, ruin and recreate
(`FrontImprover.recreated`, the move of large neighbourhood search) perturbs a plan of the
archive, and the search goes on from there while the budget lasts. What it returns is then
checked by Storm like any candidate.
"""

from __future__ import annotations

import itertools
import math
import random
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from kanoa.model import Robot
from kanoa.pareto import Vector, rounded
from kanoa.schedule import Allocation, Orders, Rules, check_robot_orders, cluster_robots
from kanoa.search.local.improve import EPS
from kanoa.search.local.meetings import MeetingImprover
from kanoa.search.local.routing import Fleet, shorter_routes

RECREATE_COST = 20  # a ruin and recreate counts as this many neighbours of the budget
REROUTE_PER_UNIT = 4  # ruins of the lone robots' routes per instance, before a plan is explored
PATIENCE = 50  # ruin and recreate tries in a row that find nothing, at least, before it stops


@dataclass(frozen=True)
class LocalFront:
    plans: tuple[tuple[Allocation, Orders, Vector], ...]  # non-dominated, by failure
    scored: int  # neighbours scored
    complete: bool  # every plan of the archive was explored: a Pareto local optimum


class FrontImprover(MeetingImprover):
    """`PlanImprover` with the moves of a Pareto local search: plans one move away, each with
    its objectives, and ruin and recreate."""

    def neighbours(
        self,
        allocation: Allocation,
        orders: Orders,
        rules: Rules,
        rng: random.Random | None,
        *,
        tries: int = 16,
        touching: frozenset[str] | None = None,
    ) -> list[tuple[Allocation, Orders, tuple[float, float, float]]]:
        """Plans one move away, for a Pareto local search: `tries` moves drawn at random by
        `rng`, each of one unit of a robot's work (its share of a mission task, its part of a
        consecutive group, or one other instance; never a joint one) to another robot that
        may do it, at the cheapest place in that robot's order. With no `rng`, every such
        move, every 2-opt* move that shortens two routes (`exchange_tails`) and every move
        of a unit in the joint order of a cluster of several robots (`_reorders`). Each comes
        with the whole plan's objectives (failure probability, idle, travel) by the earliest
        schedule; only plans that fit their limits, and only when `orders` fits them."""
        base = self._base_score(allocation, orders)
        if base is None:
            return []
        options = dict(zip(rules.instances, rules.options, strict=True))
        cluster_of = self._cluster_of(allocation)
        moves = [
            (r, unit, q.name)
            for r, unit in self._units(orders)
            for q in self.problem.robots
            if q.name != r and all((q.name,) in options[x] for x in unit)
            if touching is None or r in touching or q.name in touching
        ]
        drawn = moves if rng is None else rng.sample(moves, min(tries, len(moves)))
        # (plan, robots it changes, those whose own order rules are still to check: a moved
        # unit went where they hold, swapped tails were not checked)
        plans: list[tuple[Allocation, Orders, frozenset[str], frozenset[str]]] = []
        for r, unit, q in drawn:
            moved = self._moved(allocation, orders, r, unit, q)
            if moved is not None:
                robots = cluster_of[r] | cluster_of.get(q, frozenset((q,)))
                plans.append((*moved, robots, frozenset()))
        if rng is None:
            for _, a, b, sa, sb in self._tail_exchanges(allocation, orders, options):
                swapped = frozenset((a, b))
                if touching is not None and not swapped & touching:
                    continue
                plans.append((*self._handed(allocation, orders, {a: sa, b: sb}), swapped, swapped))
            for seqs, robots in self._reorders(allocation, orders) if touching is None else ():
                plans.append((allocation, Orders.of_mapping({**orders.of, **seqs}), robots, robots))
        return self._scored(allocation, orders, rules, base, plans)

    def _base_score(self, allocation: Allocation, orders: Orders) -> tuple[float, ...] | None:
        """The whole plan's score, to move from: None when it breaks its limits, or under a
        semantics whose schedule the earliest one does not give (kanoa-2022's clocks)."""
        if self.semantics.predecessor_clock:
            return None
        base = self._plan_score(allocation, orders, frozenset(orders.of))
        return None if base is None or base[0] > EPS else base

    def route_swaps(
        self, allocation: Allocation, orders: Orders, rules: Rules
    ) -> list[tuple[Allocation, Orders, tuple[float, float, float]]]:
        """Plans with two lone robots' whole routes exchanged (one may have none), where each
        may do the other's: the vehicle exchange of heterogeneous fleets. With their
        objectives, as `neighbours` gives them. Many exchanges leave every objective as it
        was (robots that differ in success on one task and make up for it on another), and
        from such a plan a move that was a loss becomes a gain: the Pareto local search takes
        these ties."""
        base = self._base_score(allocation, orders)
        if base is None:
            return []
        options = dict(zip(rules.instances, rules.options, strict=True))
        lone = self._unlinked(allocation, orders)
        robot = self.problem.robot
        plans = []
        for a, b in itertools.combinations(lone, 2):
            sa, sb = orders.of.get(a, ()), orders.of.get(b, ())
            if not (sa or sb):
                continue
            if _ability(robot[a]) == _ability(robot[b]):
                continue  # alike but for the start: only travel can change
            if not (self._may_take(b, [sa], options)[0] and self._may_take(a, [sb], options)[0]):
                continue
            swapped = frozenset((a, b))
            plans.append((*self._handed(allocation, orders, {a: sb, b: sa}), swapped, swapped))
        return self._scored(allocation, orders, rules, base, plans)

    def partner_swaps(
        self, allocation: Allocation, orders: Orders, rules: Rules
    ) -> list[tuple[Allocation, Orders, tuple[float, float, float]]]:
        """Plans with two robots' whole routes exchanged where one of them works on joint
        instances: each takes the other's place in every instance, partners and orders kept,
        so the plan's structure (who waits for whom) is the same under other names. No other
        move hands joint work to another robot (`neighbours` moves lone units only): this one
        lets an idle robot, or one elsewhere, stand in for a partner, a robot from nearer by.
        Robots that are partners somewhere, or alike and starting at the same place, are not
        exchanged. With their objectives, as `neighbours` gives them."""
        base = self._base_score(allocation, orders)
        if base is None:
            return []
        eligible = {i: frozenset(e) for i, e in zip(rules.instances, rules.eligible, strict=True)}
        required = dict(zip(rules.instances, rules.required, strict=True))
        cluster_of = self._cluster_of(allocation)
        robot = self.problem.robot
        rank = {r.name: k for k, r in enumerate(self.problem.robots)}
        partners = {frozenset(p) for _, p in allocation.robots if len(p) > 1}
        joint = sorted({r for p in partners for r in p}, key=rank.__getitem__)

        def may_take(a: str, b: str) -> bool:
            """Whether b may do every instance of a's route in a's place."""
            return all(b in eligible[x] and a not in required[x] for x in orders.of.get(a, ()))

        plans = []
        for a in joint:
            for b in (q.name for q in self.problem.robots):
                if b == a or (b in joint and rank[b] < rank[a]):
                    continue  # each pair once
                if any(a in p and b in p for p in partners):
                    continue
                if (robot[a].start, _ability(robot[a])) == (robot[b].start, _ability(robot[b])):
                    continue  # interchangeable: nothing can change
                if not (may_take(a, b) and may_take(b, a)):
                    continue
                name = {a: b, b: a}
                new_alloc = Allocation(
                    tuple(
                        (i, tuple(sorted((name.get(r, r) for r in p), key=rank.__getitem__)))
                        for i, p in allocation.robots
                    )
                )
                seqs = {name.get(r, r): seq for r, seq in orders.sequences}
                new_orders = Orders(tuple((r, seqs[r]) for r in new_alloc.deployed))
                robots = cluster_of.get(a, frozenset((a,))) | cluster_of.get(b, frozenset((b,)))
                plans.append((new_alloc, new_orders, robots, frozenset()))
        return self._scored(allocation, orders, rules, base, plans)

    def _reorders(
        self, allocation: Allocation, orders: Orders
    ) -> list[tuple[dict[str, tuple[str, ...]], frozenset[str]]]:
        """The same allocation with one unit moved in the joint order of a cluster of several
        robots, or of a lone robot with time windows (`_cluster_moves`, routes lengthened or
        not): the orders in which robots wait more and travel less, or the other way round,
        are trade-offs of the front. Each with the cluster's robots."""
        out = []
        for cluster in cluster_robots(self.mission, allocation):
            mine = {r: orders.of[r] for r in cluster.robots if r in orders.of}
            # a lone robot waits only at time windows (§7): there too, waiting trades against
            # travel (going elsewhere first rather than waiting for a window to open)
            windowed = any(self.mission.instance[i].window for i in cluster.instances)
            if len(mine) < 2 and not (mine and windowed):
                continue
            job = self._cluster_job(allocation, cluster, mine)
            robots = frozenset(cluster.robots)
            out += [(seqs, robots) for seqs in self._cluster_moves(job, mine, longer=True)]
        return out

    def recreated(
        self,
        allocation: Allocation,
        orders: Orders,
        rules: Rules,
        rng: random.Random,
        *,
        size: int,
    ) -> tuple[Allocation, Orders] | None:
        """A plan made by ruin and recreate (Schrimpf et al. 2000), the perturbation of large
        neighbourhood search: `size` robots' shares of mission tasks (none joint) near one
        drawn at random taken out, then put back one by one, in random order, each where it
        adds least travel among the robots that may do it: between blocks of their orders,
        and half the time only with robots as reliable for it as its robot was (so that the
        plan's failure probability can stay). None when the plan breaks a rule."""
        options = dict(zip(rules.instances, rules.options, strict=True))
        partial = self._partial(orders)
        size_of: dict[str, int] = {}
        for i in self.mission.instances:
            size_of[i.mission_task] = size_of.get(i.mission_task, 0) + 1
        shares = [
            (r, u)
            for r, u in self._units(orders)
            if self._task_of(u[0]) not in partial and len(u) == size_of[self._task_of(u[0])]
        ]
        if not shares:
            return None
        loc = self.mission.instance
        seed = rng.choice(shares)
        near = sorted(
            shares, key=lambda ru: self.hop(loc[seed[1][0]].location, loc[ru[1][0]].location)
        )[:size]
        taken = {x for _, u in near for x in u}
        seqs = {r: tuple(x for x in seq if x not in taken) for r, seq in orders.sequences}
        rng.shuffle(near)
        for r, unit in near:
            success = math.prod(self._success(r, x) for x in unit)
            alike = rng.random() < 0.5
            best: tuple[float, str, tuple[str, ...]] | None = None
            for q in self.problem.robots:
                if any((q.name,) not in options[x] for x in unit):
                    continue
                if alike and abs(math.prod(self._success(q.name, x) for x in unit) - success) > EPS:
                    continue
                there = seqs.get(q.name, ())
                cut = 0
                for block in [(), *self._blocks(there)]:
                    cut += len(block)
                    added = self._insertion(q.name, there, unit, cut) + rng.random() * EPS
                    if best is None or added < best[0]:
                        best = (added, q.name, (*there[:cut], *unit, *there[cut:]))
            if best is None:
                return None
            seqs[best[1]] = best[2]
        new_alloc, new_orders = self._handed(allocation, orders, seqs)
        if not self._valid(new_alloc, new_orders, rules):
            return None
        return new_alloc, new_orders

    def rerouted(
        self,
        allocation: Allocation,
        orders: Orders,
        rules: Rules,
        rng: random.Random,
        *,
        iterations: int,
        memo: dict[Any, dict[str, tuple[str, ...]] | None] | None = None,
    ) -> tuple[Allocation, Orders] | None:
        """The plan with the routes of its lone robots (and of the robots it leaves idle)
        shortened as a vehicle routing problem (`kanoa.search.local.routing`): each lone robot's
        share of a mission task is a unit that may go to any of those robots exactly as likely to
        succeed at it. The failure probability and idle stay; None when no shorter routes
        were found, or when they break a rule. `memo` keeps what was found per lone part (its
        robots and their orders), so that plans that differ only elsewhere take the same
        routes at no cost."""
        if self.semantics.predecessor_clock:
            return None
        memo = {} if memo is None else memo
        robots = self._unlinked(allocation, orders)
        key = tuple((r, orders.of.get(r, ())) for r in robots)
        if key not in memo:
            memo[key] = self._shorter_lone_routes(orders, rules, robots, rng, iterations)
        seqs = memo[key]
        if seqs is None:
            return None
        new_alloc, new_orders = self._handed(allocation, orders, seqs)
        if not self._valid(new_alloc, new_orders, rules, frozenset(robots)):
            return None
        return new_alloc, new_orders

    def _shorter_lone_routes(
        self,
        orders: Orders,
        rules: Rules,
        robots: list[str],
        rng: random.Random,
        iterations: int,
    ) -> dict[str, tuple[str, ...]] | None:
        """`rerouted`'s routing problem, solved: the robots' new orders, or None."""
        options = dict(zip(rules.instances, rules.options, strict=True))
        units: list[tuple[str, ...]] = []
        routes: list[list[int]] = []
        for r in robots:
            shares: dict[str, list[str]] = {}
            for x in orders.of.get(r, ()):
                shares.setdefault(self._task_of(x), []).append(x)
            routes.append(list(range(len(units), len(units) + len(shares))))
            units += [tuple(u) for u in shares.values()]
        if len(units) < 2:
            return None
        holder = {u: robots[r] for r, route in enumerate(routes) for u in route}
        loc = self.mission.instance
        hop_times: dict[tuple[int, str, str], int] = {}

        def hop_time(r: int, a: str, b: str) -> int:
            got = hop_times.get((r, a, b))
            if got is None:
                robot = self.problem.robot[robots[r]]
                got = (
                    0
                    if a == b
                    else self.semantics.travel_time(self.distances(a, b), robot.velocity)
                )
                hop_times[r, a, b] = got
            return got

        def time(r: int, u: int) -> int | None:
            unit, q = units[u], robots[r]
            if any((q,) not in options[x] for x in unit):
                return None
            was = math.prod(self._success(holder[u], x) for x in unit)
            if abs(math.prod(self._success(q, x) for x in unit) - was) > EPS:
                return None
            skills = self.problem.robot[q].skills
            spent = sum(self.semantics.duration(skills[loc[x].type].time) for x in unit)
            return spent + sum(
                hop_time(r, loc[a].location, loc[b].location) for a, b in itertools.pairwise(unit)
            )

        limit = self.problem.constraints.time_available
        fleet = Fleet.build(
            tuple(loc[u[0]].location for u in units),
            tuple(loc[u[-1]].location for u in units),
            tuple(self.problem.robot[r].start for r in robots),
            tuple(tuple(time(r, u) for u in range(len(units))) for r in range(len(robots))),
            self.hop,
            hop_time,
            math.inf if limit is None else float(limit),
        )
        shorter = shorter_routes(fleet, routes, rng, iterations)
        if shorter is None:
            return None
        return {
            r: tuple(x for u in route for x in units[u])
            for r, route in zip(robots, shorter, strict=True)
        }

    def _task_of(self, instance: str) -> str:
        return self.mission.instance[instance].mission_task

    def _partial(self, orders: Orders) -> set[str]:
        """Mission tasks whose instances are shared by several robots, or joint."""
        owners: dict[str, set[str]] = {}
        for r, seq in orders.sequences:
            for x in seq:
                inst = self.mission.instance[x]
                owners.setdefault(inst.mission_task, set()).add("*" if inst.joint else r)
        return {t for t, rs in owners.items() if len(rs) > 1 or "*" in rs}

    def objectives(
        self, allocation: Allocation, orders: Orders
    ) -> tuple[float, float, float] | None:
        """The plan's (failure probability, idle, travel) by the earliest schedule; None when
        it does not fit its limits."""
        s = self._plan_score(allocation, orders, frozenset(orders.of))
        return None if s is None or s[0] > EPS else (s[1], s[2], s[3])

    def _moved(
        self, allocation: Allocation, orders: Orders, r: str, unit: tuple[str, ...], q: str
    ) -> tuple[Allocation, Orders] | None:
        """`unit` of r's work handed to q at the cheapest place in q's order that keeps q's
        own rules; None when there is none. (r's order keeps its own: it only lost a unit.)"""
        seqs = orders.of
        there = seqs.get(q, ())
        places = sorted(range(len(there) + 1), key=lambda p: self._insertion(q, there, unit, p))
        best = None
        for p in places:  # cheapest first; the rules checked only until one keeps them
            seq = (*there[:p], *unit, *there[p:])
            if check_robot_orders(
                self.mission, Orders(((q, seq),)), consecutive=self.semantics.consecutive
            ):
                best = seq
                break
        if best is None:
            return None
        rest = tuple(x for x in seqs[r] if x not in unit)
        return self._handed(allocation, orders, {r: rest, q: best})


def pareto_local_search(
    improver: FrontImprover,
    plans: Iterable[tuple[Allocation, Orders]],
    rules: Rules,
    *,
    budget: int,
    rng: random.Random | None = None,
    explored: set[tuple[Allocation, Orders]] | None = None,
) -> LocalFront:
    """The non-dominated plans reachable from `plans` one move at a time, each move to a plan
    that nothing found so far weakly dominates; at most `budget` neighbours scored. Then, with
    `rng`, ruin and recreate from the local optimum found, while the budget lasts and until
    max(PATIENCE, instances) tries in a row leave the front's points as they were. Plans in
    `explored` (which gains those explored here) are not explored again."""
    explored = set() if explored is None else explored
    archive: dict[tuple[Allocation, Orders], Vector] = {}
    todo: deque[tuple[Allocation, Orders]] = deque()

    def offer(allocation: Allocation, orders: Orders, vector: Vector, ties: bool = False) -> None:
        if (allocation, orders) in archive:
            return
        if any(
            _weakly_dominates(v, vector) and (v != vector or not ties) for v in archive.values()
        ):
            return
        for key in [k for k, v in archive.items() if _weakly_dominates(vector, v)]:
            del archive[key]
        archive[allocation, orders] = vector
        todo.append((allocation, orders))

    def offer_improved(allocation: Allocation, orders: Orders, vector: Vector) -> None:
        """A neighbour that nothing found weakly dominates, offered with its orders improved."""
        vector = rounded(vector)
        if any(_weakly_dominates(v, vector) for v in archive.values()):
            return
        better = improver.improve(allocation, orders)
        if better != orders:
            vector = rounded(improver.objectives(allocation, better) or vector)
        offer(allocation, better, vector)

    for allocation, orders in plans:
        vector = improver.objectives(allocation, orders)
        if vector is not None:
            offer(allocation, orders, rounded(vector))
    scored = 0
    tied: dict[tuple[Allocation, Orders], frozenset[str]] = {}
    routes: dict[Any, Any] = {}  # the lone parts rerouted, and what they became
    reroute = REROUTE_PER_UNIT * len(improver.mission.instances)
    # ruin and recreate stops after `patience` tries in a row that left the front as it was
    patience = max(PATIENCE, len(improver.mission.instances))
    seen: set[Vector] = set()
    idle = 0
    while scored < budget:
        if todo:
            allocation, orders = todo.popleft()
            if (allocation, orders) not in archive or (allocation, orders) in explored:
                continue  # pushed out since, or its neighbours seen
            explored.add((allocation, orders))
            # a tie's neighbours worth seeing are the moves of the two robots exchanged
            swapped = tied.get((allocation, orders))
            if swapped is None:
                # its lone robots' routes first: a shorter one dominates it, and is explored
                # instead
                scored += reroute
                shorter = improver.rerouted(
                    allocation,
                    orders,
                    rules,
                    random.Random(len(explored)),
                    iterations=reroute,
                    memo=routes,
                )
                if shorter is not None:
                    vector = improver.objectives(*shorter)
                    if vector is not None:
                        offer(*shorter, rounded(vector))
                        # explored instead when it pushed this plan out (with time windows a
                        # shorter route may wait more: then both stand)
                        if shorter in archive and (allocation, orders) not in archive:
                            continue
            for new_alloc, new_orders, vector in improver.neighbours(
                allocation, orders, rules, None, touching=swapped
            ):
                scored += 1
                offer_improved(new_alloc, new_orders, vector)
            if swapped is None:
                # exchanges of whole routes; one that changes no objective is explored too
                # (not pushing out the plan it came from), but not exchanged again
                here = archive.get((allocation, orders))
                for new_alloc, new_orders, vector in improver.route_swaps(
                    allocation, orders, rules
                ):
                    scored += 1
                    vector = rounded(vector)
                    # beside the plan only while it stands: an offer of an earlier swap may
                    # have pushed it out, and its vector with it
                    stands = (allocation, orders) in archive
                    if vector == here and stands and (new_alloc, new_orders) not in explored:
                        archive[new_alloc, new_orders] = vector
                        tied[new_alloc, new_orders] = _changed(orders, new_orders)
                        todo.append((new_alloc, new_orders))
                    else:
                        offer(new_alloc, new_orders, vector)
                for new_alloc, new_orders, vector in improver.partner_swaps(
                    allocation, orders, rules
                ):
                    scored += 1
                    offer(new_alloc, new_orders, rounded(vector))
                for new_alloc, new_orders, vector in improver.aligned_meetings(
                    allocation, orders, rules
                ):
                    scored += 1
                    offer_improved(new_alloc, new_orders, vector)
        elif rng is not None and archive and idle < patience:
            # a local optimum: ruin and recreate a plan of the archive, and explore from there
            # (a plan as good as the one it came from replaces it: ties are many in routing)
            if set(archive.values()) != seen:
                seen, idle = set(archive.values()), 0
            idle += 1
            plans = list(archive)
            allocation, orders = plans[rng.randrange(len(plans))]
            scored += RECREATE_COST
            made = improver.recreated(allocation, orders, rules, rng, size=rng.randint(2, 5))
            if made is None:
                continue
            better = improver.improve(*made)
            vector = improver.objectives(made[0], better)
            if vector is not None:
                offer(made[0], better, rounded(vector), ties=True)
        else:
            break
    one: dict[Vector, tuple[Allocation, Orders]] = {}
    for plan, v in archive.items():
        one.setdefault(v, plan)
    front = sorted(((a, o, v) for v, (a, o) in one.items()), key=lambda p: p[2])
    return LocalFront(tuple(front), scored, not todo)


def _ability(robot: Robot) -> tuple[float, frozenset[tuple[str, float, float]]]:
    return robot.velocity, frozenset((c.task, c.time, c.success) for c in robot.capabilities)


def _changed(a: Orders, b: Orders) -> frozenset[str]:
    return frozenset(r for r in {*a.of, *b.of} if a.of.get(r) != b.of.get(r))


def _weakly_dominates(a: Vector, b: Vector) -> bool:
    return all(x <= y for x, y in zip(a, b, strict=True))
