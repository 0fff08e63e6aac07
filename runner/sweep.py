"""Sweep files: one base problem, named variants and scaling axes, expanded into validated runs.

A sweep file (``sweeps/*.yaml``) is read with ``yaml.safe_load``; every defect is one line
``file:line:column: message`` naming the key or item, raised before any work starts
(``load_sweep`` expands and validates every variant). Example::

    name: scaling                          # default: the file name without .yaml
    description: free text                 # optional, ignored
    problem: problems/hospital.mydsl       # base problem, relative to the sweep file
    search:                                # search settings (every key optional)
      strategy: direct                     # direct | pool
      population: 24                       # default: the problem's `system: evochecker
      generations: 20                      #   population`, else 32; generations: 100
      semantics: kanoa                     # kanoa | kanoa-2022
      allocations: 30                      # pool: allocations drawn (default: the
      orders: 10                           #   problem's `system:` line, else 30); orders: 10
      stall: 8                             # stop once the front is unchanged this long
      time_limit: 60                       # seconds: stop the search with the best front
      jobs: 1                              # processes checking models (not part of the key)
      builder: explicit                    # explicit | prism: how models reach Storm
    seeds: [1, 2]                          # 0..2**32-1, or `repeats: 3` (seeds 1, 2, 3;
                                           #   at most 1000); default [1]
    limits: {time: 120, memory: 2048}      # per variant run: wall seconds, MiB of address
                                           #   space, above what a process starts with
    axes:                                  # default axes of every variant (see below)
      time_available: [60, 100]
    variants:                              # default: one variant named after the problem
      - name: movers-2-rooms               # letters, digits, '.', '_', '-'; unique
        description: free text             # optional, kept in Variant.description
        problem: problems/other.mydsl      # optional: another base problem
        mission: [m1, m2]                  # keep only these mission tasks
        robots: [r1, r2]                   # keep only these robots
        constraints:                       # edits of the problem's constraints
          time_available: 60               # >= 1
          max_idle: 20                     # >= 0, or null: no max idle
          robots_needed: {move: 2}         # per atomic task type, >= 1
          all_deployed: true
          min_success: 0.5                 # in [0, 1], or null
        search: {generations: 10}          # overrides the sweep's search keys one by one
        seeds: [3]                         # or repeats: replaces the sweep's seeds
        limits: {time: 30}                 # overrides the sweep's limits key by key
        axes: {}                           # replaces the sweep's axes ({}: none)

Axes: each axis is a list of values; a variant expands into one problem per combination.

``tasks: {replicate: [1, 2, 4], at: existing | generated, mission: [m3, m4]}``
    Every listed mission task (default: all of the variant's) appears k times: the original and
    copies ``m3_2`` .. ``m3_k``, appended after the originals by copy number. ``at: existing``
    (default) keeps the copy's locations; ``at: generated`` puts copy j in wing j: each
    instance at the twin of its original's location (a subtask whose instances lie at several
    locations cannot be moved: an error).
``robots: {clone: [r3, r4], times: [1, 2, 4], at: existing | generated | [dock1, dock2]}``
    Every listed robot (default: all of the variant's) appears k times: the original and clones
    ``r3_2`` .. ``r3_k`` with the same velocity, capabilities and per-robot task limits (and
    work areas), appended after the robots by clone number. Clones start at the template's start
    (``existing``, default), at the twin of that start in wing j (``generated``), or at the
    listed locations in turn (clone j at item (j - 2) mod n).
``time_available: [60, 100]``, ``max_idle: [10, 20]``
    set that constraint.
``robots_needed: [2, 3]`` or ``{tasks: [move], values: [2, 3]}``
    set ``robots needed`` of these atomic task types (default: every joint type, needing more
    than one robot, of the variant's mission); more than the robots able to do it is an error.
``chain_depth: [1, 2, 3]`` or ``{mission: [m3], values: [1, 2, 3]}``
    depth d turns mission task m of task T (default: every mission task of the variant) into
    ``T_chain<d>``: T done d times, one after the other, as nested ordered compound tasks
    ``T_chain<k> = subtasks [T, T_chain<k-1>] ordered: true`` (``T_chain1`` = T). Instances
    become ``m/0/...`` (first T), ``m/1/0/...`` (second), ...; d = 1 leaves m alone. Mission
    tasks with per-subtask locations (``at [..]``, ``but [..]``) cannot be chained.
``combine: product | zip | [[tasks, robots], time_available]``
    product (default) of all axes; zip: all axes advance together (same length); a list of
    groups: the axes of a group are zipped, the groups (and any axis not listed) multiplied.

Within a variant, edits apply in this order: mission and robots subsets, the constraint edits,
then the axes chain_depth, tasks, robots, robots_needed, time_available, max_idle. Constraints of
the problem that name a removed mission task or robot are dropped; copies and clones get no
``allocate`` lines. Each combination is validated (``kanoa.validate``); a defect of the edited
problem is reported at the sweep key that made it (``robots``, the axis value, ...) with the
problem's own message. Each combination is then repeated per seed, in order: variants,
combinations (first axis or group slowest), seeds.

The edits themselves are kanoa/transform.py's (usable without a sweep file).

Generated locations (wings): copy j lives in wing j, a translated copy of the base world on a
grid four wings wide (wing 1 is the world itself). The twin of location L in wing j is ``L_j``,
offset by ((j-1) mod 4 * P_x, (j-1) div 4 * P_y): with W x H the extent of the world's
locations and obstacles and g = max(1, ceil(max(W, H) / 2)), P_x = ceil(W) + g and
P_y = ceil(H) + g (16 and 17 for the hospital). Every distance a twin needs is given as a
path: the base distance of the original locations (given path, else the reverse path; 0 between
a location and its twin) plus the rounded-up distance between the wing offsets. Pairs whose
originals have no given path keep the geometric distance (Euclidean, or roadmap around
obstacles). Generated locations cannot be combined with work areas.

Variant names: ``<variant>-<tag>...-s<seed>``, one tag per axis in file order: ``tasks<k>``,
``robots<k>``, ``t<time available>``, ``idle<max idle>``, ``need<robots needed>``,
``depth<d>``; e.g. ``hospital-tasks2-robots4-t100-s1``. ``Variant.params`` is a JSON-ready
description of everything that determines a run (base problem file and its SHA-256, edits, axis
values, search settings, seed, limits); ``Variant.key`` hashes it, so the same parameters give
the same key across runs (for resuming). YAML anchors and ``<<`` merges work as usual; a key
given twice in one mapping is an error, and so are aliases standing for more than
``runner.yaml_file.MAX_ALIAS_VALUES`` values (a YAML bomb).
"""

