"""The direct encoding's operators: seeded sampling, crossover and mutation per instance, the
repair that enforces the global allocation rules, duplicate elimination, and greedy seeds."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pymoo.core.crossover import Crossover
from pymoo.core.duplicate import DuplicateElimination
from pymoo.core.mutation import Mutation
from pymoo.core.repair import Repair
from pymoo.core.sampling import Sampling

from kanoa.model import Distances, Mission, Problem
from kanoa.schedule import Allocation, Rules
from kanoa.search.encoding import GENE_MAX, DirectEncoding

# ---- operators of the direct encoding


class SeededSampling(Sampling):
    """Random genes, with the greedy constructions in the first rows."""

    def __init__(self, seeds: list[np.ndarray]) -> None:
        super().__init__()
        self.seeds = seeds

    def _do(
        self, problem: Any, n_samples: int, *args: Any, random_state: Any = None, **kwargs: Any
    ) -> np.ndarray:
        X = random_state.random((n_samples, problem.n_var)) * GENE_MAX
        for k, s in enumerate(self.seeds[:n_samples]):
            X[k] = s
        return X


class InstanceCrossover(Crossover):
    """Uniform crossover per instance: a child takes both genes of an instance (robots and
    priority) from the same parent, so good sub-assignments travel together."""

    def __init__(self, n: int) -> None:
        super().__init__(n_parents=2, n_offsprings=2)
        self.n = n

    def _do(
        self, problem: Any, X: np.ndarray, *args: Any, random_state: Any = None, **kwargs: Any
    ) -> np.ndarray:
        _, n_matings, _ = X.shape
        out = X.copy()
        for m in range(n_matings):
            swap = random_state.random(self.n) < 0.5
            idx = np.concatenate([swap, swap])
            out[0, m, idx], out[1, m, idx] = X[1, m, idx], X[0, m, idx]
        return out


class InstanceMutation(Mutation):
    """One change per child, chosen at random: new robots for one instance; two instances of
    one robot swap priorities (a change of its order); priorities drift; or one mission task
    moves as a whole to one robot (single moves rarely pay off alone: a robot's route changes
    only when a whole room changes hands)."""

    def __init__(self, encoding: DirectEncoding) -> None:
        super().__init__()
        self.n = encoding.n
        self.encoding = encoding
        self.index = {i: k for k, i in enumerate(encoding.ids)}
        # mission task -> [(gene index, {robot: option index with that robot alone})]
        groups: dict[str, list[tuple[int, dict[str, int]]]] = {}
        for k, (i, opts) in enumerate(zip(encoding.ids, encoding.options, strict=True)):
            solo = {o[0]: j for j, o in enumerate(opts) if len(o) == 1}
            if solo:
                groups.setdefault(encoding.mission.instance[i].mission_task, []).append((k, solo))
        self.groups = [g for g in groups.values() if len(g) > 1]
        self.sizes = [len(o) for o in encoding.options]

    def _pair(self, row: np.ndarray, random_state: Any) -> tuple[int, int]:
        """Two instances of one robot (swapping their priorities changes its order)."""
        allocation, _ = self.encoding.decode(np.clip(row, 0.0, GENE_MAX))
        lists = [t for t in allocation.tasks.values() if len(t) > 1]
        if not lists:
            a, b = random_state.integers(0, self.n, 2)
            return int(a), int(b)
        mine = lists[random_state.integers(0, len(lists))]
        a, b = random_state.choice(len(mine), 2, replace=False)
        return self.index[mine[a]], self.index[mine[b]]

    def _move_group(self, row: np.ndarray, random_state: Any) -> None:
        group = self.groups[random_state.integers(0, len(self.groups))]
        robots = sorted(set.intersection(*(set(solo) for _, solo in group)) or set(group[0][1]))
        robot = robots[random_state.integers(0, len(robots))]
        for k, solo in group:
            if robot in solo:
                row[k] = (solo[robot] + 0.5) / self.sizes[k]

    def _do(
        self, problem: Any, X: np.ndarray, *args: Any, random_state: Any = None, **kwargs: Any
    ) -> np.ndarray:
        X = X.copy()
        n = self.n
        for row in X:
            # One kind of change per child: small steps, so a good parent's neighbours are
            # tried one at a time.
            kind = random_state.integers(0, 4 if self.groups else 3)
            if kind == 0:  # new robots for one instance
                k = random_state.integers(0, n)
                row[k] = random_state.random() * GENE_MAX
            elif kind == 1:  # two instances of one robot change places in its order
                a, b = self._pair(row, random_state)
                row[n + a], row[n + b] = row[n + b], row[n + a]
            elif kind == 2:  # priorities drift: small changes of order
                drift = random_state.random(n) < 2.0 / n
                row[n:][drift] += random_state.normal(0, 0.1, int(drift.sum()))
            else:  # one mission task moves as a whole to one robot
                self._move_group(row, random_state)
        return X


class AllocationRepair(Repair):
    """Clips genes into range; then, where the global allocation rules break, changes option
    genes (only to other options of the same instance, so capability, work areas, `allocate`
    lines and robots needed still hold) until they hold or no single move helps."""

    def __init__(self, encoding: DirectEncoding) -> None:
        super().__init__()
        self.encoding = encoding

    def _do(self, problem: Any, X: np.ndarray, **kwargs: Any) -> np.ndarray:
        X = np.clip(X, 0.0, GENE_MAX)
        enc = self.encoding
        if not enc.rules.global_rules:
            return X
        for row in X:
            before = enc.choice(row)
            after = repair_choice(enc.rules, before, enc.groups)
            for k, (a, b) in enumerate(zip(before, after, strict=True)):
                if a != b:
                    row[k] = (b + 0.5) / len(enc.options[k])
        return X


def repair_choice(rules: Rules, choice: Sequence[int], groups: Sequence[int]) -> list[int]:
    """Option indices per instance that meet the task limits and `all robot deployed`, found
    by moves from `choice` that each replace one robot of one instance by another: an
    instance goes from a robot over its limit to one under it (an undeployed robot first), or
    an undeployed robot takes an instance from a robot that keeps another. Single moves come
    first, preferring robots that already do part of the same mission task (`groups`: its
    index per instance), so rooms stay together; when none helps, a chain of moves through
    robots whose counts stay the same (a shortest augmenting path). Stops when no chain helps
    either (the allocation then stays broken, and its graded violation ranks it)."""
    choice = list(choice)
    options = rules.options
    index = [{frozenset(o): j for j, o in enumerate(opts)} for opts in options]
    order = {r: n for n, r in enumerate(rules.robots)}
    held = [frozenset(options[k][j]) for k, j in enumerate(choice)]
    count = dict.fromkeys(rules.robots, 0)
    in_group: dict[tuple[int, str], int] = {}  # (mission task, robot) -> its instances there
    for k, rs in enumerate(held):
        for r in rs:
            count[r] += 1
            in_group[groups[k], r] = in_group.get((groups[k], r), 0) + 1

    def room(r: str) -> float:
        return rules.limits.get(r, math.inf) - count[r]

    def siblings(k: int, r: str) -> int:
        """Other instances of k's mission task that r does."""
        return in_group.get((groups[k], r), 0) - (r in held[k])

    def move(k: int, out: str, into: str) -> int | None:
        if out in rules.required[k] or into in held[k]:
            return None
        return index[k].get(held[k] - {out} | {into})

    for _ in range(sum(rules.needed) + len(rules.robots)):  # each move lowers the excess
        over = {r for r in rules.robots if room(r) < 0}
        idle = {r for r in rules.robots if count[r] == 0} if rules.all_deployed else set()
        if not over and not idle:
            break
        best: tuple[tuple[Any, ...], int, str, str, int] | None = None
        for k, rs in enumerate(held):
            for out in rs:
                # Off a robot over its limit, or off a robot that keeps another instance onto
                # an undeployed one.
                if out not in over and not (idle and count[out] > 1):
                    continue
                for into in rules.robots:
                    if room(into) < 1 or (out not in over and into not in idle):
                        continue
                    j = move(k, out, into)
                    if j is None:
                        continue
                    score = (
                        out not in over,
                        into not in idle,
                        -siblings(k, into),
                        siblings(k, out),
                        -room(into),
                        k,
                        order[out],
                        order[into],
                    )
                    if best is None or score < best[0]:
                        best = (score, k, out, into, j)
        if best is not None:
            steps = [best[1:4]]
        else:
            sources = over or {r for r in rules.robots if count[r] > 1}
            sinks = {r for r in rules.robots if room(r) >= 1} if over else idle
            found = _chain(rules, held, sources, sinks - sources, move)
            if found is None:
                break
            steps = found
        for k, out, into in steps:
            j = move(k, out, into)
            if j is None:  # a chain that reuses an instance: this step no longer holds
                return choice
            held[k] = held[k] - {out} | {into}
            count[out] -= 1
            count[into] += 1
            in_group[groups[k], out] -= 1
            in_group[groups[k], into] = in_group.get((groups[k], into), 0) + 1
            choice[k] = j
    return choice


