"""Reading a YAML input file (sweeps, orders) with positions, errors as one-line ProblemErrors.

Aliases are refused once they expand too far: a "billion laughs" file of a few hundred bytes
(nested anchors, each aliased nine times) stands for 9**9 values, and everything that walks its
node tree or its data (positions of every key, error messages quoting a value) would take GBs.
The node tree is checked as it is composed, before anything is constructed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from kanoa.model import Pos, ProblemError
from runner.files import read_input

# Values that aliases may stand for in one file, beyond the file's own nodes (an alias of a
# 20-value mapping stands for 20). A sweep's `<<: *defaults` merges use a few hundred at most;
# 10,000 still reads and walks in milliseconds, while a bomb is refused at its first levels.
MAX_ALIAS_VALUES = 10_000
# Nested collections: sweep and orders files are under 10 deep. PyYAML composes (and the sweep
# reader walks) recursively, so far deeper input would end in a RecursionError.
MAX_DEPTH = 100


def _pos(mark: yaml.Mark, token: str = "") -> Pos:
    return Pos(mark.line + 1, mark.column + 1, token)


class _CheckedLoader(yaml.SafeLoader):
    """A SafeLoader whose composer counts what each node expands to (aliases followed) and
    refuses recursive aliases, too many alias values and too deep nesting as it goes."""

    def __init__(self, text: str, file: str) -> None:
        super().__init__(text)
        self.file = file
        # node -> values it stands for with aliases expanded, capped just above the bound (only
        # "more than the bound" matters); memoised, so the check is linear in the file
        self.expanded: dict[yaml.Node, int] = {}
        self.alias_values = 0
        self.first_alias: Pos | None = None
        self.depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            here = _pos(event.start_mark, f"*{event.anchor}")
            if self.first_alias is None:
                self.first_alias = here
            target = self.anchors.get(event.anchor)
            if target is not None:  # undefined: PyYAML's own error follows
                size = self.expanded.get(target)
                if size is None:  # composed, not finished: the alias is inside its own value
                    raise ProblemError(
                        f"YAML alias *{event.anchor} is inside the value it names "
                        "(a recursive alias); write the values out",
                        self.file,
                        here,
                    )
                self.alias_values += size
                if self.alias_values > MAX_ALIAS_VALUES:
                    raise ProblemError(
                        f"YAML aliases expand to more than {MAX_ALIAS_VALUES} values "
                        "(a YAML bomb?); write the values out",
                        self.file,
                        self.first_alias,
                    )
            return super().compose_node(parent, index)
        if self.depth >= MAX_DEPTH:
            raise ProblemError(
                f"YAML is nested deeper than {MAX_DEPTH} levels",
                self.file,
                _pos(self.peek_event().start_mark),
            )
        self.depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self.depth -= 1
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [child for pair in node.value for child in pair]
        else:
            children = []
        size = 1 + sum(self.expanded[child] for child in children)
        self.expanded[node] = min(size, MAX_ALIAS_VALUES + 1)
        return node


def read_yaml(path: str | Path, what: str) -> tuple[Any, yaml.Node | None]:
    """The data (yaml.safe_load) and its node tree (for line and column of every key) of a
    file; `what` names the file's kind in errors ("sweep file")."""
    file = str(path)
    text = read_input(path, what)
    loader = _CheckedLoader(text, file)
    try:
        root = loader.get_single_node()
        # Constructed from the text again, not from `root`: construction resolves `<<` merges
        # in place, and the sweep reader needs the mappings' own keys (duplicate-key errors).
        return yaml.safe_load(text), root
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        pos = _pos(mark) if mark else None
        raise ProblemError(f"YAML syntax error: {e.problem or e.context}", file, pos) from None
    except yaml.YAMLError as e:
        raise ProblemError(f"YAML error: {e}", file) from None
    except RecursionError:  # only when called already deep in the stack: MAX_DEPTH is far less
        raise ProblemError("YAML is nested too deeply to read", file) from None
    finally:
        loader.dispose()
