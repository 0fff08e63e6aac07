"""The layering of the packages, read from the source: every `import` of every module of
kanoa/ and runner/, at the top or inside a function (a lazy import is still a dependency),
and the names each takes from another: never an underscore one."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("kanoa", "runner")
# The subcommands behind `kanoa check`, `evaluate`, `solve` and `sweep`: only the command line
# (and they themselves) may import them, never the batch runner.
COMMANDS = "runner.commands"  # the package: one module per subcommand
FRONT_DOOR = "runner.cli"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_paths() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def package_of(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def imported_from(node: ast.ImportFrom, package: str) -> str:
    """The module a `from ... import` reads, relative ones made absolute."""
    base = node.module or ""
    if node.level:  # relative: from the module's own package upwards
        up = package.split(".")[: len(package.split(".")) - node.level + 1]
        base = ".".join([*up, base] if base else up)
    return base


def project_imports() -> dict[str, set[str]]:
    """Module -> the project's modules it imports (a `from a import b` of a module a.b counts
    as a.b, else as a)."""
    paths = project_paths()
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        package = package_of(name, path)
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = imported_from(node, package)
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
    assert {"kanoa.mdp.prism", "kanoa.search.nsga", "runner.execute", "runner.record"} <= set(graph)
    assert "runner.commands.check" in graph["runner.cli"]  # imported inside a function: still seen
    assert {f"{COMMANDS}.check", f"{COMMANDS}.solve"} <= set(graph)  # renamed: update this test


def test_no_import_cycle() -> None:
    assert cycles(project_imports()) == []


def test_kanoa_never_imports_runner() -> None:
    graph = project_imports()
    wrong = {m: sorted(d for d in deps if d.startswith("runner")) for m, deps in graph.items()}
    assert {m: d for m, d in wrong.items() if m.startswith("kanoa") and d} == {}


def is_private(name: str) -> bool:
    """An underscore name; dunder names (__version__, __all__) are public by convention."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def module_of(node: ast.expr, modules: dict[str, str]) -> str | None:
    """The module an expression such as `kanoa.exact.exhaustive` or `ex` names, if any."""
    if isinstance(node, ast.Name):
        return modules.get(node.id)
    if isinstance(node, ast.Attribute) and (outer := module_of(node.value, modules)):
        return f"{outer}.{node.attr}"
    return None


def private_uses(sources: dict[str, tuple[str, bool]]) -> list[str]:
    """'module: name (from defining module)' for every underscore name a module takes from
    another module of `sources` (module -> its text, and whether it is a package's
    __init__): by `from m import _x` (relative too) or as `m._x` of an imported module. A
    name that m itself imports is followed to the module that defines it."""
    trees = {name: ast.parse(text, name) for name, (text, _) in sources.items()}
    packages = {n: n if init else n.rpartition(".")[0] for n, (_, init) in sources.items()}
    taken: dict[str, dict[str, str]] = {}  # module -> a name it imports -> from which module
    for name, tree in trees.items():
        taken[name] = {
            a.asname or a.name: imported_from(node, packages[name])
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom)
            for a in node.names
        }

    def definer(module: str, attr: str) -> str:
        seen = {module}
        while (source := taken.get(module, {}).get(attr)) in sources and source not in seen:
            module = source
            seen.add(module)
        return module

    found: set[str] = set()
    for name, tree in trees.items():
        modules: dict[str, str] = {}  # a local name -> the project module it stands for
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    top = a.name.partition(".")[0]  # `import a.b` binds a; `as x` binds a.b
                    modules[a.asname or top] = a.name if a.asname else top
            elif isinstance(node, ast.ImportFrom):
                base = imported_from(node, packages[name])
                for a in node.names:
                    if f"{base}.{a.name}" in sources:
                        modules[a.asname or a.name] = f"{base}.{a.name}"
                    elif is_private(a.name) and base in sources and base != name:
                        found.add(f"{name}: {a.name} (from {definer(base, a.name)})")
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and is_private(node.attr):
                owner = module_of(node.value, modules)
                if owner in sources and owner != name:
                    found.add(f"{name}: {node.attr} (from {definer(owner, node.attr)})")
    return sorted(found)


def project_sources() -> dict[str, tuple[str, bool]]:
    return {n: (p.read_text(), p.name == "__init__.py") for n, p in project_paths().items()}


def test_no_private_name_is_used_outside_its_module() -> None:
    """An underscore name is its module's own: another module that needs it needs a public
    name (tests may still reach in)."""
    uses = private_uses(project_sources())
    assert not uses, "underscore names used outside their module:\n" + "\n".join(uses)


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


def test_the_private_name_check_catches_what_it_looks_for() -> None:
    """Each way of taking a private name, on made-up modules; dunders and a module's own
    names pass."""
    sources = {
        "p": ("from p.a import _shared\n", True),
        "p.a": ("_shared = 1\n_own = 2\n__version__ = '1'\nprint(_own)\n", False),
        "p.b": ("from .a import _shared, __version__\n", False),
        "p.c": ("import p.a\nfrom p import a as m\nx = p.a._own, m._own, m.__version__\n", False),
        "p.d": ("from p import _shared\n", False),
        "q": ("import p.a as pa\n\ndef f():\n    from p.a import _own\n    return pa._x\n", False),
    }
    assert private_uses(sources) == [
        "p.b: _shared (from p.a)",
        "p.c: _own (from p.a)",
        "p.d: _shared (from p.a)",  # through the package's re-export, to where it is defined
        "p: _shared (from p.a)",
        "q: _own (from p.a)",
        "q: _x (from p.a)",
    ]


