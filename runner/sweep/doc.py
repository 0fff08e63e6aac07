"""Positions of a sweep file's keys and items, and typed reading of its values with
one-line errors that name them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from kanoa.model import Pos, ProblemError
from runner.sweep.model import SAFE_NAME, YamlPath

# ---- positions and typed reading


def _node_pos(node: yaml.Node) -> Pos:
    token = str(node.value)[:40] if isinstance(node, yaml.ScalarNode) else ""
    return Pos(node.start_mark.line + 1, node.start_mark.column + 1, token)


def yaml_positions(root: yaml.Node, file: str) -> dict[YamlPath, tuple[Pos | None, Pos]]:
    """(key position, value position) of every mapping value and list item, by path."""
    positions: dict[YamlPath, tuple[Pos | None, Pos]] = {(): (None, _node_pos(root))}
    constructor = yaml.constructor.SafeConstructor()

    # read_yaml refused recursive aliases, deep nesting and aliases expanding far: the walk is
    # as small as the file
    def walk(node: yaml.Node, path: YamlPath) -> None:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:  # the mapping's own keys; merged ones may repeat
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = constructor.construct_object(key_node, deep=True)
                if isinstance(key, str | int | float | bool):
                    if key in seen:
                        where = f" in {path_label(path)}" if path else ""
                        raise ProblemError(
                            f"duplicate key {key!r}{where}", file, _node_pos(key_node)
                        )
                    seen.add(key)
            # Resolve `<<` merges as safe_load does: merged pairs first, so own keys win.
            constructor.flatten_mapping(node)
            for key_node, value_node in node.value:
                key = constructor.construct_object(key_node, deep=True)
                here = (*path, key)
                positions[here] = (_node_pos(key_node), _node_pos(value_node))
                walk(value_node, here)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                positions[(*path, i)] = (None, _node_pos(item))
                walk(item, (*path, i))

    walk(root, ())
    return positions


def path_label(path: YamlPath) -> str:
    """A path as the sweep file reads: variants[2].search (the empty path: top level)."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "top level"


def value_name(path: YamlPath) -> str:
    """How a message names the value at `path`: 'population' in variants[2].search."""
    if path and isinstance(path[-1], str):
        return f"{path[-1]!r}" + (f" in {path_label(path[:-1])}" if len(path) > 1 else "")
    return path_label(path)


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, int):
        return f"an integer ({value})"
    if isinstance(value, float):
        return f"a number ({value:g})"
    if isinstance(value, str):
        return f"a string ({value!r})"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


class SweepDoc:
    """The sweep file's positions and typed accessors that fail with file:line:column."""

    def __init__(self, file: str, positions: Mapping[YamlPath, tuple[Pos | None, Pos]]) -> None:
        self.file = file
        self.positions = positions
        self.memory_floor_mb: int | None = None  # see load_sweep

    def pos(self, path: YamlPath, key: bool = False) -> Pos | None:
        while path not in self.positions and path:
            path, key = path[:-1], False  # a merged or defaulted value: point at its parent
        found = self.positions.get(path)
        if found is None:
            return None
        return found[0] if key and found[0] is not None else found[1]

    def error(self, message: str, path: YamlPath, key: bool = False) -> ProblemError:
        return ProblemError(message, self.file, self.pos(path, key))

    def wrong(self, path: YamlPath, value: Any, expected: str) -> ProblemError:
        return self.error(
            f"wrong type for {value_name(path)}: expected {expected}, got {_kind(value)}", path
        )

    def mapping(
        self,
        value: Any,
        path: YamlPath,
        allowed: Sequence[str],
        required: Sequence[str] = (),
    ) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.wrong(path, value, "a mapping")
        for key in value:
            if key not in allowed:
                where = f" in {path_label(path)}" if path else ""
                raise self.error(
                    f"unknown key {key!r}{where} (expected one of: {', '.join(allowed)})",
                    (*path, key),
                    key=True,
                )
        for key in required:
            if key not in value:
                where = f" in {path_label(path)}" if path else ""
                raise self.error(f"missing key {key!r}{where}", path)
        return value

    def integer(
        self,
        value: Any,
        path: YamlPath,
        minimum: int | None = None,
        why: str = "",
        maximum: int | None = None,
    ) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.wrong(path, value, "an integer")
        if maximum is not None and not (minimum or 0) <= value <= maximum:
            raise self.error(
                f"{value_name(path)} must be in {minimum or 0}..{maximum}{why}, not {value}", path
            )
        if minimum is not None and value < minimum:
            raise self.error(
                f"{value_name(path)} must be at least {minimum}, not {value}{why}", path
            )
        return value

    def number(
        self, value: Any, path: YamlPath, *, positive: bool = False, at_most: float | None = None
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.wrong(path, value, "a number")
        if not math.isfinite(value) or (positive and value <= 0):
            raise self.error(f"{value_name(path)} must be a positive number, not {value:g}", path)
        if at_most is not None and not 0 <= value <= at_most:
            raise self.error(f"{value_name(path)} must be in [0, {at_most:g}], not {value:g}", path)
        return float(value)

    def string(self, value: Any, path: YamlPath, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.wrong(path, value, "a string")
        if choices is not None and value not in choices:
            raise self.error(
                f"unknown value {value!r} for {value_name(path)} "
                f"(expected one of: {', '.join(choices)})",
                path,
            )
        return value

    def boolean(self, value: Any, path: YamlPath) -> bool:
        if not isinstance(value, bool):
            raise self.wrong(path, value, "true or false")
        return value

    def safe_name(self, value: Any, path: YamlPath) -> str:
        name = self.string(value, path)
        if not SAFE_NAME.match(name):
            raise self.error(
                f"{name!r} is not a filesystem-safe name for {value_name(path)} "
                "(letters, digits, '.', '_' and '-', starting with a letter or digit)",
                path,
            )
        return name

    def items(self, value: Any, path: YamlPath, what: str) -> list[Any]:
        """A non-empty list without repeated items."""
        if not isinstance(value, list):
            raise self.wrong(path, value, f"a list of {what}")
        if not value:
            raise self.error(f"{value_name(path)} is an empty list", path)
        for i, item in enumerate(value):
            if isinstance(item, str | int | float) and item in value[:i]:
                raise self.error(f"{item!r} is listed twice in {path_label(path)}", (*path, i))
        return value

    def names(self, value: Any, path: YamlPath, what: str) -> tuple[str, ...]:
        items = self.items(value, path, what)
        return tuple(self.string(x, (*path, i)) for i, x in enumerate(items))

    def integers(
        self,
        value: Any,
        path: YamlPath,
        minimum: int,
        why: str = "",
        maximum: int | None = None,
    ) -> tuple[int, ...]:
        items = self.items(value, path, "integers")
        return tuple(
            self.integer(x, (*path, i), minimum, why, maximum) for i, x in enumerate(items)
        )
