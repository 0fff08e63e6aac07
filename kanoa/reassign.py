"""Better plans by moving work between robots: the search's local steps that change the
allocation, as vehicle-routing local search does. Each builds on `kanoa.improve.OrderImprover`
(its route costs and schedules) and scores a move on the robots it changes: failure
probability from the robots' success probabilities, idle and travel from the earliest schedule
(exact under `kanoa`). Whatever they propose is then checked by Storm like any candidate.

- `relocate` moves a robot's whole share of one mission task (not joint) to another robot that
  may do it, into the place in that robot's order where it adds least travel; the cheapest such
  moves are scored and one is taken when the plan then dominates what it was, or comes nearer
  to fitting its limits.
- `exchange_tails` is 2-opt*: two robots that work alone (or one of them idle) swap the ends of
  their routes, cut between blocks, when each may do what it gets.
- `neighbours` draws plans one move away for a Pareto local search: a unit of a robot's work
  (its share of a mission task, its part of a consecutive group, one instance) handed to
  another robot, each with the whole plan's objectives, so that the search checks only those
  that no plan found so far dominates.

Under `kanoa-2022`, whose schedules depend on the firing order, nothing is changed.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Iterable

from kanoa.allocate import Allocation, Rules, is_valid_allocation
from kanoa.cluster import Cluster, cluster_robots
from kanoa.improve import EPS, OrderImprover, keeps_own_rules, score
from kanoa.orders import Orders, RouteCosts, check_orders
from kanoa.semantics import make_job


class PlanImprover(OrderImprover):
    """`OrderImprover` with moves of work between robots (the allocation changes too)."""

    def exchange_tails(
        self, allocation: Allocation, orders: Orders, rules: Rules, *, tries: int = 24
    ) -> tuple[Allocation, Orders]:
        """A plan at least as good, by the 2-opt* move of vehicle routing: two robots that
        each work alone (clusters of one) swap the ends of their routes, cut between blocks
        (runs of one mission task's instances, none joint), when each may do what it gets.
        The swaps that save most travel come first, at most `tries` are scored (as
        `relocate` does) and the first that makes the plan dominate is taken, again and
        again."""
        if self.semantics.predecessor_clock:
            return allocation, orders
        options = dict(zip(rules.instances, rules.options, strict=True))
        spent = 0
        while spent < tries:
            alone = {
                c.robots[0]
                for c in cluster_robots(self.mission, allocation)
                if len(c.robots) == 1 and c.robots[0] in orders.of
            }
            # and the robots doing nothing, which may take a tail
            lone = [
                x.name for x in self.problem.robots if x.name in alone or x.name not in orders.of
            ]
            blocks = {r: self._blocks(orders.of.get(r, ())) for r in lone}
            now = {r: self.route_cost(r, orders.of.get(r, ())) for r in lone}
            moves = []
            for a, b in itertools.combinations(lone, 2):
                # from which block on the other robot may take the whole tail
                takes_a = self._may_take(b, blocks[a], options)
                takes_b = self._may_take(a, blocks[b], options)
                for i in range(len(blocks[a]) + 1):
                    for j in range(len(blocks[b]) + 1):
                        if not (takes_a[i] and takes_b[j]) or (i, j) in (
                            (0, 0),
                            (len(blocks[a]), len(blocks[b])),
                        ):
                            continue
                        sa = tuple(x for blk in (*blocks[a][:i], *blocks[b][j:]) for x in blk)
                        sb = tuple(x for blk in (*blocks[b][:j], *blocks[a][i:]) for x in blk)
                        delta = self.route_cost(a, sa) + self.route_cost(b, sb) - now[a] - now[b]
                        if delta < -EPS:
                            moves.append((delta, a, b, sa, sb))
            moves.sort(key=lambda m: m[0])
            plans = (
                (*self._handed(allocation, orders, {a: sa, b: sb}), frozenset((a, b)))
                for _, a, b, sa, sb in moves
            )
            better, used = self._first_better(allocation, orders, plans, rules, tries - spent)
            spent += used
            if better is None:
                break
            allocation, orders = better
        return allocation, orders

    @staticmethod
    def _may_take(
        robot: str,
        blocks: list[tuple[str, ...]],
        options: dict[str, tuple[tuple[str, ...], ...]],
    ) -> list[bool]:
        """Per cut 0..len(blocks): whether `robot` alone may do every block from there on."""
        out = [True] * (len(blocks) + 1)
        for k in range(len(blocks) - 1, -1, -1):
            out[k] = out[k + 1] and all((robot,) in options[x] for x in blocks[k])
        return out

    def _handed(
        self, allocation: Allocation, orders: Orders, seqs: dict[str, tuple[str, ...]]
    ) -> tuple[Allocation, Orders]:
        """The plan with these robots doing these orders, each instance in them that another
        robot held handed to that robot alone; robots listed as the allocation deploys them,
        as orders decoded from genes are."""
        of = dict(allocation.of)
        for r, seq in seqs.items():
            for x in seq:
                if r not in of[x]:
                    of[x] = (r,)
        new_alloc = Allocation(tuple((i, of[i]) for i, _ in allocation.robots))
        new_seqs = {**orders.of, **seqs}
        return new_alloc, Orders(tuple((r, new_seqs[r]) for r in new_alloc.deployed))

    def _first_better(
        self,
        allocation: Allocation,
        orders: Orders,
        plans: Iterable[tuple[Allocation, Orders, frozenset[str]]],
        rules: Rules,
        tries: int,
    ) -> tuple[tuple[Allocation, Orders] | None, int]:
        """The first of `plans` (each with the robots whose plan it changes, clusters whole)
        that keeps the rules and that `_plan_better` prefers to the plan now, scoring at most
        `tries`; and how many it scored."""
        before: dict[frozenset[str], tuple[float, ...] | None] = {}
        spent = 0
        for new_alloc, new_orders, robots in plans:
            if spent >= tries:
                break
            if not self._valid(new_alloc, new_orders, rules):
                continue
            spent += 1
            if robots not in before:
                before[robots] = self._plan_score(allocation, orders, robots)
            old = before[robots]
            s = self._plan_score(new_alloc, new_orders, robots)
            if old is not None and s is not None and _plan_better(s, old):
                return (new_alloc, new_orders), spent
        return None, spent

    def _valid(self, allocation: Allocation, orders: Orders, rules: Rules) -> bool:
        """The allocation rules and every robot's order rules hold."""
        return bool(is_valid_allocation(self.problem, allocation, rules)) and check_orders(
            self.mission, allocation, orders, consecutive=self.semantics.consecutive
        )

    def relocate(
        self, allocation: Allocation, orders: Orders, rules: Rules, *, tries: int = 24
    ) -> tuple[Allocation, Orders]:
        """A plan at least as good, by moving robots' shares of mission tasks between robots
        (first improvement, at most `tries` schedules). A move from robot r to robot q
        changes only the clusters of r and q (what the moved share is linked to was in r's),
        so the plan is compared on the robots of those two clusters."""
        if self.semantics.predecessor_clock:
            return allocation, orders
        options = dict(zip(rules.instances, rules.options, strict=True))
        spent = 0
        while spent < tries:
            cluster_of = {
                r: frozenset(c.robots)
                for c in cluster_robots(self.mission, allocation)
                for r in c.robots
            }
            plans = (
                (new_alloc, new_orders, cluster_of[r] | cluster_of.get(q, frozenset((q,))))
                for new_alloc, new_orders, r, q in self._relocations(allocation, orders, options)
            )
            better, used = self._first_better(allocation, orders, plans, rules, tries - spent)
            spent += used
            if better is None:
                break
            allocation, orders = better
        return allocation, orders

    def neighbours(
        self,
        allocation: Allocation,
        orders: Orders,
        rules: Rules,
        rng: random.Random,
        *,
        tries: int = 16,
    ) -> list[tuple[Allocation, Orders, tuple[float, float, float]]]:
        """Plans one move away, for a Pareto local search: `tries` moves drawn at random, each
        of one unit of a robot's work (its share of a mission task, its part of a consecutive
        group, or one other instance; never a joint one) to another robot that may do it, at
        the cheapest place in that robot's order. Each comes with the whole plan's objectives
        (failure probability, idle, travel) by the earliest schedule; only plans that fit
        their limits, and only when `orders` fits them."""
        if self.semantics.predecessor_clock:
            return []
        everyone = frozenset(orders.of)
        base = self._plan_score(allocation, orders, everyone)
        if base is None or base[0] > EPS:
            return []
        options = dict(zip(rules.instances, rules.options, strict=True))
        cluster_of = {
            r: frozenset(c.robots)
            for c in cluster_robots(self.mission, allocation)
            for r in c.robots
        }
        moves = [
            (r, unit, q.name)
            for r, unit in self._units(orders)
            for q in self.problem.robots
            if q.name != r and all((q.name,) in options[x] for x in unit)
        ]
        out = []
        before: dict[frozenset[str], tuple[float, ...] | None] = {}
        for r, unit, q in rng.sample(moves, min(tries, len(moves))):
            moved = self._moved(allocation, orders, r, unit, q)
            if moved is None:
                continue
            new_alloc, new_orders = moved
            if not is_valid_allocation(self.problem, new_alloc, rules):
                continue
            robots = cluster_of[r] | cluster_of.get(q, frozenset((q,)))
            if robots not in before:
                before[robots] = self._plan_score(allocation, orders, robots)
            old, new = before[robots], self._plan_score(new_alloc, new_orders, robots)
            if old is None or new is None or new[0] > EPS:
                continue
            kept = (1.0 - base[1]) / (1.0 - old[1]) if old[1] < 1.0 else 0.0
            out.append(
                (
                    new_alloc,
                    new_orders,
                    (
                        1.0 - kept * (1.0 - new[1]),
                        base[2] - old[2] + new[2],
                        base[3] - old[3] + new[3],
                    ),
                )
            )
        return out

    def _units(self, orders: Orders) -> list[tuple[str, tuple[str, ...]]]:
        """(robot, unit) for every unit of work a robot may hand on: its share of a mission
        task, its part of a consecutive group, each other instance (none joint)."""
        group_of = {x: k for k, g in enumerate(self.mission.consecutive_groups) for x in g}
        out: list[tuple[str, tuple[str, ...]]] = []
        for r, seq in orders.sequences:
            shares: dict[str, list[str]] = {}
            parts: dict[tuple[str, int], list[str]] = {}
            for x in seq:
                inst = self.mission.instance[x]
                if inst.joint:
                    continue
                shares.setdefault(inst.mission_task, []).append(x)
                parts.setdefault((x, -1) if x not in group_of else ("", group_of[x]), []).append(x)
            units = dict.fromkeys(tuple(u) for u in (*shares.values(), *parts.values()))
            out += [(r, u) for u in units]
        return out

    def _moved(
        self, allocation: Allocation, orders: Orders, r: str, unit: tuple[str, ...], q: str
    ) -> tuple[Allocation, Orders] | None:
        """`unit` of r's work handed to q at the cheapest place in q's order that keeps q's
        rules; None when there is none."""
        seqs = orders.of
        there = seqs.get(q, ())
        mine = (*there, *unit)
        routes = RouteCosts(  # not kept: its rules only, for a set seen once
            self.mission,
            q,
            mine,
            self.problem.robot[q].start,
            self.hop,
            consecutive=self.semantics.consecutive,
        )
        best: tuple[float, tuple[str, ...]] | None = None
        for p in range(len(there) + 1):
            seq = (*there[:p], *unit, *there[p:])
            cost = self.route_cost(q, seq)
            if (best is None or cost < best[0] - EPS) and keeps_own_rules(routes, seq):
                best = (cost, seq)
        if best is None:
            return None
        rest = tuple(x for x in seqs[r] if x not in unit)
        new_alloc, new_orders = self._handed(allocation, orders, {r: rest, q: best[1]})
        if not check_orders(
            self.mission, new_alloc, new_orders, consecutive=self.semantics.consecutive
        ):
            return None
        return new_alloc, new_orders

    def _plan_score(
        self, allocation: Allocation, orders: Orders, robots: frozenset[str]
    ) -> tuple[float, float, float, float] | None:
        """(excess, failure probability, idle, travel) of the plan of some robots (clusters
        whole)."""
        names = tuple(x.name for x in self.problem.robots if x.name in robots)
        mine = tuple(r for r in names if r in orders.of)
        everything = Cluster(mine, tuple(i.id for i in self.mission.instances))
        job = make_job(
            self.problem,
            self.mission,
            self.distances,
            allocation,
            everything,
            orders,
            self.semantics,
        )
        s = score(job)
        if s is None:
            return None
        success = 1.0
        for r in job.robots:
            for step in r.steps:
                success *= step.success
        return (s.excess, 1.0 - success, s.idle, s.travel)

    def _relocations(
        self,
        allocation: Allocation,
        orders: Orders,
        options: dict[str, tuple[tuple[str, ...], ...]],
    ) -> list[tuple[Allocation, Orders, str, str]]:
        """Moves of one robot's share of one mission task to another robot, each at its
        cheapest place there, those that save most travel (or gain most success) first."""
        seqs = orders.of
        moves: list[tuple[float, float, str, tuple[str, ...], str, int]] = []
        cost = {r: self.route_cost(r, seq) for r, seq in seqs.items()}  # once per robot
        for r, seq in seqs.items():
            shares: dict[str, list[str]] = {}
            for x in seq:
                inst = self.mission.instance[x]
                if not inst.joint:
                    shares.setdefault(inst.mission_task, []).append(x)
            for unit in shares.values():
                rest = tuple(x for x in seq if x not in unit)
                saved = cost[r] - self.route_cost(r, rest)
                lost = math.prod(self._success(r, x) for x in unit)
                for q in self.problem.robots:
                    if q.name == r or any((q.name,) not in options[x] for x in unit):
                        continue
                    gained = math.prod(self._success(q.name, x) for x in unit)
                    there = seqs.get(q.name, ())
                    for p in range(len(there) + 1):
                        new = (*there[:p], *unit, *there[p:])
                        added = self.route_cost(q.name, new) - cost.get(q.name, 0.0)
                        delta = added - saved
                        if delta < -EPS or (delta <= EPS and gained > lost + EPS):
                            moves.append((delta, lost - gained, r, tuple(unit), q.name, p))
        moves.sort()
        out = []
        for _, _, r, unit, q, p in moves:
            there = seqs.get(q, ())
            rest = tuple(x for x in seqs[r] if x not in unit)
            new_alloc, new_orders = self._handed(
                allocation, orders, {r: rest, q: (*there[:p], *unit, *there[p:])}
            )
            out.append((new_alloc, new_orders, r, q))
        return out

    def _success(self, robot: str, instance: str) -> float:
        return self.problem.robot[robot].skills[self.mission.instance[instance].type].success


def _plan_better(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """(excess, failure, idle, travel): nearer to fitting, or fitting and dominating."""
    if a[0] < b[0] - EPS:
        return True
    if a[0] > b[0] + EPS or b[0] > EPS:
        return False
    rest = list(zip(a[1:], b[1:], strict=True))
    return all(x <= y + EPS for x, y in rest) and any(x < y - EPS for x, y in rest)
