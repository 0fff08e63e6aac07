"""The problem language: parse a `.mydsl` file into a validated `Problem`.

The grammar lives in `problem.lark` (LALR, contextual lexer). Every syntax error and every
validation error is a `ProblemError` naming file, line, column and the offending token.
"""

from __future__ import annotations

import math
import re
import stat
from dataclasses import replace
from functools import cache
from pathlib import Path as FilePath

import lark
from lark import Lark, Token, Tree

from kanoa.language.dialects import dialect_parser, rewrite
from kanoa.language.validation import validate
from kanoa.model import (
    CONTINUE,
    Area,
    Assignment,
    AtomicTask,
    Capability,
    CompoundTask,
    Constraints,
    Location,
    MissionTask,
    Obstacle,
    Path,
    Pos,
    Problem,
    ProblemError,
    Recovery,
    Robot,
    TaskLimit,
)

# Readable names for the terminals a syntax error may expect.
_CLASS_NAMES = {"ID": "a name", "STRING": "a string", "NUMBER": "a number", "$END": "end of file"}


@cache
def _parser() -> Lark:
    grammar = (FilePath(__file__).with_name("problem.lark")).read_text()
    return Lark(grammar, parser="lalr", lexer="contextual", propagate_positions=True)


MAX_INPUT_BYTES = 64 * 2**20  # an input file larger than this is refused before it is read


def read_source(path: str | FilePath, what: str, limit: int = MAX_INPUT_BYTES) -> str:
    """The text of an input file (a byte-order mark dropped), or a one-line ProblemError naming
    the file and its kind (`what`: "problem file"). Only a regular file of at most `limit`
    bytes is read: a FIFO would block its reader, a device (/dev/zero) never end."""
    path = FilePath(path)

    def refused(reason: str) -> ProblemError:
        return ProblemError(f"cannot read {what}: {reason}", str(path))

    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            raise refused("not a regular file")
        with path.open("rb") as f:
            data = f.read(limit + 1)  # a file that grew since its stat stops here too
        if max(info.st_size, len(data)) > limit:
            raise refused(f"larger than the {limit:,} bytes an input file may have")
        return data.decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise refused(e.strerror if isinstance(e, OSError) and e.strerror else str(e)) from None


def parse_file(
    path: str | FilePath, *, notes: list[str] | None = None, check: bool = True
) -> Problem:
    """Read, parse and validate a problem file (see `parse`)."""
    path = FilePath(path)
    text = read_source(path, "problem file")
    return parse(text, str(path), name=path.stem, notes=notes, check=check)


def parse(
    text: str,
    file: str = "<problem>",
    name: str | None = None,
    *,
    notes: list[str] | None = None,
    check: bool = True,
) -> Problem:
    """Parse and (with `check`) validate problem text; `file` is only used in error messages.
    A file in an earlier dialect of the language (kanoa/language/dialects.py) is read too: `notes`,
    when given, then gains what was read differently."""
    tree, read = read_tree(text, file)
    if notes is not None:
        notes.extend(read)
    problem = _Builder(file).build(tree, name or FilePath(file).stem or "problem")
    if check:
        validate(problem)
    return problem


def read_tree(text: str, file: str = "<problem>") -> tuple[Tree, list[str]]:
    """Today's syntax tree of problem text, and notes when it came from an earlier dialect;
    a ProblemError for the first syntax error (of today's language, or of the dialects' when
    the text up to today's error uses words only the dialects have)."""
    try:
        return parse_tree(text, file), []
    except ProblemError as today:
        try:
            old = _syntax_tree(dialect_parser(), text, file)
        except ProblemError as earlier:
            raise (earlier if _in_a_dialect(text, today) else today) from None
        return rewrite(old, file)


# Words only the earlier dialects use: a file that has one before today's grammar fails on
# it was written in a dialect, and the dialects' error is the one that helps.
_DIALECT_WORDS = re.compile(
    r"\b(capabilities|position|Missions|QoS|objectives|parameters|rate|robot\s+needed)\b"
    r"|\bconstraint\s*:|\)\s*,"  # and a comma after a location's coordinates
)


def _in_a_dialect(text: str, today: ProblemError) -> bool:
    if today.pos is None:
        return False
    lines = text.split("\n")
    before = "\n".join([*lines[: today.line - 1], lines[today.line - 1][: today.column + 40]])
    before = re.sub(r"//[^\n]*|/\*.*?\*/", " ", before, flags=re.S)  # words in comments: no
    return _DIALECT_WORDS.search(before) is not None


def parse_tree(text: str, file: str = "<problem>") -> Tree:
    """The syntax tree of problem text, or a ProblemError for the first syntax error."""
    return _syntax_tree(_parser(), text, file)


