"""The earlier dialects of the KANOA language, read into today's syntax tree.

The original tool's grammar changed as it grew (its history is in
../shared/reference/kanoa/dialects/grammars), and files written for an earlier grammar do not
parse with today's (`problem.lark`). `dialects.lark` accepts those dialects; `rewrite` turns
its tree into the tree today's grammar would give for the same problem, so that the language's
one builder makes the problem model, and says in notes what it read differently:

- `capabilities:` sections (`c1: can do atomic tasks t1, t2`) and `with capabilities c1, c3`
  on robots: checked (a robot's tasks must be among its capabilities'), then dropped, as the
  tasks a robot lists are what it can do;
- `-required time: 5.0, success rate: 99.0%`: a success probability of 0.99;
- `constraint: ordered` and `constraint: consecutive` on compound tasks;
- `atomic task t1` in the mission (today: `t1`), `at location l1` after a mission task;
- `rate of success greater than 90.0`: a minimum success probability of 0.9;
- `parameters: time: 120` (time available) and `evaluation: 200` (EvoChecker evaluations);
- and, with a note that they change nothing: `objectives:` (kanoa always minimises failure,
  idle and travel together), `allocate all tasks to closest robot` (a heuristic of the
  original, not a rule of a plan), start and end times of tasks (time windows are spec §7, not
  yet in the language).
"""

from __future__ import annotations

from decimal import Decimal
from functools import cache
from pathlib import Path as FilePath

from lark import Lark, Token, Tree

from kanoa.model import Pos, ProblemError

ALL_OBJECTIVES = ("maximiseSuccess", "minimiseIdle", "minimiseTravel")


@cache
def dialect_parser() -> Lark:
    grammar = (FilePath(__file__).with_name("dialects.lark")).read_text()
    return Lark(grammar, parser="lalr", lexer="contextual", propagate_positions=True)


def rewrite(tree: Tree, file: str) -> tuple[Tree, list[str]]:
    """Today's tree for a dialect's tree, and notes on what was read differently (the first
    says which features of the earlier dialects the file uses)."""
    world, tasks, robots, mission, *sections = tree.children
    notes: list[str] = []
    used: list[str] = []
    tasks = Tree("tasks", [_task(t, used) for t in tasks.children])
    robots = _robots(robots, file, used)
    mission = Tree("mission", [_mission_task(m, used) for m in mission.children])
    constraints = []
    for s in sections:
        kept = _constraint(s, file, notes, used)
        if kept is not None:
            constraints.append(kept)
    if not used:
        used.append("commas between items")
    notes.insert(0, "read in an earlier dialect of the KANOA language (" + ", ".join(used) + ")")
    return Tree("start", [world, tasks, robots, mission, *constraints]), notes


def _once(used: list[str], feature: str) -> None:
    if feature not in used:
        used.append(feature)


def _task(tree: Tree, used: list[str]) -> Tree:
    children = []
    for c in tree.children:
        if isinstance(c, Tree) and c.data in ("ordered_kind", "consecutive_kind"):
            _once(used, "constraint: ordered | consecutive")
            kind = c.data.removesuffix("_kind")
            children.append(Tree(kind, [Token("BOOL", "true")], c.meta))
        else:
            children.append(c)
    return Tree(tree.data, children, tree.meta)


def _robots(tree: Tree, file: str, used: list[str]) -> Tree:
    sets: dict[str, set[str]] = {}
    robots = []
    for node in tree.children:
        if node.data == "capability_sets":
            _once(used, "capabilities sections")
            for s in node.children:
                name, *tasks = (str(n.children[0]) for n in s.children)
                sets[name] = set(tasks)
            continue
        robots.append(_robot(node, sets, file, used))
    return Tree("robots", robots, tree.meta)


def _robot(tree: Tree, sets: dict[str, set[str]], file: str, used: list[str]) -> Tree:
    name, start, velocity, *rest = tree.children
    allowed: set[str] | None = None
    skills = []
    for c in rest:
        if c.data == "robot_sets":
            named = [n.children[0] for n in c.children]
            if named:
                _once(used, "with capabilities")
                allowed = set()
                for tok in named:
                    if str(tok) not in sets:
                        raise ProblemError(f"unknown capability {str(tok)!r}", file, _pos(tok))
                    allowed |= sets[str(tok)]
        elif c.data == "capability_rate":
            _once(used, "success rate in percent")
            task, time, rate = c.children
            tok = rate.children[0]
            probability = Token.new_borrow_pos("NUMBER", _percent(tok), tok)
            skills.append(Tree("capability", [task, time, Tree("number", [probability])], c.meta))
        else:
            skills.append(c)
    if allowed is not None:
        for skill in skills:
            tok = skill.children[0].children[0]
            if str(tok) not in allowed:
                raise ProblemError(
                    f"robot {name.children[0]!s} can do {str(tok)!r}, which none of its "
                    "capabilities includes",
                    file,
                    _pos(tok),
                )
    return Tree("robot", [name, start, velocity, *skills], tree.meta)


def _mission_task(tree: Tree, used: list[str]) -> Tree:
    name, form, *rest = tree.children
    if form.data == "m_atomic_task":
        _once(used, "atomic task in the mission")
        form = Tree("m_atomic", form.children, form.meta)
    return Tree("mission_task", [name, form, *rest], tree.meta)


def _constraint(tree: Tree, file: str, notes: list[str], used: list[str]) -> Tree | None:
    kind = tree.data
    if kind == "objectives":
        _once(used, "objectives")
        named = [str(o.children[0]) for o in tree.children]
        unknown = [o for o in named if o not in ALL_OBJECTIVES]
        if unknown:
            tok = next(o.children[0] for o in tree.children if str(o.children[0]) in unknown)
            raise ProblemError(
                f"unknown objective {str(tok)!r}; the objectives are " + ", ".join(ALL_OBJECTIVES),
                file,
                _pos(tok),
            )
        notes.append(
            f"objectives {', '.join(named)}: kanoa always minimises failure probability, idle "
            "and travel together (the Pareto front holds the plans best at each)"
        )
        return None
    if kind == "closest_robot":
        _once(used, "closest robot")
        notes.append(
            f"line {tree.meta.line}: 'allocate all tasks to closest robot' is a heuristic of the "
            "original tool, not a rule of a plan: ignored (the search considers every robot)"
        )
        return None
    if kind == "task_time":
        _once(used, "task start and end times")
        task = tree.children[0].children[0]
        notes.append(
            f"line {tree.meta.line}: the {tree.children[1]} time of {task!s} is ignored: task "
            "times (windows, spec §7) are not yet part of the language"
        )
        return None
    if kind == "rate_of_success":
        _once(used, "rate of success")
        comparison, number = tree.children
        word = str(comparison.children[0])
        tok = number.children[0]
        if word.startswith(("lower", "leq")):
            raise ProblemError(
                "a rate of success lower than a bound is no requirement kanoa knows (it "
                "minimises failure); say 'greater than'",
                file,
                Pos(comparison.meta.line, comparison.meta.column, word),
            )
        probability = Token.new_borrow_pos("NUMBER", _percent(tok), tok)
        return Tree("min_success", [Tree("number", [probability])], tree.meta)
    return tree


def _percent(tok: Token) -> str:
    """A percentage as the probability it means, in decimal (99.9 -> 0.999 exactly)."""
    return str(Decimal(str(tok)) / 100)


def _pos(tok: Token) -> Pos:
    return Pos(tok.line, tok.column, str(tok))