from __future__ import annotations

import fnmatch
import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import yaml
from rich.table import Table

from kanoa.evaluate import BUILDERS
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.parts import sub_problem
from kanoa.problem import (
    AtomicTask,
    Pos,
    Problem,
    ProblemError,
)
from kanoa.search import STRATEGIES, Settings, sized_settings
from kanoa.semantics import SEMANTICS
from kanoa.transform import Edit, TransformError, chain, set_constraints, set_robots_needed
from kanoa.validate import validate
from runner.front_file import read_front
from runner.yaml_file import read_yaml

YamlPath = tuple[str | int, ...]

TOP_KEYS = (
    "name",
    "description",
    "problem",
    "search",
    "seeds",
    "repeats",
    "limits",
    "axes",
    "reference",
    "variants",
)
VARIANT_KEYS = (
    "name",
    "description",
    "problem",
    "mission",
    "robots",
    "constraints",
    "search",
    "seeds",
    "repeats",
    "limits",
    "axes",
    "reference",
)
SEARCH_KEYS = (
    "strategy",
    "population",
    "generations",
    "semantics",
    "allocations",
    "orders",
    "stall",
    "local_search",
    "time_limit",
    "jobs",
    "builder",
)
LIMIT_KEYS = ("time", "memory")
CONSTRAINT_KEYS = ("time_available", "max_idle", "robots_needed", "all_deployed", "min_success")
AXES = ("tasks", "robots", "time_available", "max_idle", "robots_needed", "chain_depth")
AXIS_KEYS = ("combine", *AXES)
# Axes apply in this order whatever their order in the file: chains before copies (copies carry
# the chain), clones before robots_needed (the count of capable robots includes clones).
_APPLY_ORDER = ("chain_depth", "tasks", "robots", "robots_needed", "time_available", "max_idle")
_TAG = {
    "tasks": "tasks",
    "robots": "robots",
    "time_available": "t",
    "max_idle": "idle",
    "robots_needed": "need",
    "chain_depth": "depth",
}
_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*\Z")
_DEFAULT_ALLOCATIONS = 30
# numpy's generators (pymoo's search) take seeds in 0..2**32-1 only, as `kanoa solve --seed`.
MAX_SEED = 2**32 - 1
# `repeats: n` makes n runs of every combination; more than this is a typo, not a sweep, and
# would expand millions of variants before any work starts.
MAX_REPEATS = 1000


# ---- the public model


# what a sweep's `reference:` may name besides a front file
REFERENCE_KINDS = ("exact", "best-known", "exact-or-best-known")


@dataclass(frozen=True)
class Variant:
    """One run of a sweep: a validated problem, its search settings, seed and limits."""

    name: str
    problem: Problem
    params: Mapping[str, Any] = field(hash=False)
    seed: int
    settings: Settings = field(hash=False)
    semantics: str
    time_limit: float | None
    memory_limit_mb: int | None
    problem_file: str  # the base problem file as opened
    description: str | None = field(default=None, compare=False)
    # the front the result is scored against: "exact" (enumerated first), "best-known" (every
    # front recorded for the problem, runner/best_known.py), "exact-or-best-known" or a file
    reference: str | None = field(default=None, compare=False)
    best_known: str | None = field(default=None, compare=False)  # its file, set by the runner

    @cached_property
    def key(self) -> str:
        """A stable hash of the params: same parameters, same key (16 hex digits)."""
        text = json.dumps(self.params, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @cached_property
    def instance_count(self) -> int:
        return len(expand_mission(self.problem).instances)

    @property
    def robot_count(self) -> int:
        return len(self.problem.robots)


@dataclass(frozen=True)
class Axis:
    """One scaling axis: its kind, its values and the options that hold for every value."""

    kind: str
    values: tuple[Any, ...]
    options: Mapping[str, Any] = field(hash=False)
    path: YamlPath  # where the axis stands in the file (for errors)
    value_paths: tuple[YamlPath, ...]


@dataclass(frozen=True)
class Axes:
    axes: tuple[Axis, ...] = ()
    groups: tuple[tuple[int, ...], ...] = ()  # indices into axes; zipped within, product across


@dataclass(frozen=True)
class VariantSpec:
    """A `variants` entry as read (sweep-level defaults merged in), before expansion."""

    name: str
    problem_file: str  # as written, relative to the sweep file
    problem_path: str  # as opened
    mission: tuple[str, ...] | None
    robots: tuple[str, ...] | None
    constraints: Mapping[str, Any] = field(hash=False)
    search: Mapping[str, Any] = field(hash=False)
    seeds: tuple[int, ...]
    limits: Mapping[str, Any] = field(hash=False)
    axes: Axes
    path: YamlPath  # the entry in the file
    description: str | None = None
    reference: str | None = None  # "exact", or a front file as opened


@dataclass(frozen=True)
class Sweep:
    name: str
    file: str
    description: str | None
    specs: tuple[VariantSpec, ...]
    problems: Mapping[str, Problem] = field(hash=False, repr=False)  # by problem_path
    problem_sha256: Mapping[str, str] = field(hash=False, repr=False)
    positions: Mapping[YamlPath, tuple[Pos | None, Pos]] = field(
        hash=False, repr=False, compare=False
    )


def load_sweep(path: str | Path, *, memory_floor_mb: int | None = None) -> Sweep:
    """Read a sweep file and its problems; raise the first defect as one ProblemError.

    Every variant is expanded and validated here, so a bad sweep fails before any work starts.
    `memory_floor_mb`: the address space (MiB) a variant's process has when it starts (see
    `process_address_space_mb`); a `memory` limit not above it could never be met.
    """
    file = str(path)
    data, root = read_yaml(path, "sweep file")
    doc = _Doc(file, _positions(root, file) if root is not None else {(): (None, Pos(1, 1, ""))})
    doc.memory_floor_mb = memory_floor_mb or None
    sweep = _read_sweep(doc, data, Path(path))
    expand(sweep)
    return sweep


def process_address_space_mb() -> int:
    """This process's address space in MiB (VmSize of /proc/self/status), 0 when unknown (not
    Linux). A variant's process is forked from a process like this one, so its RLIMIT_AS memory
    limit must be above this."""
    try:
        with open("/proc/self/status", encoding="ascii", errors="replace") as status:
            for line in status:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) // 1024  # kB
    except (OSError, ValueError, IndexError):
        pass
    return 0