def _syntax_tree(parser: Lark, text: str, file: str) -> Tree:
    try:
        return parser.parse(text)
    except lark.exceptions.UnexpectedCharacters as e:
        char = text[e.pos_in_stream] if e.pos_in_stream < len(text) else ""
        pos = Pos(e.line, e.column, char)
        if char and char in "\"'":
            raise ProblemError(f"unterminated string {char}...", file, pos) from None
        raise ProblemError(f"unexpected character {char!r}", file, pos) from None
    except lark.exceptions.UnexpectedToken as e:
        tok = e.token
        if tok.type == "$END":
            line, column = _end_position(text)
            pos = Pos(line, column, "")
            found = "unexpected end of file"
        else:
            pos = Pos(tok.line, tok.column, str(tok))
            found = f"unexpected {str(tok)!r}"
        raise ProblemError(
            f"{found}; expected {_expected(parser, _acceptable(e))}", file, pos
        ) from None
    except lark.exceptions.LarkError as e:  # any other parser failure stays one line
        raise ProblemError(f"syntax error: {str(e).splitlines()[0]}", file) from None


def _acceptable(e: lark.exceptions.UnexpectedToken) -> set[str]:
    # LALR merges states, so the error's lookahead set can be wider than what is acceptable
    # here; the interactive parser knows exactly.
    if e.interactive_parser is not None:
        return set(e.interactive_parser.accepts())
    return set(e.expected)


def _end_position(text: str) -> tuple[int, int]:
    lines = text.split("\n")
    return len(lines), len(lines[-1]) + 1


def _expected(parser: Lark, names: set[str]) -> str:
    shown = set()
    for n in names:
        if n in _CLASS_NAMES:
            shown.add(_CLASS_NAMES[n])
            continue
        try:
            pattern = parser.get_terminal(n).pattern
        except KeyError:
            shown.add(n.lower())
            continue
        if isinstance(pattern, lark.lexer.PatternStr):
            shown.add(repr(pattern.value))
        else:
            shown.add(n.lower().replace("_", " "))
    # Punctuation first: a missing ':' or '}' is the likeliest slip.
    items = sorted(shown, key=lambda x: (not x.startswith("'") or x[1:-1].isalpha(), x))
    if len(items) > 12:
        items = [*items[:12], "..."]
    return items[0] if len(items) == 1 else "one of " + ", ".join(items)


def _pos(tok: Token) -> Pos:
    return Pos(tok.line, tok.column, str(tok))


