"""Events (spec §10) as written: an events file of `kanoa replan`, or a sweep's `events:`.

Each event is a mapping {at, robot, event, instance, by}; the checks against a plan (times,
instances) are kanoa/pipeline/replanning.py's, once the plan is known."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import yaml

from kanoa.model import Pos, ProblemError
from kanoa.pipeline import EVENTS, Event
from runner.files.yaml_file import read_yaml

EVENT_KEYS = ("at", "robot", "instance", "event", "by")

# (message, key or None for the whole event) -> the error to raise, placed where it belongs
Fail = Callable[[str, str | None], Exception]


def event_of(fields: Mapping[str, Any], fail: Fail) -> Event:
    """One event from its keys and values (parsed YAML)."""
    for name in fields:
        if name not in EVENT_KEYS:
            raise fail(f"unknown key {name!r} (keys: {', '.join(EVENT_KEYS)})", name)
    for name in ("at", "robot", "event"):
        if name not in fields:
            raise fail(f"the event has no {name!r}", None)
    kind = fields["event"]
    if kind not in EVENTS:
        raise fail(f"unknown event {kind!r} (events: {', '.join(EVENTS)})", "event")
    at = fields["at"]
    if not isinstance(at, int) or isinstance(at, bool) or at < 0:
        raise fail(f"'at' must be a time, a whole number >= 0, not {at!r}", "at")
    by = fields.get("by", 0)
    if kind == "delayed":
        if "by" not in fields:
            raise fail("a delayed event needs 'by'", None)
        if not isinstance(by, int) or isinstance(by, bool) or by < 0:
            raise fail(f"'by' must be a whole number >= 0, not {by!r}", "by")
    elif "by" in fields:
        raise fail(f"'by' belongs to delayed events, not {kind}", "by")
    if kind != "broken" and "instance" not in fields:
        raise fail(f"a {kind} event needs 'instance'", None)
    if kind == "broken" and "instance" in fields:
        raise fail("a broken event names no instance", "instance")
    instance = fields.get("instance")
    return Event(
        at, str(fields["robot"]), kind, None if instance is None else str(instance), int(by or 0)
    )


def read_events(path: str) -> tuple[list[Event], list[Any]]:
    """The events file: a list of events, and each event's node (for errors found against the
    plan); one-line errors at the key."""
    _, root = read_yaml(path, "events file")

    def error(message: str, node: Any = None) -> ProblemError:
        pos = None
        if node is not None:
            pos = Pos(node.start_mark.line + 1, node.start_mark.column + 1, str(node.value)[:40])
        return ProblemError(message, path, pos)

    if not isinstance(root, yaml.SequenceNode) or not root.value:
        raise error("expected a list of events ({at, robot, event, ...})", root)
    events = []
    for item in root.value:
        if not isinstance(item, yaml.MappingNode):
            raise error("an event is a mapping {at, robot, event, ...}", item)
        fields: dict[str, Any] = {}
        keys: dict[str, Any] = {}
        values: dict[str, Any] = {}
        for key, value in item.value:
            name = str(key.value)
            if name in fields:
                raise error(f"duplicate key {name!r}", key)
            fields[name] = yaml.safe_load(yaml.serialize(value)) if value is not None else None
            keys[name], values[name] = key, value

        def fail(
            message: str, name: str | None, item: Any = item, keys: Any = keys, values: Any = values
        ) -> Exception:
            if name is None:
                return error(message, item)
            # an unknown key is shown at the key, a bad value at the value
            return error(message, keys[name] if name not in EVENT_KEYS else values[name])

        events.append(event_of(fields, fail))
    return events, list(root.value)


def event_node(nodes: list[Any], index: int | None, key: str | None) -> Pos | None:
    """Where event `index` (its `key`, when given) stands in the file."""
    if index is None:
        return None
    item = nodes[index]
    for k, value in item.value:
        if str(k.value) == key:
            item = value
    return Pos(item.start_mark.line + 1, item.start_mark.column + 1, "")