def expand(sweep: Sweep) -> list[Variant]:
    """Every run of the sweep, in order: variants, axis combinations, seeds."""
    doc = _Doc(sweep.file, sweep.positions)
    variants: list[Variant] = []
    seen: dict[str, YamlPath] = {}
    for spec in sweep.specs:
        for v in _expand_spec(doc, sweep, spec):
            if v.name in seen:
                raise doc.error(
                    f"variant name {v.name!r} is not unique "
                    f"(also made by {_label(seen[v.name]) if seen[v.name] else 'the sweep'})",
                    (*spec.path, "name"),
                )
            seen[v.name] = spec.path
            variants.append(v)
    return variants


def settings_of(search: Mapping[str, Any], seed: int) -> Settings:
    """The search settings of a resolved search mapping (as in ``Variant.params["search"]``,
    where ``jobs`` is left out: it defaults to 1, since it does not change the result)."""
    return Settings(
        strategy=search["strategy"],
        population=search["population"],
        generations=search["generations"],
        seed=seed,
        time_limit=search["time_limit"],
        allocations=search["allocations"],
        orders=search["orders"],
        jobs=search.get("jobs", 1),
        stall=search["stall"],
        # recordings made before the memetic step have no "local_search": they had none
        local_search=search.get("local_search", False),
        # recordings made before the explicit builder have no "builder": theirs was PRISM
        builder=search.get("builder", "prism"),
    )


def select_variants(variants: Sequence[Variant], patterns: Sequence[str]) -> list[Variant]:
    """The variants whose name (with its seed, `floor36-s2`, or without, `floor36`) matches
    one of the glob patterns (fnmatch, as `pytest -k` selects tests by name); all of them when
    there are no patterns. A pattern that matches nothing is an error: a typo would
    otherwise run an empty sweep."""
    if not patterns:
        return list(variants)
    for pattern in patterns:
        if not any(_selected(v, pattern) for v in variants):
            names = ", ".join(sorted({_family(v) for v in variants}))
            raise ProblemError(f"matches no variant (the variants: {names})", f"--only {pattern}")
    return [v for v in variants if any(_selected(v, p) for p in patterns)]


def _family(v: Variant) -> str:
    """The variant's name without its seed."""
    return v.name.removesuffix(f"-s{v.seed}")


def _selected(v: Variant, pattern: str) -> bool:
    return fnmatch.fnmatchcase(v.name, pattern) or fnmatch.fnmatchcase(_family(v), pattern)


def dry_run_table(variants: Sequence[Variant]) -> Table:
    """The expanded variants, one row each, as `kanoa sweep FILE --dry-run` shows them."""
    table = Table(title=f"{len(variants)} variants")
    for column, justify in (
        ("variant", "left"),
        ("instances", "right"),
        ("robots", "right"),
        ("time available", "right"),
        ("max idle", "right"),
        ("strategy", "left"),
        ("population", "right"),
        ("generations", "right"),
        ("semantics", "left"),
        ("seed", "right"),
        ("time limit", "right"),
        ("memory", "right"),
    ):
        # the variant's name whole: it is what --only selects by
        table.add_column(
            column,
            justify=justify,  # type: ignore[arg-type]
            no_wrap=column == "variant",
            min_width=max((len(v.name) for v in variants), default=0)
            if column == "variant"
            else None,
        )
    for v in variants:
        c = v.problem.constraints
        s = v.settings
        table.add_row(
            v.name,
            str(v.instance_count),
            str(v.robot_count),
            _show(c.time_available),
            _show(c.max_idle),
            s.strategy,
            str(s.population),
            str(s.generations),
            v.semantics,
            str(v.seed),
            "-" if v.time_limit is None else f"{v.time_limit:g} s",
            "-" if v.memory_limit_mb is None else f"{v.memory_limit_mb} MiB",
        )
    return table