def _chain(
    rules: Rules,
    held: list[frozenset[str]],
    sources: set[str],
    sinks: set[str],
    move: Callable[[int, str, str], int | None],
) -> list[tuple[int, str, str]] | None:
    """The fewest moves (instance, from, to) that take one instance off a source robot and
    give one to a sink robot, every robot between giving one and taking one (breadth first
    over robots)."""
    came: dict[str, tuple[str, int] | None] = dict.fromkeys(sorted(sources), None)
    queue = deque(came)
    while queue:
        a = queue.popleft()
        for k, robots in enumerate(held):
            if a not in robots:
                continue
            for b in rules.robots:
                if b in came or move(k, a, b) is None:
                    continue
                came[b] = (a, k)
                if b in sinks:
                    path = []
                    while (step := came[b]) is not None:
                        path.append((step[1], step[0], b))
                        b = step[0]
                    return path[::-1]
                queue.append(b)
    return None


class SamePlanElimination(DuplicateElimination):
    """Two gene vectors are duplicates when they decode to the same plan. The same choice as
    pymoo's element-wise elimination (of equal ones in a population the last stays; one
    equal to any of `other` goes), by the plans' hashes rather than by comparing every pair:
    at 128 instances and 80 candidates the pairs took an eighth of the search."""

    def __init__(self, encoding: DirectEncoding) -> None:
        super().__init__()
        self.encoding = encoding

    def _do(self, pop: Any, other: Any, is_duplicate: np.ndarray) -> np.ndarray:
        plans = [self.encoding.decode(ind.X) for ind in pop]
        if other is None:
            last = {plan: k for k, plan in enumerate(plans)}
            for k, plan in enumerate(plans):
                is_duplicate[k] = last[plan] > k
        else:
            known = {self.encoding.decode(ind.X) for ind in other}
            for k, plan in enumerate(plans):
                is_duplicate[k] = plan in known
        return is_duplicate


