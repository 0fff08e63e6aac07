"""Reading a user's ORDERS.yaml: robot -> ordered list of instance ids.

The allocation follows from it (an instance belongs to every robot that lists it). Every defect
is a ProblemError naming the file, line and column of the offending key or item.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from kanoa.model import Mission, Pos, Problem, ProblemError
from kanoa.schedule import (
    Allocation,
    Orders,
    Semantics,
    allocation_rules,
    check_orders,
    is_valid_allocation,
)
from runner.files.yaml_file import read_yaml


def _pos(node: yaml.Node) -> Pos:
    return Pos(node.start_mark.line + 1, node.start_mark.column + 1, str(node.value)[:40])


def read_orders(
    path: str | Path, problem: Problem, mission: Mission, semantics: Semantics
) -> tuple[Allocation, Orders]:
    file = str(path)
    _, root = read_yaml(path, "orders file")

    def fail(message: str, node: yaml.Node | None = None) -> ProblemError:
        return ProblemError(message, file, _pos(node) if node is not None else None)

    if not isinstance(root, yaml.MappingNode) or not root.value:
        raise fail("expected a mapping of robot names to lists of instance ids", root)
    orders: dict[str, tuple[str, ...]] = {}
    where: dict[tuple[str, str], yaml.Node] = {}
    keys: dict[str, yaml.Node] = {}
    for key, value in root.value:
        if not isinstance(key, yaml.ScalarNode):
            raise fail(f"expected a robot name, got {_kind(key)}", key)
        robot = str(key.value)
        if robot not in problem.robot:
            raise fail(f"unknown robot {robot!r}", key)
        if robot in orders:
            raise fail(f"robot {robot!r} is listed twice", key)
        if not isinstance(value, yaml.SequenceNode):
            raise fail(f"the order of {robot} must be a list of instance ids", value)
        seq = []
        keys[robot] = key
        for item in value.value:
            if not isinstance(item, yaml.ScalarNode):
                raise fail(
                    f"expected an instance id in the order of {robot}, got {_kind(item)}", item
                )
            inst = str(item.value)
            if inst not in mission.instance:
                raise fail(f"unknown instance {inst!r} in the order of {robot}", item)
            if inst in seq:
                raise fail(f"{robot} lists {inst} twice", item)
            kind = mission.instance[inst].type
            if not problem.robot[robot].can_do(kind):
                raise fail(f"robot {robot} cannot do {inst} ({kind})", item)
            seq.append(inst)
            where[robot, inst] = item
        orders[robot] = tuple(seq)
    robots_of: dict[str, list[str]] = {i.id: [] for i in mission.instances}
    for robot, seq in orders.items():
        for inst in seq:
            robots_of[inst].append(robot)
    for i in mission.instances:
        listed = robots_of[i.id]
        if not listed:
            raise fail(f"instance {i.id} ({i.type}) is in no robot's order", root)
        if len(listed) != i.robots_needed:
            node = where[listed[0], i.id]
            raise fail(
                f"{i.id} needs {i.robots_needed} robot(s), {len(listed)} list it "
                f"({', '.join(listed)})",
                node,
            )
    rank = {r.name: k for k, r in enumerate(problem.robots)}
    allocation = Allocation(
        tuple(
            (i.id, tuple(sorted(robots_of[i.id], key=rank.__getitem__))) for i in mission.instances
        )
    )
    verdict = is_valid_allocation(problem, allocation, allocation_rules(problem, mission))
    if not verdict:
        raise fail(
            f"the allocation breaks the {verdict.rule} rule: {verdict.reason}",
            _culprit(str(verdict.reason), orders, keys, where, last=False) or root,
        )
    robot_orders = Orders(
        tuple((r.name, orders[r.name]) for r in problem.robots if orders.get(r.name))
    )
    verdict = check_orders(mission, allocation, robot_orders, consecutive=semantics.consecutive)
    if not verdict:
        # consecutive: the last instance named is the one between the group's members
        node = _culprit(
            str(verdict.reason), orders, keys, where, last=verdict.rule == "consecutive"
        )
        raise fail(f"the orders break the {verdict.rule} rule: {verdict.reason}", node or root)
    return allocation, robot_orders


def _kind(node: yaml.Node) -> str:
    return "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def _culprit(
    reason: str,
    orders: dict[str, tuple[str, ...]],
    keys: dict[str, yaml.Node],
    where: dict[tuple[str, str], yaml.Node],
    *,
    last: bool,
) -> yaml.Node | None:
    """The node a rule's reason points at: the first robot it names that the file lists (else
    a robot listing the first instance it names), at the first (or last) instance it names in
    that robot's order; the robot's key when it names none."""
    words = re.findall(r"[^\s,;:()]+", reason)
    listed = {i for _, i in where}
    instances = [w for w in words if w in listed]
    robot = next((w for w in words if w in orders), None)
    if robot is None:
        robot = next((r for i in instances for r, seq in orders.items() if i in seq), None)
    if robot is None:
        return None
    mine = [i for i in instances if (robot, i) in where]
    if mine:
        return where[robot, mine[-1] if last else mine[0]]
    return keys[robot]