# kanoa's packages and the packages each may import (its own modules aside): the layers,
# lowest first. The package faces (kanoa/*/__init__.py) name what the others may take.
LAYERS: dict[str, set[str]] = {
    "kanoa.model": set(),
    "kanoa.language": {"kanoa.model"},
    "kanoa.schedule": {"kanoa.model"},
    "kanoa.mdp": {"kanoa.model", "kanoa.schedule"},
    "kanoa.pareto": {"kanoa.model", "kanoa.schedule", "kanoa.mdp"},
    "kanoa.exact": {"kanoa.model", "kanoa.schedule", "kanoa.mdp", "kanoa.pareto"},
    "kanoa.search": {
        "kanoa.model",
        "kanoa.schedule",
        "kanoa.mdp",
        "kanoa.pareto",
        "kanoa.exact",
        "kanoa.search.local",
    },
    "kanoa.search.local": {"kanoa.model", "kanoa.schedule", "kanoa.mdp", "kanoa.pareto"},
    "kanoa.pipeline": {
        "kanoa.model",
        "kanoa.language",
        "kanoa.schedule",
        "kanoa.mdp",
        "kanoa.pareto",
        "kanoa.exact",
        "kanoa.search",
        "kanoa.search.local",
    },
}


def layer_of(module: str) -> str | None:
    """The package of LAYERS a module of kanoa belongs to (the innermost); None for kanoa's
    own face."""
    found = [p for p in LAYERS if module == p or module.startswith(p + ".")]
    return max(found, key=len) if found else None


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    """'module -> imported' for every import of kanoa's modules that crosses the layers: into
    a package the module's package may not use, or past a package face into its modules."""
    wrong = []
    for module, deps in sorted(graph.items()):
        if not module.startswith("kanoa.") or layer_of(module) is None:
            continue
        own = layer_of(module)
        for dep in sorted(deps):
            theirs = layer_of(dep)
            if theirs is None or theirs == own:
                continue
            if theirs not in LAYERS[own] or dep != theirs:
                wrong.append(f"{module} -> {dep}")
    return wrong


def test_kanoa_has_only_its_face_at_the_top_and_every_module_in_a_layer() -> None:
    top = sorted(p.name for p in (ROOT / "kanoa").glob("*.py"))
    assert top == ["__init__.py"]
    unplaced = [m for m in project_paths() if m.startswith("kanoa.") and layer_of(m) is None]
    assert unplaced == []
    assert set(LAYERS) == {
        module_name(p.parent / "__init__.py")
        for p in (ROOT / "kanoa").rglob("__init__.py")
        if p.parent != ROOT / "kanoa"
    }


def test_the_packages_import_only_the_layers_below_through_their_faces() -> None:
    assert layer_violations(project_imports()) == []


def test_runner_takes_only_public_names_from_kanoa_faces() -> None:
    """runner/ imports kanoa's packages (their faces), never one of their modules."""
    graph = project_imports()
    wrong = sorted(
        f"{m} -> {d}"
        for m, deps in graph.items()
        if m.startswith("runner")
        for d in deps
        if d.startswith("kanoa.") and d not in LAYERS
    )
    assert wrong == []


def test_the_layer_check_catches_what_it_looks_for() -> None:
    """A package reaching up, one reaching past a face, and an allowed import, on made-up
    imports of the real layers."""
    graph = {
        "kanoa.model.world": {"kanoa.search"},  # up
        "kanoa.mdp.check": {"kanoa.schedule.plan"},  # allowed package, past its face
        "kanoa.mdp.evaluation": {"kanoa.schedule", "kanoa.mdp.check"},  # fine
        "kanoa.search.local.improve": {"kanoa.search"},  # the package around it: up too
    }
    assert layer_violations(graph) == [
        "kanoa.mdp.check -> kanoa.schedule.plan",
        "kanoa.model.world -> kanoa.search",
        "kanoa.search.local.improve -> kanoa.search",
    ]


def test_every_face_name_is_its_modules_own_and_no_module_shadows_one() -> None:
    """Each public name of a package face resolves (its module has it), and none is also the
    name of a module of the package: a loaded submodule would take the lazy name's place as
    the package's attribute."""
    import importlib

    for package in ["kanoa", *LAYERS]:
        face = importlib.import_module(package)
        folder = ROOT / package.replace(".", "/")
        modules = {p.stem for p in folder.glob("*.py")} | {
            p.parent.name for p in folder.glob("*/__init__.py")
        }
        assert not set(face.__all__) & modules, package
        for name in face.__all__:
            value = getattr(face, name)
            assert value is not None or name.isupper(), (package, name)