def _show(value: int | None) -> str:
    return "-" if value is None else str(value)


# ---- positions and typed reading


def _node_pos(node: yaml.Node) -> Pos:
    token = str(node.value)[:40] if isinstance(node, yaml.ScalarNode) else ""
    return Pos(node.start_mark.line + 1, node.start_mark.column + 1, token)


def _positions(root: yaml.Node, file: str) -> dict[YamlPath, tuple[Pos | None, Pos]]:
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
                        where = f" in {_label(path)}" if path else ""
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


def _label(path: YamlPath) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "top level"


def _name(path: YamlPath) -> str:
    """How a message names the value at `path`: 'population' in variants[2].search."""
    if path and isinstance(path[-1], str):
        return f"{path[-1]!r}" + (f" in {_label(path[:-1])}" if len(path) > 1 else "")
    return _label(path)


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


class _Doc:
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
            f"wrong type for {_name(path)}: expected {expected}, got {_kind(value)}", path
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
                where = f" in {_label(path)}" if path else ""
                raise self.error(
                    f"unknown key {key!r}{where} (expected one of: {', '.join(allowed)})",
                    (*path, key),
                    key=True,
                )
        for key in required:
            if key not in value:
                where = f" in {_label(path)}" if path else ""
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
                f"{_name(path)} must be in {minimum or 0}..{maximum}{why}, not {value}", path
            )
        if minimum is not None and value < minimum:
            raise self.error(f"{_name(path)} must be at least {minimum}, not {value}{why}", path)
        return value

    def number(
        self, value: Any, path: YamlPath, *, positive: bool = False, at_most: float | None = None
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.wrong(path, value, "a number")
        if not math.isfinite(value) or (positive and value <= 0):
            raise self.error(f"{_name(path)} must be a positive number, not {value:g}", path)
        if at_most is not None and not 0 <= value <= at_most:
            raise self.error(f"{_name(path)} must be in [0, {at_most:g}], not {value:g}", path)
        return float(value)

    def string(self, value: Any, path: YamlPath, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.wrong(path, value, "a string")
        if choices is not None and value not in choices:
            raise self.error(
                f"unknown value {value!r} for {_name(path)} "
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
        if not _SAFE_NAME.match(name):
            raise self.error(
                f"{name!r} is not a filesystem-safe name for {_name(path)} "
                "(letters, digits, '.', '_' and '-', starting with a letter or digit)",
                path,
            )
        return name

    def items(self, value: Any, path: YamlPath, what: str) -> list[Any]:
        """A non-empty list without repeated items."""
        if not isinstance(value, list):
            raise self.wrong(path, value, f"a list of {what}")
        if not value:
            raise self.error(f"{_name(path)} is an empty list", path)
        for i, item in enumerate(value):
            if isinstance(item, str | int | float) and item in value[:i]:
                raise self.error(f"{item!r} is listed twice in {_label(path)}", (*path, i))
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


# ---- reading the file


def _read_sweep(doc: _Doc, data: Any, path: Path) -> Sweep:
    if data is None:
        raise doc.error("empty sweep file: expected a mapping with at least 'problem'", ())
    top = doc.mapping(data, (), TOP_KEYS)
    name = doc.safe_name(top["name"], ("name",)) if "name" in top else path.stem
    if not _SAFE_NAME.match(name):
        raise doc.error(f"sweep name {name!r} (from the file name) is not filesystem-safe", ())
    description = doc.string(top["description"], ("description",)) if "description" in top else None
    search = _search(doc, top.get("search", {}), ("search",)) if "search" in top else {}
    seeds = _seeds(doc, top, ()) or (1,)
    limits = _limits(doc, top["limits"], ("limits",)) if "limits" in top else {}
    axes = _axes(doc, top["axes"], ("axes",)) if "axes" in top else Axes()
    reference = _reference(doc, top, (), path.parent)
    problems: dict[str, Problem] = {}
    digests: dict[str, str] = {}
    folder = path.parent

    def problem_at(value: Any, where: YamlPath) -> tuple[str, str]:
        written = doc.string(value, where)
        target = folder / written
        if not target.is_file():
            raise doc.error(f"problem file {written!r} not found (looked for {target})", where)
        opened = str(target)
        if opened not in problems:
            try:
                problems[opened] = parse_file(target)
            except ProblemError as e:
                if e.pos is None:  # unreadable: say which sweep key named it
                    raise doc.error(f"problem {written!r}: {e}", where) from None
                raise  # the problem file's own file:line:column
            digests[opened] = hashlib.sha256(target.read_bytes()).hexdigest()
        return written, opened

    default_problem = problem_at(top["problem"], ("problem",)) if "problem" in top else None
    specs: list[VariantSpec] = []
    if "variants" in top:
        entries = doc.items(top["variants"], ("variants",), "variants")
        for i, entry in enumerate(entries):
            where: YamlPath = ("variants", i)
            spec = doc.mapping(entry, where, VARIANT_KEYS, required=("name",))
            if "problem" in spec:
                written, opened = problem_at(spec["problem"], (*where, "problem"))
            elif default_problem is not None:
                written, opened = default_problem
            else:
                raise doc.error(
                    f"missing key 'problem' in {_label(where)} (and no sweep-level 'problem')",
                    where,
                )
            made = _variant_spec(
                doc, spec, where, written, opened, problems[opened], search, seeds, limits, axes
            )
            own = _reference(doc, spec, where, path.parent) if "reference" in spec else reference
            at = (*where, "reference") if "reference" in spec else ("reference",)
            specs.append(_one_problem(doc, replace(made, reference=own), at))
    else:
        if default_problem is None:
            raise doc.error("missing key 'problem' (the base problem file)", ())
        written, opened = default_problem
        problem = problems[opened]
        if not _SAFE_NAME.match(problem.name):
            raise doc.error(f"problem name {problem.name!r} is not filesystem-safe", ("problem",))
        specs.append(
            VariantSpec(
                problem.name,
                written,
                opened,
                None,
                None,
                {},
                search,
                seeds,
                limits,
                axes,
                (),
                reference=reference,
            )
        )
        _one_problem(doc, specs[-1], ("reference",))
    names: dict[str, int] = {}
    for k, spec_ in enumerate(specs):
        if spec_.name in names:
            raise doc.error(
                f"variant name {spec_.name!r} is used twice "
                f"(first in variants[{names[spec_.name]}])",
                (*spec_.path, "name"),
            )
        names[spec_.name] = k
    return Sweep(name, str(path), description, tuple(specs), problems, digests, doc.positions)


def _variant_spec(
    doc: _Doc,
    spec: dict[str, Any],
    where: YamlPath,
    written: str,
    opened: str,
    problem: Problem,
    search: Mapping[str, Any],
    seeds: tuple[int, ...],
    limits: Mapping[str, Any],
    axes: Axes,
) -> VariantSpec:
    name = doc.safe_name(spec["name"], (*where, "name"))
    description = (
        doc.string(spec["description"], (*where, "description")) if "description" in spec else None
    )
    mission = robots = None
    if "mission" in spec:
        mission = _subset_names(
            doc,
            spec["mission"],
            (*where, "mission"),
            [m.name for m in problem.mission],
            "mission task",
            problem,
            "empties the mission",
        )
    if "robots" in spec:
        robots = _subset_names(
            doc,
            spec["robots"],
            (*where, "robots"),
            [r.name for r in problem.robots],
            "robot",
            problem,
            "leaves no robot",
        )
    constraints = (
        _constraints(doc, spec["constraints"], (*where, "constraints"), problem)
        if "constraints" in spec
        else {}
    )
    own_search = _search(doc, spec["search"], (*where, "search")) if "search" in spec else {}
    own_limits = _limits(doc, spec["limits"], (*where, "limits")) if "limits" in spec else {}
    own_seeds = _seeds(doc, spec, where)
    own_axes = _axes(doc, spec["axes"], (*where, "axes")) if "axes" in spec else axes
    return VariantSpec(
        name,
        written,
        opened,
        mission,
        robots,
        constraints,
        {**search, **own_search},
        own_seeds or seeds,
        {**limits, **own_limits},
        own_axes,
        where,
        description,
    )


def _subset_names(
    doc: _Doc,
    value: Any,
    path: YamlPath,
    known: Sequence[str],
    kind: str,
    problem: Problem,
    empty: str,
) -> tuple[str, ...]:
    if isinstance(value, list) and not value:
        raise doc.error(f"{_name(path)}: an empty list {empty}", path)
    names = doc.names(value, path, f"{kind} names")
    for i, n in enumerate(names):
        if n not in known:
            raise doc.error(
                f"unknown {kind} {n!r} in {_label(path)} "
                f"({kind}s of {Path(problem.file).name}: {', '.join(known)})",
                (*path, i),
            )
    return names


def _reference(doc: _Doc, spec: Mapping[str, Any], where: YamlPath, folder: Path) -> str | None:
    """`reference: exact` (the front enumerated before the search, kanoa/exhaustive.py),
    `best-known` (every front recorded for the same problem, runner/best_known.py),
    `exact-or-best-known` (exact where the enumeration is within its limit, else best-known:
    for families whose small members can be enumerated) or a front file relative to the
    sweep file (read here: its defects before any work)."""
    if "reference" not in spec:
        return None
    here = (*where, "reference")
    value = doc.string(spec["reference"], here)
    if value in REFERENCE_KINDS:
        return value
    target = folder / value
    try:
        read_front(target)
    except ProblemError as e:
        raise doc.error(f"reference front {value!r}: {e}", here) from None
    return str(target)


def _one_problem(doc: _Doc, spec: VariantSpec, where: YamlPath) -> VariantSpec:
    """A reference front file fits one problem: not a variant that axes expand."""
    if spec.reference not in (None, *REFERENCE_KINDS) and spec.axes.axes:
        raise doc.error(
            "a reference front file fits one problem, not every combination of axes: "
            "give 'exact' or no axes",
            where,
        )
    return spec


def _search(doc: _Doc, value: Any, path: YamlPath) -> dict[str, Any]:
    spec = doc.mapping(value, path, SEARCH_KEYS)
    out: dict[str, Any] = {}
    for key, v in spec.items():
        here = (*path, key)
        if key == "strategy":
            out[key] = doc.string(v, here, STRATEGIES)
        elif key == "builder":
            out[key] = doc.string(v, here, BUILDERS)
        elif key == "semantics":
            out[key] = doc.string(v, here, tuple(SEMANTICS))
        elif key == "time_limit":
            out[key] = doc.number(v, here, positive=True)
        elif key == "population":
            out[key] = doc.integer(v, here, 2)  # NSGA-II needs two parents
        elif key == "stall":
            out[key] = doc.integer(v, here, 0)
        elif key == "local_search":
            out[key] = doc.boolean(v, here)
        else:
            out[key] = doc.integer(v, here, 1)
    return out


def _limits(doc: _Doc, value: Any, path: YamlPath) -> dict[str, Any]:
    spec = doc.mapping(value, path, LIMIT_KEYS)
    out: dict[str, Any] = {}
    if "time" in spec:
        out["time"] = doc.number(spec["time"], (*path, "time"), positive=True)
    if "memory" in spec:
        here = (*path, "memory")
        memory = out["memory"] = doc.integer(spec["memory"], here, 1)
        floor = doc.memory_floor_mb
        if floor is not None and memory <= floor:
            # RLIMIT_AS caps the address space, and the variant's process starts with this much
            raise doc.error(
                f"{_label(here)} {memory} MiB is not above the {floor} MiB of address space a "
                "variant's process starts with; give more (or leave the limit out)",
                here,
            )
    return out


def _seeds(doc: _Doc, spec: Mapping[str, Any], where: YamlPath) -> tuple[int, ...]:
    if "seeds" in spec and "repeats" in spec:
        raise doc.error(
            f"give either 'seeds' or 'repeats' {'in ' if where else 'at '}{_label(where)}, "
            "not both",
            (*where, "repeats"),
            key=True,
        )
    if "seeds" in spec:
        return doc.integers(
            spec["seeds"], (*where, "seeds"), 0, " (numpy's seeds, as kanoa solve --seed)", MAX_SEED
        )
    if "repeats" in spec:
        repeats = doc.integer(spec["repeats"], (*where, "repeats"), 1)
        if repeats > MAX_REPEATS:
            raise doc.error(
                f"{_name((*where, 'repeats'))} must be at most {MAX_REPEATS}, not {repeats}",
                (*where, "repeats"),
            )
        return tuple(range(1, repeats + 1))
    return ()


def _constraints(doc: _Doc, value: Any, path: YamlPath, problem: Problem) -> dict[str, Any]:
    spec = doc.mapping(value, path, CONSTRAINT_KEYS)
    out: dict[str, Any] = {}
    for key, v in spec.items():
        here = (*path, key)
        if key == "time_available":
            out[key] = doc.integer(v, here, 1)
        elif key == "max_idle":
            out[key] = None if v is None else doc.integer(v, here, 0)
        elif key == "min_success":
            out[key] = None if v is None else doc.number(v, here, at_most=1.0)
        elif key == "all_deployed":
            out[key] = doc.boolean(v, here)
        else:
            needed = doc.mapping(v, here, [t.name for t in problem.tasks])
            for task, n in needed.items():
                if not isinstance(problem.task[task], AtomicTask):
                    raise doc.error(
                        f"{task!r} is a compound task; robots_needed takes atomic task types",
                        (*here, task),
                        key=True,
                    )
                doc.integer(n, (*here, task), 1)
            out[key] = dict(needed)
    return out


def _axes(doc: _Doc, value: Any, path: YamlPath) -> Axes:
    spec = doc.mapping(value, path, AXIS_KEYS)
    axes: list[Axis] = []
    for kind in spec:
        if kind != "combine":
            axes.append(_axis(doc, kind, spec[kind], (*path, kind)))
    index = {a.kind: i for i, a in enumerate(axes)}
    combine = spec.get("combine", "product")
    here = (*path, "combine")
    if combine == "product":
        groups = [(i,) for i in range(len(axes))]
    elif combine == "zip":
        groups = [tuple(range(len(axes)))] if axes else []
    elif isinstance(combine, list):
        groups, listed = [], set()
        for g, group in enumerate(combine):
            members = group if isinstance(group, list) else [group]
            at: YamlPath = (*here, g)
            ids = []
            for m, member in enumerate(members):
                item = (*at, m) if isinstance(group, list) else at
                doc.string(member, item)
                if member not in index:
                    raise doc.error(
                        f"combine names {member!r}, which is not an axis here "
                        f"(axes: {', '.join(index) or 'none'})",
                        item,
                    )
                if member in listed:
                    raise doc.error(f"axis {member!r} is listed twice in combine", item)
                listed.add(member)
                ids.append(index[member])
            groups.append(tuple(ids))
        groups += [(i,) for i in range(len(axes)) if axes[i].kind not in listed]
    else:
        raise doc.wrong(here, combine, "'product', 'zip' or a list of axis groups")
    for group in groups:
        lengths = {axes[i].kind: len(axes[i].values) for i in group}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise doc.error(f"zipped axes need the same number of values: {shown}", here)
    return Axes(tuple(axes), tuple(groups))


def _axis(doc: _Doc, kind: str, value: Any, path: YamlPath) -> Axis:
    options: dict[str, Any] = {}
    if kind == "tasks":
        spec = doc.mapping(value, path, ("replicate", "at", "mission"), required=("replicate",))
        key = "replicate"
        values = doc.integers(
            spec[key], (*path, key), 1, " (0 would empty the mission; 1 keeps it as it is)"
        )
        options["at"] = doc.string(spec.get("at", "existing"), (*path, "at"), _TASK_AT)
        if "mission" in spec:
            options["mission"] = doc.names(spec["mission"], (*path, "mission"), "mission tasks")
    elif kind == "robots":
        spec = doc.mapping(value, path, ("clone", "times", "at"), required=("times",))
        key = "times"
        values = doc.integers(
            spec[key], (*path, key), 1, " (0 would leave no robot; 1 keeps the robots as they are)"
        )
        if "clone" in spec:
            options["clone"] = doc.names(spec["clone"], (*path, "clone"), "robot names")
        at = spec.get("at", "existing")
        if isinstance(at, list):
            options["at"] = doc.names(at, (*path, "at"), "location names")
        else:
            options["at"] = doc.string(at, (*path, "at"), _TASK_AT)
    elif kind in ("time_available", "max_idle"):
        key = ""
        values = doc.integers(value, path, 1 if kind == "time_available" else 0)
    else:  # robots_needed, chain_depth: a list of values, or a mapping naming what they apply to
        target = "tasks" if kind == "robots_needed" else "mission"
        if isinstance(value, dict):
            spec = doc.mapping(value, path, (target, "values"), required=("values",))
            key = "values"
            values = doc.integers(spec[key], (*path, key), 1)
            if target in spec:
                options[target] = doc.names(spec[target], (*path, target), f"{target} names")
        else:
            key = ""
            values = doc.integers(value, path, 1)
    at_values: YamlPath = (*path, key) if key else path
    return Axis(kind, values, options, path, tuple((*at_values, i) for i in range(len(values))))


_TASK_AT = ("existing", "generated")


# ---- expansion


def _expand_spec(doc: _Doc, sweep: Sweep, spec: VariantSpec) -> list[Variant]:
    base = sweep.problems[spec.problem_path]
    start = _subset(doc, base, spec)
    start = set_constraints(start, spec.constraints)
    limits = dict(spec.limits)
    out: list[Variant] = []
    for combo in _combinations(spec.axes):
        edit = Edit.of(start, base)
        chosen = {axis.kind: (axis, k) for axis, k in combo}
        axis_params: dict[str, Any] = {}
        for kind in _APPLY_ORDER:
            if kind in chosen:
                axis, k = chosen[kind]
                edit, axis_params[kind] = _apply_axis(doc, spec, edit, axis, k)
        tags = [f"{_TAG[a.kind]}{a.values[k]}" for a, k in sorted(combo, key=_file_order(spec))]
        name = "-".join([spec.name, *tags])
        problem = _finish(doc, spec, edit.finish(name), combo)
        search = _resolved_search(base, spec.search, problem)
        edits: dict[str, Any] = {}
        if spec.mission is not None:
            edits["mission"] = list(spec.mission)
        if spec.robots is not None:
            edits["robots"] = list(spec.robots)
        if spec.constraints:
            edits["constraints"] = dict(spec.constraints)
        for seed in spec.seeds:
            params = {
                "variant": spec.name,
                "problem": spec.problem_file,
                "problem_sha256": sweep.problem_sha256[spec.problem_path],
                "edits": edits,
                "axes": {k: axis_params[k] for k in axis_params},
                "search": {k: v for k, v in search.items() if k != "jobs"},
                "seed": seed,
                "limits": limits,
            }
            if spec.reference is not None:
                params["reference"] = (
                    spec.reference
                    if spec.reference in REFERENCE_KINDS
                    else hashlib.sha256(Path(spec.reference).read_bytes()).hexdigest()
                )
            settings = settings_of(search, seed)
            out.append(
                Variant(
                    name=f"{name}-s{seed}",
                    problem=problem,
                    params=json.loads(json.dumps(params)),  # plain JSON types, a private copy
                    seed=seed,
                    settings=settings,
                    semantics=search["semantics"],
                    time_limit=limits.get("time"),
                    memory_limit_mb=limits.get("memory"),
                    problem_file=spec.problem_path,
                    description=spec.description,
                    reference=spec.reference,
                )
            )
    return out


def _file_order(spec: VariantSpec) -> Any:
    order = {a.kind: i for i, a in enumerate(spec.axes.axes)}
    return lambda pair: order[pair[0].kind]


def _combinations(axes: Axes) -> list[tuple[tuple[Axis, int], ...]]:
    steps = [
        [tuple((axes.axes[i], k) for i in group) for k in range(len(axes.axes[group[0]].values))]
        for group in axes.groups
    ]
    return [sum(choice, ()) for choice in itertools.product(*steps)]


def _resolved_search(base: Problem, search: Mapping[str, Any], problem: Problem) -> dict[str, Any]:
    """Every search setting of a variant; population and generations, when the sweep does
    not give them, as `kanoa solve` sizes them for the variant's problem."""
    c = base.constraints
    if "population" in search and "generations" in search:
        sized = (search["population"], search["generations"])
    else:
        sized = sized_settings(problem, expand_mission(problem))
    return {
        "strategy": search.get("strategy", "direct"),
        "population": search.get("population", c.population or sized[0]),
        "generations": search.get("generations", sized[1]),
        "semantics": search.get("semantics", "kanoa"),
        "allocations": search.get("allocations", c.allocations or _DEFAULT_ALLOCATIONS),
        "orders": search.get("orders", 10),
        "stall": search.get("stall", Settings().stall),
        "local_search": search.get("local_search", Settings().local_search),
        "time_limit": search.get("time_limit"),
        "jobs": search.get("jobs", 1),  # sweeps run variants side by side
        "builder": search.get("builder", "explicit"),
    }


def _subset(doc: _Doc, base: Problem, spec: VariantSpec) -> Problem:
    if spec.mission is None and spec.robots is None:
        return base
    return sub_problem(base, spec.mission, spec.robots)


def _known(
    doc: _Doc,
    names: Sequence[str],
    known: Sequence[str],
    path: YamlPath,
    kind: str,
    spec: VariantSpec,
) -> None:
    for i, n in enumerate(names):
        if n not in known:
            raise doc.error(
                f"unknown {kind} {n!r} in {_label(path)} for variant {spec.name!r} "
                f"(its {kind}s: {', '.join(known)})",
                (*path, i),
            )


def _apply_axis(doc: _Doc, spec: VariantSpec, edit: Edit, axis: Axis, k: int) -> tuple[Edit, Any]:
    """Apply value k of the axis to the problem being edited; return the edit and the value
    as it goes into the params."""
    value = axis.values[k]
    where = axis.value_paths[k]
    p = edit.problem
    try:
        if axis.kind in ("time_available", "max_idle"):
            return edit.with_problem(set_constraints(p, {axis.kind: value})), value
        if axis.kind == "chain_depth":
            names = axis.options.get("mission") or tuple(m.name for m in p.mission)
            mission = [m.name for m in p.mission]
            _known(doc, names, mission, (*axis.path, "mission"), "mission task", spec)
            return edit.with_problem(chain(p, names, value)), {
                "mission": list(names),
                "depth": value,
            }
        if axis.kind == "robots_needed":
            types = _joint_types(doc, spec, p, axis, k)
            return edit.with_problem(set_robots_needed(p, dict.fromkeys(types, value))), {
                "tasks": list(types),
                "value": value,
            }
        at = axis.options["at"]
        if at == "generated" and p.constraints.areas:
            raise doc.error(
                "at: generated cannot be combined with work areas (the problem has "
                f"{len(p.constraints.areas)}); use at: existing",
                (*axis.path, "at"),
            )
        if axis.kind == "tasks":
            names = axis.options.get("mission") or tuple(m.name for m in p.mission)
            mission = [m.name for m in p.mission]
            _known(doc, names, mission, (*axis.path, "mission"), "mission task", spec)
            params = {"mission": list(names), "replicate": value, "at": at}
            return edit.replicate(names, value, at), params
        templates = axis.options.get("clone") or tuple(r.name for r in p.robots)
        _known(doc, templates, [r.name for r in p.robots], (*axis.path, "clone"), "robot", spec)
        if isinstance(at, tuple):
            _known(doc, at, [x.name for x in p.locations], (*axis.path, "at"), "location", spec)
        params = {
            "clone": list(templates),
            "times": value,
            "at": list(at) if isinstance(at, tuple) else at,
        }
        return edit.clone(templates, value, at), params
    except TransformError as e:
        raise doc.error(f"{axis.kind}: {e}", where) from None


def _joint_types(doc: _Doc, spec: VariantSpec, p: Problem, axis: Axis, k: int) -> tuple[str, ...]:
    """The task types a robots_needed axis sets: those named, else the mission's joint ones;
    each must have as many capable robots as the value."""
    value = axis.values[k]
    types = axis.options.get("tasks")
    if types is None:
        used = dict.fromkeys(leaf for m in p.mission for leaf in p.leaf_types(m.task))
        types = tuple(t for t in used if p.task[t].robots_needed > 1)  # type: ignore[union-attr]
        if not types:
            raise doc.error(
                f"robots_needed: the mission of variant {spec.name!r} has no joint task "
                "type; name the types with {tasks: [...], values: [...]}",
                axis.path,
            )
    else:
        atomic = [t.name for t in p.tasks if isinstance(t, AtomicTask)]
        _known(doc, types, atomic, (*axis.path, "tasks"), "atomic task type", spec)
    for t in types:
        capable = p.capable_robots(t)
        if value > len(capable):
            raise doc.error(
                f"robots_needed {value} for {t!r} in variant {spec.name!r} is more than "
                f"the {len(capable)} robots that can do it ({', '.join(capable)})",
                axis.value_paths[k],
            )
    return tuple(types)


def _finish(
    doc: _Doc, spec: VariantSpec, problem: Problem, combo: Iterable[tuple[Axis, int]]
) -> Problem:
    """The edited problem, checked: every mission leaf has enough capable robots, and the
    problem validates; a defect is reported at the sweep key likeliest to have made it."""
    name = problem.name
    blame = _blame(spec, combo)
    for leaf, needed, capable in _capacity(problem):
        if not capable:
            raise doc.error(
                f"variant {name!r}: no robot can do {leaf!r} (robots: "
                f"{', '.join(r.name for r in problem.robots)})",
                blame["robots"],
            )
        if needed > len(capable):
            raise doc.error(
                f"variant {name!r}: {leaf!r} needs {needed} robots but only {len(capable)} can "
                f"do it ({', '.join(capable)})",
                blame["needed"],
            )
    try:
        validate(problem)
    except ProblemError as e:
        raise doc.error(f"variant {name!r}: {e}", blame["other"]) from None
    return problem


def _capacity(problem: Problem) -> list[tuple[str, int, tuple[str, ...]]]:
    leaves = dict.fromkeys(leaf for m in problem.mission for leaf in problem.leaf_types(m.task))
    out = []
    for leaf in leaves:
        task = problem.task[leaf]
        assert isinstance(task, AtomicTask)
        out.append((leaf, task.robots_needed, problem.capable_robots(leaf)))
    return out


def _blame(spec: VariantSpec, combo: Iterable[tuple[Axis, int]]) -> dict[str, YamlPath]:
    """The file position an error of the edited problem is reported at: the likeliest cause."""
    chosen = {axis.kind: (axis, k) for axis, k in combo}
    entry = (*spec.path, "name") if spec.path else ("problem",)
    robots = (*spec.path, "robots") if spec.robots is not None else entry
    needed: YamlPath = robots
    if "robots_needed" in spec.constraints:
        needed = (*spec.path, "constraints", "robots_needed")
    if "robots_needed" in chosen:
        axis, k = chosen["robots_needed"]
        needed = axis.value_paths[k]
    other = entry
    for kind in ("tasks", "robots", "chain_depth"):
        if kind in chosen:
            axis, k = chosen[kind]
            other = axis.value_paths[k]
    return {"robots": robots, "needed": needed, "other": other}


__all__ = [
    "Axes",
    "Axis",
    "Sweep",
    "Variant",
    "VariantSpec",
    "dry_run_table",
    "expand",
    "load_sweep",
    "process_address_space_mb",
    "settings_of",
]
