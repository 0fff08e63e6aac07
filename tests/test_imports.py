"""The layering of the packages, read from the source: every `import` of every module of
kanoa/ and runner/, at the top or inside a function (a lazy import is still a dependency)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("kanoa", "runner")
# The subcommands behind `kanoa check`, `evaluate`, `solve` and `sweep`: only the command line
# (and they themselves) may import them, never the batch runner.
COMMANDS = "runner.commands"  # the package: check, evaluate, solve, sweep and the files they read
FRONT_DOOR = "runner.cli"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_imports() -> dict[str, set[str]]:
    """Module -> the project's modules it imports (a `from a import b` of a module a.b counts
    as a.b, else as a)."""
    paths = {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the module's own package upwards
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                found.add(base)
                found.update(f"{base}.{a.name}" for a in node.names)
        graph[name] = {m for m in found if m in paths and m != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen: set[str] = set()
    todo = [start]
    while todo:
        for w in graph[todo.pop()] - seen:
            seen.add(w)
            todo.append(w)
    return seen


def test_the_reader_sees_every_module() -> None:
    graph = project_imports()
    assert {"kanoa.mdp", "kanoa.search", "runner.execute", "runner.record"} <= set(graph)
    assert "runner.commands.check" in graph["runner.cli"]  # imported inside a function: still seen
    assert {f"{COMMANDS}.check", f"{COMMANDS}.solve"} <= set(graph)  # renamed: update this test


def test_no_import_cycle() -> None:
    assert cycles(project_imports()) == []


def test_kanoa_never_imports_runner() -> None:
    graph = project_imports()
    wrong = {m: sorted(d for d in deps if d.startswith("runner")) for m, deps in graph.items()}
    assert {m: d for m, d in wrong.items() if m.startswith("kanoa") and d} == {}


def is_command(name: str) -> bool:
    return name == COMMANDS or name.startswith(COMMANDS + ".")


def test_only_the_command_line_imports_the_commands() -> None:
    graph = project_imports()
    for name in sorted(graph):
        if name == FRONT_DOOR or is_command(name):
            continue
        wrong = sorted(m for m in reachable(graph, name) if is_command(m))
        assert not wrong, (name, wrong)


def test_the_checks_catch_what_they_look_for() -> None:
    """Each rule on a graph that breaks it."""
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    assert reachable({"a": {"b"}, "b": {"c"}, "c": set()}, "a") == {"b", "c"}