class _Builder:
    """Turns the syntax tree into the problem model, keeping each field's source position."""

    def __init__(self, file: str) -> None:
        self.file = file

    def error(self, message: str, tok: Token) -> ProblemError:
        return ProblemError(message, self.file, _pos(tok))

    # ---- leaves
    @staticmethod
    def token(tree: Tree) -> Token:
        """The single token of a `name`, `text` or `number` node."""
        return tree.children[0]

    def name(self, tree: Tree) -> tuple[str, Pos]:
        tok = self.token(tree)
        value = str(tok)
        if tok.type == "STRING":
            value = _unquote(value)
            if not value.strip():
                raise self.error(f"empty name {tok!s}", tok)
        return value, _pos(tok)

    def number(self, tree: Tree) -> tuple[float, Pos]:
        tok = self.token(tree)
        value = float(tok)
        if not math.isfinite(value):
            raise self.error(f"number out of range {str(tok)!r}", tok)
        return value, _pos(tok)

    def integer(self, tree: Tree) -> tuple[int, Pos]:
        value, pos = self.number(tree)
        if not value.is_integer():
            raise ProblemError(f"expected an integer, got {pos.token!r}", self.file, pos)
        return int(value), pos

    @staticmethod
    def boolean(tree: Tree) -> bool:
        return str(tree.children[0]) == "true"

    # ---- sections
    def build(self, tree: Tree, name: str) -> Problem:
        world, tasks, robots, mission, *constraints = tree.children
        locations, paths, obstacles = [], [], []
        for item in world.children:
            if item.data == "location":
                locations.append(self.location(item))
            elif item.data == "path":
                paths.append(self.path(item))
            else:
                obstacles.append(self.obstacle(item))
        return Problem(
            name=name,
            locations=tuple(locations),
            paths=tuple(paths),
            obstacles=tuple(obstacles),
            tasks=tuple(self.task(t) for t in tasks.children),
            robots=tuple(self.robot(r) for r in robots.children),
            mission=tuple(self.mission_task(m) for m in mission.children),
            constraints=self.constraints(constraints),
            file=self.file,
        )

    def location(self, tree: Tree) -> Location:
        (name, npos), (x, xpos), (y, ypos) = (
            self.name(tree.children[0]),
            self.number(tree.children[1]),
            self.number(tree.children[2]),
        )
        description = self.name(tree.children[3])[0] if len(tree.children) > 3 else None
        return Location(name, x, y, description, {"name": npos, "x": xpos, "y": ypos})

    def path(self, tree: Tree) -> Path:
        (src, spos), (dst, dpos) = self.name(tree.children[0]), self.name(tree.children[1])
        distance, dist_pos = self.number(tree.children[2])
        return Path(src, dst, distance, {"source": spos, "target": dpos, "distance": dist_pos})

    def obstacle(self, tree: Tree) -> Obstacle:
        name, npos = self.name(tree.children[0])
        (xa, xapos), (ya, _) = (self.number(c) for c in tree.children[1].children)
        (xb, _), (yb, _) = (self.number(c) for c in tree.children[2].children)
        return Obstacle(
            name,
            min(xa, xb),
            min(ya, yb),
            max(xa, xb),
            max(ya, yb),
            {"name": npos, "corner": xapos},
        )

    def task(self, tree: Tree) -> AtomicTask | CompoundTask:
        name, npos = self.name(tree.children[0])
        pos = {"name": npos}
        options = {
            c.data: c
            for c in tree.children
            if isinstance(c, Tree) and c.data not in ("name", "number")
        }
        location = None
        for key in ("task_location", "compound_location"):
            if key in options:
                location, pos["location"] = self.name(options[key].children[0])
        critical = self.boolean(options["criticality"]) if "criticality" in options else None
        description = (
            self.name(options["description"].children[0])[0] if "description" in options else None
        )
        if tree.data == "atomic_task":
            needed, pos["robots_needed"] = self.integer(tree.children[1])
            return AtomicTask(name, needed, location, critical, description, pos)
        subtasks = []
        for i, child in enumerate(c for c in tree.children[1:] if c.data == "name"):
            sub, pos[f"subtasks[{i}]"] = self.name(child)
            subtasks.append(sub)
        pos["subtasks"] = pos["subtasks[0]"]
        return CompoundTask(
            name,
            tuple(subtasks),
            location,
            critical,
            self.boolean(options["ordered"]) if "ordered" in options else False,
            self.boolean(options["consecutive"]) if "consecutive" in options else False,
            description,
            pos,
        )

    def robot(self, tree: Tree) -> Robot:
        name, npos = self.name(tree.children[0])
        start, spos = self.name(tree.children[1])
        velocity, vpos = self.number(tree.children[2])
        capabilities: list[Capability] = []
        for cap in tree.children[3:]:
            if cap.data == "recovery":  # belongs to the capability before it
                last = capabilities[-1]
                if last.recovery is not CONTINUE:
                    raise ProblemError(
                        f"a second 'on failure' for {last.task} of {name}",
                        self.file,
                        Pos(cap.meta.line, cap.meta.column, "on"),
                    )
                capabilities[-1] = replace(last, recovery=self.recovery(cap))
                continue
            (task, tpos), (time, time_pos), (p, ppos) = (
                self.name(cap.children[0]),
                self.number(cap.children[1]),
                self.number(cap.children[2]),
            )
            capabilities.append(
                Capability(task, time, p, {"task": tpos, "time": time_pos, "success": ppos})
            )
        pos = {"name": npos, "start": spos, "velocity": vpos}
        return Robot(name, start, velocity, tuple(capabilities), pos)

    def recovery(self, tree: Tree) -> Recovery:
        (kind,) = tree.children
        where = Pos(kind.meta.line, kind.meta.column, kind.data)
        if kind.data == "go_on":
            return Recovery("continue", 0, {"kind": where})
        amount, apos = self.integer(kind.children[0])
        return Recovery(str(kind.data), amount, {"kind": where, "amount": apos})

    def mission_task(self, tree: Tree) -> MissionTask:
        name, npos = self.name(tree.children[0])
        form_tree = tree.children[1]
        form = form_tree.data.removeprefix("m_")
        pos = {"name": npos}
        names = [c for c in form_tree.children if c.data == "name"]
        task, pos["task"] = self.name(names[0])
        location: str | None = None
        locations: list[str | None] | None = None
        if form in ("atomic_at", "compound_at", "compound_at_but"):
            location, pos["location"] = self.name(names[1])
        if form == "compound_at_list":
            listed = form_tree.children[-1]
            pos["locations"] = Pos(listed.meta.line, listed.meta.column, "[")
            locations = []
            for i, child in enumerate(listed.children):
                loc, pos[f"locations[{i}]"] = self.name(child)
                locations.append(loc)
        if form in ("compound_at_but", "compound_as_specified_but"):
            but = form_tree.children[-1]
            locations = []
            pos["locations"] = Pos(but.meta.line, but.meta.column, "[")
            for i, entry in enumerate(but.children):
                inner = entry.children[0]
                if inner.data == "keep":
                    locations.append(None)
                else:
                    loc, pos[f"locations[{i}]"] = self.name(inner)
                    locations.append(loc)
        criticality = description = None
        window: tuple[int, int] | None = None
        for extra in tree.children[2:]:
            if extra.data == "mission_window":
                (opens, pos["window.open"]), (closes, pos["window.close"]) = (
                    self.integer(c) for c in extra.children
                )
                pos["window"] = Pos(extra.meta.line, extra.meta.column, "window")
                window = (opens, closes)
            elif extra.data == "mission_criticality":
                criticality = self.name(extra.children[0])[0]
            else:
                description = self.name(extra.children[0])[0]
        return MissionTask(
            name,
            task,
            form,
            location,
            tuple(locations) if locations is not None else None,
            criticality,
            description,
            window,
            pos,
        )

    def constraints(self, trees: list[Tree]) -> Constraints:
        values: dict[str, object] = {}
        pos: dict[str, Pos] = {}
        areas, assignments, limits = [], [], []
        singles = {
            "time_available": ("time available", True),
            "max_idle": ("max idle", True),
            "min_success": ("minimum success probability", False),
            "system_allocations": ("system: get ... number of allocations", True),
            "system_population": ("system: evochecker population", True),
            "system_evaluations": ("system: evochecker evaluations", True),
        }
        for tree in trees:
            kind = tree.data
            first = tree.meta
            here = Pos(first.line, first.column, _first_word(kind))
            if kind in singles:
                label, integral = singles[kind]
                if kind in values:
                    raise ProblemError(f"duplicate constraint {label!r}", self.file, here)
                value, vpos = (self.integer if integral else self.number)(tree.children[0])
                values[kind], pos[kind] = value, vpos
            elif kind == "all_deployed":
                values[kind], pos[kind] = True, here
            elif kind in ("area_all", "area_robot"):
                robot, rpos = self.name(tree.children[0]) if kind == "area_robot" else (None, here)
                areas.append(self.area(robot, tree.children[-1], {"robot": rpos, "line": here}))
            elif kind == "allocate":
                (task, tpos), (robot, rpos) = (self.name(c) for c in tree.children)
                assignments.append(Assignment(task, robot, {"task": tpos, "robot": rpos}))
            elif kind == "limit_all":
                limit, lpos = self.integer(tree.children[0])
                limits.append(TaskLimit(None, limit, {"limit": lpos, "line": here}))
            elif kind == "limit_robot":
                robot, rpos = self.name(tree.children[0])
                limit, lpos = self.integer(tree.children[1])
                limits.append(TaskLimit(robot, limit, {"robot": rpos, "limit": lpos}))
        return Constraints(
            time_available=values.get("time_available"),  # type: ignore[arg-type]
            max_idle=values.get("max_idle"),  # type: ignore[arg-type]
            all_deployed=bool(values.get("all_deployed", False)),
            areas=tuple(areas),
            assignments=tuple(assignments),
            task_limits=tuple(limits),
            min_success=values.get("min_success"),  # type: ignore[arg-type]
            allocations=values.get("system_allocations"),  # type: ignore[arg-type]
            population=values.get("system_population"),  # type: ignore[arg-type]
            evaluations=values.get("system_evaluations"),  # type: ignore[arg-type]
            pos=pos,
        )

    def area(self, robot: str | None, tree: Tree, pos: dict[str, Pos]) -> Area:
        axis_tok = tree.children[0]
        axis = str(axis_tok)
        if tree.data == "area_between":
            (low, lpos), (high, hpos) = self.number(tree.children[1]), self.number(tree.children[2])
            return Area(robot, axis, low, high, pos={**pos, "low": lpos, "high": hpos})
        comparison = tree.children[1].children[0]
        value, vpos = self.number(tree.children[2])
        pos = {**pos, "value": vpos}
        if comparison.type in ("GREATER", "GEQ"):
            return Area(robot, axis, low=value, low_strict=comparison.type == "GREATER", pos=pos)
        return Area(robot, axis, high=value, high_strict=comparison.type == "LOWER", pos=pos)


def _first_word(kind: str) -> str:
    return {
        "area_all": "all",
        "all_deployed": "all",
        "area_robot": "robot",
        "limit_all": "limit",
        "limit_robot": "limit",
    }.get(kind, kind.split("_")[0])


def _unquote(s: str) -> str:
    # Escapes stay simple: a backslash keeps the next character as it is.
    return re.sub(r"\\(.)", r"\1", s[1:-1])
