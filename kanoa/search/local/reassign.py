"""Better plans by moving work between robots: the search's local steps that change the
allocation, as vehicle-routing local search does. Each builds on
`kanoa.search.local.improve.OrderImprover` (its route costs and schedules) and scores a move on the
robots it changes: failure probability from the robots' success probabilities, idle and travel from
the earliest schedule (exact under `kanoa`; robots that work alone are scored apart, and their
scores kept). Whatever they propose is then checked by Storm like any candidate.

- `relocate` moves a robot's whole share of one mission task (not joint) to another robot that
  may do it, into the place in that robot's order where it adds least travel; the cheapest such
  moves are scored and one is taken when the plan then dominates what it was, or comes nearer
  to fitting its limits.
- `exchange_tails` is 2-opt*: two robots that work alone (or one of them idle) swap the ends of
  their routes, cut between blocks, each end as it was or reversed, when each may do what it
  gets.

The moves of the Pareto local search (plans one move away, ruin and recreate) build on these,
in `kanoa.search.local.pareto_local`.

Under `kanoa-2022`, whose schedules depend on the firing order, nothing is changed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from kanoa.schedule import (
    Allocation,
    Cluster,
    Orders,
    Rules,
    check_orders,
    check_robot_orders,
    cluster_robots,
    constrained_subtrees,
    global_rules_hold,
    is_valid_allocation,
    make_job,
)
from kanoa.search.local.improve import EPS, OrderImprover, score

_Tail = tuple[str, float, list[tuple[str, ...]]]  # first location, inner cost, blocks


class PlanImprover(OrderImprover):
    """`OrderImprover` with moves of work between robots (the allocation changes too)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._together: dict[str, frozenset[str]] | None = None  # see _alone
        self._lone: dict[tuple[str, tuple[str, ...]], tuple[float, float, float, float] | None] = {}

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

        def swaps(
            allocation: Allocation, orders: Orders
        ) -> Iterable[tuple[Allocation, Orders, frozenset[str]]]:
            return (
                (*self._handed(allocation, orders, {a: sa, b: sb}), frozenset((a, b)))
                for _, a, b, sa, sb in self._tail_exchanges(allocation, orders, options)
            )

        return self._descend(allocation, orders, rules, tries, swaps)

    def _tail_exchanges(
        self,
        allocation: Allocation,
        orders: Orders,
        options: dict[str, tuple[tuple[str, ...], ...]],
    ) -> list[tuple[float, str, str, tuple[str, ...], tuple[str, ...]]]:
        """The 2-opt* moves that shorten two lone robots' routes, as (travel saved, negated;
        robot a, robot b, a's new order, b's new order), most saved first. Each robot keeps
        its route up to a cut between blocks and takes the other's tail, as it was or
        reversed (blocks kept as they are)."""
        lone = self._unlinked(allocation, orders)
        blocks = {r: self._blocks(orders.of.get(r, ())) for r in lone}
        ways = {r: self._tails(r, blocks[r]) for r in lone}
        moves = []
        for a, b in itertools.combinations(lone, 2):
            # from which block on the other robot may take the whole tail
            takes_a = self._may_take(b, blocks[a], options)
            takes_b = self._may_take(a, blocks[b], options)
            (head_a, end_a, tails_a), (head_b, end_b, tails_b) = ways[a], ways[b]
            now = head_a[-1] + head_b[-1]
            for i in range(len(blocks[a]) + 1):
                for j in range(len(blocks[b]) + 1):
                    if not (takes_a[i] and takes_b[j]) or (i, j) in (
                        (0, 0),
                        (len(blocks[a]), len(blocks[b])),
                    ):
                        continue
                    # each tail as it was or reversed: (first location, inner cost, blocks)
                    for ta, tb in itertools.product(tails_a[i], tails_b[j]):
                        delta = (
                            head_a[i]
                            + self._enter(end_a[i], tb)
                            + head_b[j]
                            + self._enter(end_b[j], ta)
                            - now
                        )
                        if delta < -EPS:
                            sa = tuple(x for blk in (*blocks[a][:i], *tb[2]) for x in blk)
                            sb = tuple(x for blk in (*blocks[b][:j], *ta[2]) for x in blk)
                            moves.append((delta, a, b, sa, sb))
        moves.sort(key=lambda m: m[0])
        return moves

    def _unlinked(self, allocation: Allocation, orders: Orders) -> list[str]:
        """The robots that work alone (clusters of one) and those doing nothing, which may
        take their work, in problem order: their routes change nobody else's schedule."""
        alone = {
            c.robots[0]
            for c in cluster_robots(self.mission, allocation)
            if len(c.robots) == 1 and c.robots[0] in orders.of
        }
        return [x.name for x in self.problem.robots if x.name in alone or x.name not in orders.of]

    def _tails(
        self, robot: str, blocks: list[tuple[str, ...]]
    ) -> tuple[list[float], list[str], list[list[_Tail]]]:
        """Per cut k of a robot's blocks: the cost of its route up to the cut (k = n: the
        whole route), where it then is, and its tail from the cut as it is and reversed (each
        as first location, inner cost, blocks), so that 2-opt* costs a move in O(1)."""
        loc = self.mission.instance
        n = len(blocks)
        head, end = [0.0], [self.problem.robot[robot].start]
        for blk in blocks:
            head.append(head[-1] + self.hop(end[-1], loc[blk[0]].location) + self._inner(blk))
            end.append(loc[blk[-1]].location)
        forward, backward = [0.0] * (n + 1), [0.0] * (n + 1)
        for k in range(n - 1, -1, -1):
            forward[k] = self._inner(blocks[k])
            backward[k] = backward[k + 1] + self._inner(blocks[k])
            if k + 1 < n:
                forward[k] += self.hop(loc[blocks[k][-1]].location, loc[blocks[k + 1][0]].location)
                forward[k] += forward[k + 1]
                backward[k] += self.hop(loc[blocks[k + 1][-1]].location, loc[blocks[k][0]].location)
        tails: list[list[_Tail]] = []
        for k in range(n + 1):
            if k == n:
                tails.append([("", 0.0, [])])
                continue
            ways = [(loc[blocks[k][0]].location, forward[k], blocks[k:])]
            if n - k > 1:
                ways.append((loc[blocks[-1][0]].location, backward[k], blocks[k:][::-1]))
            tails.append(ways)
        return head, end, tails

    def _enter(self, at: str, tail: _Tail) -> float:
        """What a tail costs from `at`: the hop to its first location and its inner cost."""
        first, inner, blocks = tail
        return self.hop(at, first) + inner if blocks else 0.0

    def _inner(self, unit: Sequence[str]) -> float:
        """The hops between a unit's own instances."""
        loc = self.mission.instance
        return sum(self.hop(loc[a].location, loc[b].location) for a, b in itertools.pairwise(unit))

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

    def _valid(
        self,
        allocation: Allocation,
        orders: Orders,
        rules: Rules,
        robots: frozenset[str] | None = None,
    ) -> bool:
        """The allocation rules and every robot's order rules hold. With `robots` (those a
        move changed, handing instances only to robots that may do them), only the global
        allocation rules and those robots' own order rules: whether they wait on each other
        is left to the earliest schedule that scores the move."""
        if robots is None:
            return bool(is_valid_allocation(self.problem, allocation, rules)) and bool(
                check_orders(
                    self.mission, allocation, orders, consecutive=self.semantics.consecutive
                )
            )
        # a move hands instances only to robots that may do them: the rest of the rules
        if not global_rules_hold(allocation, rules):
            return False
        mine = Orders(tuple((r, seq) for r, seq in orders.sequences if r in robots))
        return bool(check_robot_orders(self.mission, mine, consecutive=self.semantics.consecutive))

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

        def moves(
            allocation: Allocation, orders: Orders
        ) -> Iterable[tuple[Allocation, Orders, frozenset[str]]]:
            cluster_of = self._cluster_of(allocation)
            return (
                (new_alloc, new_orders, cluster_of[r] | cluster_of.get(q, frozenset((q,))))
                for new_alloc, new_orders, r, q in self._relocations(allocation, orders, options)
            )

        return self._descend(allocation, orders, rules, tries, moves)

    def _descend(
        self,
        allocation: Allocation,
        orders: Orders,
        rules: Rules,
        tries: int,
        moves: Callable[[Allocation, Orders], Iterable[tuple[Allocation, Orders, frozenset[str]]]],
    ) -> tuple[Allocation, Orders]:
        """First improvement: the first of the plan's `moves` that `_first_better` takes,
        again and again from the plan it gives, until one round takes none or `tries` plans
        were scored in all."""
        spent = 0
        while spent < tries:
            plans = moves(allocation, orders)
            better, used = self._first_better(allocation, orders, plans, rules, tries - spent)
            spent += used
            if better is None:
                break
            allocation, orders = better
        return allocation, orders

    def _scored(
        self,
        allocation: Allocation,
        orders: Orders,
        rules: Rules,
        base: tuple[float, ...],
        plans: list[tuple[Allocation, Orders, frozenset[str], frozenset[str]]],
    ) -> list[tuple[Allocation, Orders, tuple[float, float, float]]]:
        """The plans that keep the rules and fit their limits, each with the whole plan's
        objectives: the plan now (`base`, from `_plan_score`) with the robots it changes
        scored again (the other robots' successes, idle and travel stay)."""
        out = []
        before: dict[frozenset[str], tuple[float, ...] | None] = {}
        for new_alloc, new_orders, robots, unchecked in plans:
            if not self._valid(new_alloc, new_orders, rules, unchecked):
                continue
            if robots not in before:
                before[robots] = self._plan_score(allocation, orders, robots)
            old, new = before[robots], self._plan_score(new_alloc, new_orders, robots)
            if old is None or new is None or new[0] > EPS:
                continue
            kept = (1.0 - base[1]) / (1.0 - old[1]) if old[1] < 1.0 else 0.0
            vector = (
                1.0 - kept * (1.0 - new[1]),
                base[2] - old[2] + new[2],
                base[3] - old[3] + new[3],
            )
            out.append((new_alloc, new_orders, vector))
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

    def _cluster_of(self, allocation: Allocation) -> dict[str, frozenset[str]]:
        """Each deployed robot's cluster, as the set of its robots."""
        return {
            r: frozenset(c.robots)
            for c in cluster_robots(self.mission, allocation)
            for r in c.robots
        }

    def _plan_score(
        self, allocation: Allocation, orders: Orders, robots: frozenset[str]
    ) -> tuple[float, float, float, float] | None:
        """(excess, failure probability, idle, travel) of the plan of some robots (clusters
        whole)."""
        names = tuple(x.name for x in self.problem.robots if x.name in robots)
        mine = tuple(r for r in names if r in orders.of)
        if all(self._alone(orders.of[r]) for r in mine):  # the sum of lone robots' scores
            total = [0.0, 1.0, 0.0, 0.0]  # excess, success, idle, travel
            for r in mine:
                got = self._lone_score(allocation, r, orders.of[r])
                if got is None:
                    return None
                total = [
                    max(total[0], got[0]),
                    total[1] * got[1],
                    total[2] + got[2],
                    total[3] + got[3],
                ]
            return (total[0], 1.0 - total[1], total[2], total[3])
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

    def _alone(self, seq: tuple[str, ...]) -> bool:
        """Whether a robot with this order works alone: nothing joint, and every ordered or
        consecutive task it has a part of wholly its own."""
        if self._together is None:
            self._together = {}
            for node in constrained_subtrees(self.mission):
                ids = frozenset(i.id for i in node.instances())
                for x in ids:
                    self._together[x] = ids
        mine = set(seq)
        return all(not self.mission.instance[x].joint and self._together[x] <= mine for x in seq)

    def _lone_score(
        self, allocation: Allocation, robot: str, seq: tuple[str, ...]
    ) -> tuple[float, float, float, float] | None:
        """(excess, success, idle, travel) of a robot that works alone (its end over the time
        available), kept: the moves of a local search meet the same orders again and
        again."""
        key = (robot, seq)
        if key not in self._lone:
            job = make_job(
                self.problem,
                self.mission,
                self.distances,
                allocation,
                Cluster((robot,), seq),
                Orders(((robot, seq),)),
                self.semantics,
            )
            s = score(job)
            success = math.prod(step.success for r in job.robots for step in r.steps)
            self._lone[key] = None if s is None else (s.excess, success, s.idle, s.travel)
        return self._lone[key]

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
                inner = self._inner(unit)
                lost = math.prod(self._success(r, x) for x in unit)
                for q in self.problem.robots:
                    if q.name == r or any((q.name,) not in options[x] for x in unit):
                        continue
                    gained = math.prod(self._success(q.name, x) for x in unit)
                    there = seqs.get(q.name, ())
                    for p in range(len(there) + 1):
                        added = self._insertion(q.name, there, unit, p) + inner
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
