"""Mission expansion: the mission tree and its atomic task instances (spec §2).

An instance is named by its mission task and the path of subtask indices below it (`m3/1/0`).
The constraint structure that later stages read is plain data here: which instances are joint,
the predecessors that ordered compound tasks impose, and the consecutive groups.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from functools import cached_property
from itertools import pairwise

from kanoa.model.problem import AtomicTask, CompoundTask, MissionTask, Problem


@dataclass(frozen=True)
class Instance:
    """One atomic task to be done by `robots_needed` robots at `location`."""

    id: str
    mission_task: str
    type: str
    location: str
    robots_needed: int
    window: tuple[int, int] | None = None  # its mission task's `window [E, L]` (spec §7)

    @property
    def joint(self) -> bool:
        return self.robots_needed > 1


@dataclass(frozen=True)
class Node:
    """A node of the mission tree: a mission task, a compound subtask or an instance (leaf)."""

    id: str
    task: str
    location: str | None
    children: tuple[Node, ...] = ()
    ordered: bool = False
    consecutive: bool = False
    instance: Instance | None = None

    def instances(self) -> Iterator[Instance]:
        if self.instance is not None:
            yield self.instance
        for child in self.children:
            yield from child.instances()

    def walk(self) -> Iterator[Node]:
        yield self
        for child in self.children:
            yield from child.walk()


@dataclass(frozen=True)
class Mission:
    """The expanded mission: tree, instances in mission order, and their constraint structure."""

    roots: tuple[Node, ...]

    @cached_property
    def instances(self) -> tuple[Instance, ...]:
        return tuple(i for root in self.roots for i in root.instances())

    @cached_property
    def instance(self) -> dict[str, Instance]:
        return {i.id: i for i in self.instances}

    @cached_property
    def joint(self) -> tuple[str, ...]:
        return tuple(i.id for i in self.instances if i.joint)

    @cached_property
    def ordered_groups(self) -> tuple[tuple[tuple[str, ...], ...], ...]:
        """Per ordered compound node, the instance ids under each subtask, in order."""
        return tuple(
            tuple(tuple(i.id for i in child.instances()) for child in node.children)
            for root in self.roots
            for node in root.walk()
            if node.ordered
        )

    @cached_property
    def predecessors(self) -> Mapping[str, frozenset[str]]:
        """Direct predecessors: the instances under the previous subtask of every ordered
        ancestor. Every instance is a key; most have none."""
        before: dict[str, set[str]] = {i.id: set() for i in self.instances}
        for groups in self.ordered_groups:
            for prev, nxt in pairwise(groups):
                for i in nxt:
                    before[i].update(prev)
        return {k: frozenset(v) for k, v in before.items()}

    @cached_property
    def consecutive_groups(self) -> tuple[tuple[str, ...], ...]:
        """Per consecutive compound node (one mission occurrence), its instance ids."""
        return tuple(
            tuple(i.id for i in node.instances())
            for root in self.roots
            for node in root.walk()
            if node.consecutive
        )

    @cached_property
    def groups_of(self) -> Mapping[str, tuple[int, ...]]:
        """Per instance, the indices of the consecutive groups that hold it."""
        out: dict[str, list[int]] = {i.id: [] for i in self.instances}
        for k, group in enumerate(self.consecutive_groups):
            for x in group:
                out[x].append(k)
        return {x: tuple(v) for x, v in out.items()}

    @cached_property
    def ancestors(self) -> Mapping[str, frozenset[str]]:
        """Every instance an ordered task puts before each (predecessors, theirs, and so on)."""
        out: dict[str, frozenset[str]] = {}

        def up(x: str) -> frozenset[str]:
            if x not in out:
                acc: set[str] = set()
                for p in self.predecessors[x]:
                    acc.add(p)
                    acc |= up(p)
                out[x] = frozenset(acc)
            return out[x]

        for inst in self.instances:
            up(inst.id)
        return out

    @cached_property
    def sites(self) -> tuple[str, ...]:
        """The distinct instance locations, in mission order."""
        return tuple(dict.fromkeys(i.location for i in self.instances))


def expand_mission(problem: Problem) -> Mission:
    """Expand the mission of a validated problem into its tree of task instances. Of a mission
    under way (`problem.done`), only what is left: the done instances are pruned, and one with
    a `release` may not start before it (a window's opening)."""
    roots = tuple(_expand_mission_task(problem, m) for m in problem.mission)
    if problem.done or problem.release:
        release = dict(problem.release)
        roots = tuple(r for r in (_left(n, problem.done, release) for n in roots) if r is not None)
    return Mission(roots)


def _left(node: Node, done: frozenset[str], release: dict[str, int]) -> Node | None:
    """The node without its done instances (None when nothing of it is left)."""
    if node.instance is not None:
        if node.id in done:
            return None
        if node.id in release:
            opens, closes = node.instance.window or (0, 2**31 - 1)
            window = (max(opens, release[node.id]), closes)
            return replace(node, instance=replace(node.instance, window=window))
        return node
    children = tuple(c for c in (_left(c, done, release) for c in node.children) if c)
    return replace(node, children=children) if children else None


def _expand_mission_task(problem: Problem, m: MissionTask) -> Node:
    task = problem.task[m.task]
    if isinstance(task, AtomicTask):
        return _expand(problem, m, m.name, task.name, m.location, None)
    overrides: tuple[str | None, ...] = m.locations or (None,) * len(task.subtasks)
    # `as specified` and the plain form keep the task's own locations; `at` imposes one.
    base = m.location if m.form in ("compound_at", "compound_at_but") else None
    children = tuple(
        _expand(problem, m, f"{m.name}/{i}", sub, override or base, task.location)
        for i, (sub, override) in enumerate(zip(task.subtasks, overrides, strict=True))
    )
    return Node(
        m.name,
        task.name,
        base or task.location,
        children,
        ordered=task.ordered,
        consecutive=task.consecutive,
    )


def _expand(
    problem: Problem,
    mission_task: MissionTask,
    node_id: str,
    name: str,
    imposed: str | None,
    inherited: str | None,
) -> Node:
    """Expand task `name`. `imposed` is a location the mission line gives, which wins over the
    task's own; `inherited` is the nearest enclosing task's own location, which does not."""
    task = problem.task[name]
    location = imposed or task.location or inherited
    if isinstance(task, AtomicTask):
        if location is None:
            raise problem.error(f"instance {node_id} ({name}) has no location")
        instance = Instance(
            node_id, mission_task.name, name, location, task.robots_needed, mission_task.window
        )
        return Node(node_id, name, location, instance=instance)
    assert isinstance(task, CompoundTask)
    children = tuple(
        _expand(problem, mission_task, f"{node_id}/{i}", sub, imposed, location)
        for i, sub in enumerate(task.subtasks)
    )
    return Node(
        node_id,
        name,
        location,
        children,
        ordered=task.ordered,
        consecutive=task.consecutive,
    )
