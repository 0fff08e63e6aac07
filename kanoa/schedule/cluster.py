"""Pre-scheduling: robot clusters that share constraints (stage 3 of the paper).

The mission tree is cut breadth first at every joint, ordered or consecutive node and at
unconstrained leaves; each cut subtree contributes the set of robots allocated below it, and
overlapping sets merge by transitive closure. Robots of different clusters share no joint task
and no ordering, so each cluster is scheduled on its own.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from kanoa.model import Mission, Node
from kanoa.schedule.allocate import Allocation


@dataclass(frozen=True)
class Cluster:
    robots: tuple[str, ...]  # in problem order
    instances: tuple[str, ...]  # in mission order


def constrained_subtrees(mission: Mission) -> tuple[Node, ...]:
    """The nodes where the breadth-first cut stops."""
    cut: list[Node] = []
    queue = deque(mission.roots)
    while queue:
        node = queue.popleft()
        if node.instance is not None or node.ordered or node.consecutive:
            cut.append(node)
        else:
            queue.extend(node.children)
    return tuple(cut)


def cluster_robots(
    mission: Mission, allocation: Allocation, robot_order: tuple[str, ...] | None = None
) -> tuple[Cluster, ...]:
    """The clusters of an allocation, ordered by their first instance in mission order."""
    parent: dict[str, str] = {}

    def find(r: str) -> str:
        while parent[r] != r:
            parent[r] = parent[parent[r]]
            r = parent[r]
        return r

    for node in constrained_subtrees(mission):
        robots = [r for inst in node.instances() for r in allocation.of[inst.id]]
        for r in robots:
            parent.setdefault(r, r)
        for r in robots[1:]:
            a, b = find(robots[0]), find(r)
            if a != b:
                parent[b] = a
    rank = {r: i for i, r in enumerate(robot_order or sorted(parent))}
    groups: dict[str, list[str]] = {}
    for inst in mission.instances:
        for r in allocation.of[inst.id]:
            members = groups.setdefault(find(r), [])
            if r not in members:
                members.append(r)
    clusters = []
    for members in groups.values():
        robots = tuple(sorted(members, key=lambda r: rank.get(r, len(rank))))
        inside = set(robots)
        instances = tuple(
            i.id for i in mission.instances if inside.intersection(allocation.of[i.id])
        )
        clusters.append(Cluster(robots, instances))
    return tuple(clusters)