def greedy_seeds(
    problem: Problem, mission: Mission, distances: Distances, encoding: DirectEncoding
) -> list[np.ndarray]:
    """Constructions a person would try first, each in mission order: the nearest capable
    robots (each instance to the robots whose routes it extends least, so a robot keeps to
    its neighbourhood), the most reliable robots (nearest among equals), and each mission task
    whole to the robot that would finish it first."""
    seeds = []
    for rank in ("nearest", "reliable"):
        here = {r.name: r.start for r in problem.robots}
        choice = []
        for i, opts in zip(encoding.ids, encoding.options, strict=True):
            inst = mission.instance[i]

            def score(
                option: tuple[str, ...], inst: Any = inst, here: Any = here, rank: str = rank
            ) -> tuple[float, float]:
                near = sum(distances(here[r], inst.location) for r in option)
                fail = -math.prod(problem.robot[r].skills[inst.type].success for r in option)
                return (near, fail) if rank == "nearest" else (fail, near)

            best = min(opts, key=score)
            for r in best:
                here[r] = inst.location
            choice.append(best)
        allocation = Allocation(tuple(zip(encoding.ids, choice, strict=True)))
        seeds.append(encoding.encode(allocation))
        seeds.append(
            encoding.encode(allocation, route_priorities(problem, mission, distances, allocation))
        )
    balanced = _whole_tasks_balanced(problem, mission, distances, encoding)
    if balanced is not None:
        seeds.append(encoding.encode(balanced))
        seeds.append(
            encoding.encode(balanced, route_priorities(problem, mission, distances, balanced))
        )
    return seeds


def _whole_tasks_balanced(
    problem: Problem, mission: Mission, distances: Distances, encoding: DirectEncoding
) -> Allocation | None:
    """Each mission task whole to one robot, the one that would finish it first (list
    scheduling by mission task): what a person does with long chains of work that must not
    be split between robots. Joint instances go to their nearest robots. None when no robot
    may take some mission task whole."""
    busy = {r.name: 0.0 for r in problem.robots}  # a rough clock: travel and task times
    here = {r.name: r.start for r in problem.robots}
    options = dict(zip(encoding.ids, encoding.options, strict=True))
    choice: dict[str, tuple[str, ...]] = {}
    by_task: dict[str, list[str]] = {}
    for inst in mission.instances:
        by_task.setdefault(inst.mission_task, []).append(inst.id)
    for ids in by_task.values():
        solo = [i for i in ids if not mission.instance[i].joint]
        for i in ids:
            if mission.instance[i].joint:
                choice[i] = min(
                    options[i],
                    key=lambda o, i=i: sum(
                        distances(here[r], mission.instance[i].location) for r in o
                    ),
                )
        if not solo:
            continue
        able = [r for r in busy if all((r,) in options[i] for i in solo)]
        if not able:
            return None

        def finish(r: str, solo: list[str] = solo) -> float:
            robot, at, t = problem.robot[r], here[r], busy[r]
            for i in solo:
                inst = mission.instance[i]
                t += distances(at, inst.location) / robot.velocity + robot.skills[inst.type].time
                at = inst.location
            return t

        best = min(able, key=finish)
        busy[best] = finish(best)
        here[best] = mission.instance[solo[-1]].location
        for i in solo:
            choice[i] = (best,)
    return Allocation(tuple((i, choice[i]) for i in encoding.ids))


def route_priorities(
    problem: Problem, mission: Mission, distances: Distances, allocation: Allocation
) -> dict[str, float]:
    """Priorities that make each robot visit its mission tasks nearest first (from where it
    stands), keeping each mission task's instances together in mission order."""
    rank: dict[str, float] = {}
    n = len(mission.instances)
    for robot, mine in allocation.tasks.items():
        groups: dict[str, list[str]] = {}
        for i in mine:
            groups.setdefault(mission.instance[i].mission_task, []).append(i)
        here = problem.robot[robot].start
        step = 0
        while groups:
            task = min(
                groups, key=lambda t: distances(here, mission.instance[groups[t][0]].location)
            )
            for i in groups.pop(task):
                rank[i] = min(rank.get(i, n), step)
                step += 1
                here = mission.instance[i].location
    order = sorted(rank, key=lambda i: (rank[i], mission.instances.index(mission.instance[i])))
    return {i: (k + 0.5) / n for k, i in enumerate(order)}
