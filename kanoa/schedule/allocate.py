"""Allocations: which robots do each task instance (stage 2 of the paper).

An allocation gives every instance exactly `robots needed` distinct robots that can do its type,
that may work at its location (work areas) and that include every robot an `allocate task ...
to robot ...` line forces on it. Those rules are per instance; two rules are global: per-robot
task limits and `all robot deployed`. Counting and sampling handle the global rules exactly
with a dynamic programme over the instances whose state is only what the global rules need
(per-robot counts for limited robots, a used flag for robots that must be deployed), and that
forgets a robot once no later instance can take it.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import cached_property
from itertools import combinations

from kanoa.model import Mission, Problem, ProblemError, expand_mission


@dataclass(frozen=True)
class Allocation:
    """Instance id -> its robots, in mission order (robots in problem order)."""

    robots: tuple[tuple[str, tuple[str, ...]], ...]

    @cached_property
    def of(self) -> dict[str, tuple[str, ...]]:
        return dict(self.robots)

    @cached_property
    def tasks(self) -> dict[str, tuple[str, ...]]:
        """Robot -> its instances in mission order (deployed robots only)."""
        out: dict[str, list[str]] = {}
        for inst, robots in self.robots:
            for r in robots:
                out.setdefault(r, []).append(inst)
        return {r: tuple(v) for r, v in out.items()}

    @property
    def deployed(self) -> tuple[str, ...]:
        return tuple(self.tasks)

    def __str__(self) -> str:
        return "; ".join(f"{r}: {' '.join(t)}" for r, t in sorted(self.tasks.items()))


@dataclass(frozen=True)
class Verdict:
    """Whether something obeys the rules; if not, the rule it breaks first and why."""

    ok: bool
    rule: str | None = None
    reason: str | None = None

    def __bool__(self) -> bool:
        return self.ok

    @staticmethod
    def broken(rule: str, reason: str) -> Verdict:
        return Verdict(False, rule, reason)


OK = Verdict(True)


@dataclass(frozen=True)
class Rules:
    """The allocation rules of a problem, compiled per instance."""

    robots: tuple[str, ...]
    instances: tuple[str, ...]
    needed: tuple[int, ...]
    eligible: tuple[tuple[str, ...], ...]  # per instance, robots allowed (problem order)
    required: tuple[frozenset[str], ...]  # per instance, robots forced by `allocate` lines
    limits: Mapping[str, int]  # robot -> max number of instances
    all_deployed: bool
    why_not: Mapping[tuple[str, str], str]  # (instance, robot) -> why the robot is not eligible

    @cached_property
    def options(self) -> tuple[tuple[tuple[str, ...], ...], ...]:
        """Per instance, every robot set it may get."""
        out = []
        for need, elig, req in zip(self.needed, self.eligible, self.required, strict=True):
            free = [r for r in elig if r not in req]
            k = need - len(req)
            if k < 0 or not req <= set(elig):
                out.append(())
                continue
            out.append(
                tuple(
                    tuple(r for r in elig if r in req or r in combo)
                    for combo in combinations(free, k)
                )
            )
        return tuple(out)

    @cached_property
    def global_rules(self) -> bool:
        return self.all_deployed or bool(self.limits)

    @cached_property
    def last_use(self) -> dict[str, int]:
        """Robot -> index of the last instance it may take (-1 if none)."""
        last = {r: -1 for r in self.robots}
        for i, elig in enumerate(self.eligible):
            for r in elig:
                last[r] = i
        return last

    @cached_property
    def tracked(self) -> tuple[str, ...]:
        """Robots whose counts the global rules need."""
        return tuple(r for r in self.robots if r in self.limits or self.all_deployed)


def allocation_rules(problem: Problem, mission: Mission | None = None) -> Rules:
    mission = mission or expand_mission(problem)
    c = problem.constraints
    by_mission_task: dict[str, list[str]] = {}
    for a in c.assignments:
        by_mission_task.setdefault(a.task, []).append(a.robot)
    eligible, required = [], []
    why_not: dict[tuple[str, str], str] = {}
    excluded = set(problem.excluded)
    for inst in mission.instances:
        loc = problem.location[inst.location]
        allowed = []
        for robot in problem.robots:
            if not robot.can_do(inst.type):
                why_not[inst.id, robot.name] = f"{robot.name} cannot do {inst.type}"
                continue
            if (inst.id, robot.name) in excluded:
                why_not[inst.id, robot.name] = (
                    f"{robot.name} did part of the consecutive task of {inst.id} and stopped"
                )
                continue
            area = next(
                (a for a in c.areas if a.applies_to(robot.name) and not a.contains(loc.x, loc.y)),
                None,
            )
            if area is not None:
                who = f"robot {robot.name}" if area.robot else "all robots"
                line = next(iter(area.pos.values()), None)
                at = f", line {line.line}" if line else ""
                why_not[inst.id, robot.name] = (
                    f"{inst.location} is outside the work area of {who} ({area.axis} bound{at})"
                )
                continue
            allowed.append(robot.name)
        forced = {
            r
            for r in by_mission_task.get(inst.mission_task, []) + by_mission_task.get(inst.type, [])
            if problem.robot[r].can_do(inst.type)
        }
        eligible.append(tuple(allowed))
        required.append(frozenset(forced))
    limits: dict[str, int] = {}
    for r in problem.robots:
        lim = c.task_limit(r.name)
        if lim is not None:
            limits[r.name] = lim
    return Rules(
        robots=tuple(r.name for r in problem.robots),
        instances=tuple(i.id for i in mission.instances),
        needed=tuple(i.robots_needed for i in mission.instances),
        eligible=tuple(eligible),
        required=tuple(required),
        limits=limits,
        all_deployed=c.all_deployed,
        why_not=why_not,
    )


# ---- validity


def is_valid_allocation(
    problem: Problem, allocation: Allocation, rules: Rules | None = None
) -> Verdict:
    """Check every allocation rule; explain the first one broken."""
    rules = rules or allocation_rules(problem)
    given = allocation.of
    for inst in given:
        if inst not in rules.instances:
            return Verdict.broken("instances", f"{inst} is not an instance of the mission")
    for i, inst in enumerate(rules.instances):
        robots = given.get(inst)
        if robots is None:
            return Verdict.broken("instances", f"{inst} has no robot")
        if len(set(robots)) != len(robots):
            return Verdict.broken("robots needed", f"{inst} lists a robot twice: {robots}")
        if len(robots) != rules.needed[i]:
            return Verdict.broken(
                "robots needed", f"{inst} needs {rules.needed[i]} robots, has {len(robots)}"
            )
        for r in robots:
            if r not in rules.eligible[i]:
                reason = rules.why_not.get((inst, r), f"{r} is not a robot of the problem")
                rule = "work area" if "work area" in reason else "capability"
                return Verdict.broken(rule, f"{inst}: {reason}")
        missing = rules.required[i] - set(robots)
        if missing:
            return Verdict.broken(
                "allocate task", f"{inst} must include {', '.join(sorted(missing))}"
            )
    return global_rules_hold(allocation, rules)


def global_rules_hold(allocation: Allocation, rules: Rules) -> Verdict:
    """The rules over the whole allocation (task limits, all robots deployed), for
    allocations whose every instance keeps its own rules."""
    counts = {r: len(t) for r, t in allocation.tasks.items()}
    for r, lim in rules.limits.items():
        if counts.get(r, 0) > lim:
            return Verdict.broken(
                "task limit", f"{r} has {counts[r]} instances, the limit is {lim}"
            )
    if rules.all_deployed:
        idle = [r for r in rules.robots if r not in counts]
        if idle:
            return Verdict.broken("all robot deployed", f"{', '.join(idle)} has no instance")
    return OK


# ---- counting


class _Counter:
    """Completions of a partial allocation per (instance index, global state), tabulated.

    The state is a sorted tuple of (robot, count) for tracked robots still in play; a robot
    leaves the state after its last eligible instance (its count can no longer change). A count
    only matters up to the robot's limit, or up to 1 when only deployment is tracked, so it is
    capped there: the states then grow with the robots, not with the instances they take."""

    def __init__(self, rules: Rules) -> None:
        self.rules = rules
        tracked = set(rules.tracked)
        self.retire: list[list[str]] = [[] for _ in rules.instances]
        for r, last in rules.last_use.items():
            if r in tracked and last >= 0:
                self.retire[last].append(r)
        # A tracked robot no instance can take: deployment is impossible.
        self.dead = rules.all_deployed and any(rules.last_use[r] < 0 for r in rules.robots)
        self._tables: list[dict[tuple[tuple[str, int], ...], int]] | None = None

    def start(self) -> tuple[tuple[str, int], ...]:
        return tuple((r, 0) for r in self.rules.tracked if self.rules.last_use[r] >= 0)

    def step(
        self, i: int, state: tuple[tuple[str, int], ...], option: tuple[str, ...]
    ) -> tuple[tuple[str, int], ...] | None:
        """The state after instance i takes `option`, or None if a global rule breaks."""
        rules = self.rules
        counts = dict(state)
        for r in option:
            if r in counts:
                limit = rules.limits.get(r)
                if limit is None:
                    counts[r] = 1
                elif counts[r] == limit:
                    return None
                else:
                    counts[r] += 1
        for r in self.retire[i]:
            if rules.all_deployed and counts[r] == 0:
                return None
            del counts[r]
        return tuple(sorted(counts.items()))

    @property
    def tables(self) -> list[dict[tuple[tuple[str, int], ...], int]]:
        """Per instance index, completions of every reachable state (no recursion: missions
        may have thousands of instances)."""
        if self._tables is None:
            n = len(self.rules.instances)
            layers = [{self.start()}]
            for i in range(n):
                layers.append(
                    {
                        nxt
                        for state in layers[i]
                        for option in self.rules.options[i]
                        if (nxt := self.step(i, state, option)) is not None
                    }
                )
            tables = [dict.fromkeys(layers[n], 1)]
            for i in reversed(range(n)):
                after = tables[-1]
                tables.append(
                    {
                        state: sum(
                            after[nxt]
                            for option in self.rules.options[i]
                            if (nxt := self.step(i, state, option)) is not None
                        )
                        for state in layers[i]
                    }
                )
            self._tables = tables[::-1]
        return self._tables

    def completions(self, i: int, state: tuple[tuple[str, int], ...]) -> int:
        return self.tables[i].get(state, 0)

    def total(self) -> int:
        if self.dead:
            return 0
        return self.completions(0, self.start())


def count_allocations(problem: Problem, rules: Rules | None = None) -> int:
    """The exact number of allocations that meet every rule."""
    rules = rules or allocation_rules(problem)
    if not rules.global_rules:
        return math.prod(len(opts) for opts in rules.options)
    return _Counter(rules).total()


# ---- generation


def _no_allocation(problem: Problem, rules: Rules) -> ProblemError:
    """Name the rule that leaves no allocation."""
    for i, inst in enumerate(rules.instances):
        if not rules.options[i]:
            have = len(rules.eligible[i])
            # A work area is the surprising cause, a missing capability the obvious one.
            reasons = sorted(
                {v for (j, _), v in rules.why_not.items() if j == inst},
                key=lambda v: ("work area" not in v, v),
            )
            detail = f"; {'; '.join(reasons[:3])}" if reasons else ""
            forced = rules.required[i]
            if len(forced) > rules.needed[i]:
                detail = f"; 'allocate task' forces {len(forced)} robots on it"
            elif not forced <= set(rules.eligible[i]):
                r = sorted(forced - set(rules.eligible[i]))[0]
                detail = f"; 'allocate task' forces {r}, but {rules.why_not[inst, r]}"
            mission_task = next(m for m in problem.mission if m.name == inst.split("/")[0])
            return problem.error(
                f"no allocation satisfies the rules: {inst} needs {rules.needed[i]} "
                f"robot(s), {have} may do it{detail}",
                mission_task.pos.get("name"),
            )
    c = problem.constraints
    if rules.limits and count_allocations(problem, _without(rules, all_deployed=False)) == 0:
        tightest = min(c.task_limits, key=lambda t: t.limit)
        return problem.error(
            f"no allocation satisfies the task limits (at most {tightest.limit} per robot"
            f"{'' if tightest.robot is None else ' for ' + tightest.robot})",
            tightest.pos.get("limit"),
        )
    unused = [r for r in rules.robots if rules.last_use[r] < 0]
    detail = f": {', '.join(unused)} may do no instance" if unused else ""
    return problem.error(
        f"no allocation satisfies 'all robot deployed' together with the other rules{detail}",
        c.pos.get("all_deployed"),
    )


def _without(rules: Rules, *, all_deployed: bool) -> Rules:
    return Rules(
        rules.robots,
        rules.instances,
        rules.needed,
        rules.eligible,
        rules.required,
        rules.limits,
        all_deployed,
        rules.why_not,
    )


def _build(rules: Rules, choice: list[tuple[str, ...]]) -> Allocation:
    return Allocation(tuple(zip(rules.instances, choice, strict=True)))


def _enumerate(rules: Rules, counter: _Counter | None) -> Iterator[Allocation]:
    """Every valid allocation, depth first with an explicit stack (no recursion limit)."""
    if counter is not None and counter.total() == 0:
        return
    n = len(rules.instances)
    if n == 0:
        yield _build(rules, [])
        return
    choice: list[tuple[str, ...]] = []
    stack = [(counter.start() if counter else (), iter(rules.options[0]))]
    while stack:
        state, options = stack[-1]
        i = len(stack) - 1
        for option in options:
            nxt = counter.step(i, state, option) if counter else state
            if nxt is not None and (counter is None or counter.completions(i + 1, nxt)):
                break
        else:
            stack.pop()
            if choice:
                choice.pop()
            continue
        choice.append(option)
        if i + 1 == n:
            yield _build(rules, choice)
            choice.pop()
        else:
            stack.append((nxt, iter(rules.options[i + 1])))


def _sample(rules: Rules, counter: _Counter | None, rng: random.Random) -> Allocation:
    """One allocation drawn uniformly from all valid ones."""
    if counter is None:
        return _build(rules, [rng.choice(opts) for opts in rules.options])
    choice = []
    state = counter.start()
    for i, options in enumerate(rules.options):
        weighted = []
        for option in options:
            nxt = counter.step(i, state, option)
            if nxt is not None:
                w = counter.completions(i + 1, nxt)
                if w:
                    weighted.append((w, option, nxt))
        pick = rng.randrange(sum(w for w, _, _ in weighted))
        for w, option, nxt in weighted:
            if pick < w:
                choice.append(option)
                state = nxt
                break
            pick -= w
    return _build(rules, choice)


def all_allocations(problem: Problem, rules: Rules | None = None) -> Iterator[Allocation]:
    """Every valid allocation, in a fixed order (see `count_allocations` for how many)."""
    rules = rules or allocation_rules(problem)
    yield from _enumerate(rules, _Counter(rules) if rules.global_rules else None)


def allocations(
    problem: Problem, n: int, seed: int = 0, rules: Rules | None = None
) -> list[Allocation]:
    """n distinct valid allocations drawn uniformly at random (deterministic for a seed), or
    all of them when fewer than n exist. Raises ProblemError naming the rule when none does."""
    rules = rules or allocation_rules(problem)
    counter = _Counter(rules) if rules.global_rules else None
    total = counter.total() if counter else count_allocations(problem, rules)
    if total == 0:
        raise _no_allocation(problem, rules)
    rng = random.Random(seed)
    if total <= n:
        return list(_enumerate(rules, counter))
    if total <= 4 * n:
        # Sampling would redraw the same allocations over and over: pick from the full list.
        return rng.sample(list(_enumerate(rules, counter)), n)
    seen: dict[Allocation, None] = {}
    while len(seen) < n:
        seen.setdefault(_sample(rules, counter, rng))
    return list(seen)
