"""Expansion of a sweep into its variants: the subsets, constraint edits and axis values of
each entry applied with kanoa/model/transform.py, each combination validated, then one variant per
seed."""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from kanoa.language import validate
from kanoa.mdp import DEFAULT_BUILDER
from kanoa.model import (
    AtomicTask,
    Edit,
    PlaceError,
    Problem,
    ProblemError,
    TransformError,
    chain,
    expand_mission,
    set_constraints,
    set_retries,
    set_robots_needed,
    set_window_widths,
)
from kanoa.pipeline import REFERENCE_KINDS, Event
from kanoa.schedule import check_supported, semantics_named, sub_problem
from kanoa.search import Settings, sized_settings
from runner.sweep.doc import SweepDoc, path_label
from runner.sweep.model import (
    Axes,
    Axis,
    Sweep,
    Variant,
    VariantSpec,
    YamlPath,
)

# Axes apply in this order whatever their order in the file: chains before copies (copies carry
# the chain), clones before robots_needed (the count of capable robots includes clones).
# Windows are widened after the copies, which carry their originals' windows.
_APPLY_ORDER = (
    "chain_depth",
    "tasks",
    "window_width",
    "robots",
    "retries",
    "robots_needed",
    "time_available",
    "max_idle",
)
_TAG = {
    "tasks": "tasks",
    "robots": "robots",
    "time_available": "t",
    "max_idle": "idle",
    "robots_needed": "need",
    "chain_depth": "depth",
    "window_width": "window",
    "retries": "retry",
}
_DEFAULT_ALLOCATIONS = 30  # pool: allocations drawn when neither sweep nor problem says


MAX_NAME = 200  # characters of a variant's name, with its axis tags and seed


def expand(sweep: Sweep) -> list[Variant]:
    """Every run of the sweep, in order: variants, axis combinations, seeds."""
    doc = SweepDoc(sweep.file, sweep.positions)
    variants: list[Variant] = []
    seen: dict[str, YamlPath] = {}
    for spec in sweep.specs:
        for v in _expand_spec(doc, sweep, spec):
            if len(v.name) > MAX_NAME:  # NAME-sN.mcap.partial must fit a file name (255 bytes)
                raise doc.error(
                    f"variant name {v.name[:40]!r}... is {len(v.name)} characters long: at most "
                    f"{MAX_NAME} fit in its recording's file name",
                    (*spec.path, "name"),
                )
            if v.name in seen:
                raise doc.error(
                    f"variant name {v.name!r} is not unique "
                    f"(also made by {path_label(seen[v.name]) if seen[v.name] else 'the sweep'})",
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
        search_seconds=search["time_limit"],
        allocations=search["allocations"],
        orders=search["orders"],
        jobs=search.get("jobs", 1),
        stall=search["stall"],
        # recordings made before the memetic step have no "local_search": they had none
        local_search=search.get("local_search", False),
        # recordings made before the explicit builder have no "builder": theirs was PRISM
        builder=search.get("builder", "prism"),
    )


# ---- expansion


def _expand_spec(doc: SweepDoc, sweep: Sweep, spec: VariantSpec) -> list[Variant]:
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
        if spec.events is not None:
            _check_events(doc, spec, problem, search["semantics"])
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
            if spec.events is not None:
                params["events"] = dict(spec.events)
            if spec.reference is not None:
                params["reference"] = (
                    spec.reference
                    if spec.reference in REFERENCE_KINDS
                    else hashlib.sha256(Path(spec.reference).read_bytes()).hexdigest()
                )
            settings = settings_of(search, seed)
            check_supported(problem, semantics_named(search["semantics"]))
            out.append(
                Variant(
                    name=f"{name}-s{seed}",
                    problem=problem,
                    params=json.loads(json.dumps(params)),  # plain JSON types, a private copy
                    seed=seed,
                    settings=settings,
                    semantics=search["semantics"],
                    process_seconds=limits.get("time"),
                    memory_limit_mb=limits.get("memory"),
                    problem_file=spec.problem_path,
                    description=spec.description,
                    reference=spec.reference,
                )
            )
    return out


def _check_events(doc: SweepDoc, spec: VariantSpec, problem: Problem, semantics: str) -> None:
    """The events name robots and instances of the variant's problem (their times and steps
    are checked against the plan they happen to, once it is found)."""
    assert spec.events is not None
    events = [Event.from_json(e) for e in spec.events["events"]]
    if semantics != "kanoa":
        raise doc.error(
            f"events are replanned under the kanoa semantics, not {semantics}",
            (*spec.path, "events"),
        )
    robots = [r.name for r in problem.robots]
    instances = {i.id for i in expand_mission(problem).instances}
    broken: set[str] = set()
    for e, where in zip(events, spec.event_paths, strict=True):
        if e.robot not in robots:
            raise doc.error(
                f"unknown robot {e.robot!r} in an event of variant {spec.name!r} "
                f"(its robots: {', '.join(robots)})",
                (*where, "robot"),
            )
        if e.instance is not None and e.instance not in instances:
            raise doc.error(
                f"unknown instance {e.instance!r} in an event of variant {spec.name!r} "
                f"(instances look like {min(instances)})",
                (*where, "instance"),
            )
        if e.kind == "broken":
            if e.robot in broken:
                raise doc.error(f"robot {e.robot!r} breaks twice", (*where, "robot"))
            broken.add(e.robot)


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
        "builder": search.get("builder", DEFAULT_BUILDER),
        # only when asked: the parameters (and resume keys) of every other variant stay
        **({"relax": search["relax"]} if search.get("relax") else {}),
        **({"bound": search["bound"]} if search.get("bound") else {}),
        **{k: search[k] for k in ("max_candidates", "roadmap_seed") if k in search},
    }


def _subset(doc: SweepDoc, base: Problem, spec: VariantSpec) -> Problem:
    if spec.mission is None and spec.robots is None:
        return base
    return sub_problem(base, spec.mission, spec.robots)


def _known(
    doc: SweepDoc,
    names: Sequence[str],
    known: Sequence[str],
    path: YamlPath,
    kind: str,
    spec: VariantSpec,
) -> None:
    for i, n in enumerate(names):
        if n not in known:
            raise doc.error(
                f"unknown {kind} {n!r} in {path_label(path)} for variant {spec.name!r} "
                f"(its {kind}s: {', '.join(known)})",
                (*path, i),
            )


def _apply_axis(
    doc: SweepDoc, spec: VariantSpec, edit: Edit, axis: Axis, k: int
) -> tuple[Edit, Any]:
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
        if axis.kind == "window_width":
            names = axis.options.get("mission")
            if names is not None:
                mission = [m.name for m in p.mission]
                _known(doc, names, mission, (*axis.path, "mission"), "mission task", spec)
            widened = set_window_widths(p, names, value)
            return edit.with_problem(widened), {
                "mission": None if names is None else list(names),
                "width": value,
            }
        if axis.kind == "retries":
            tasks = axis.options.get("tasks")
            return edit.with_problem(set_retries(p, tasks, value)), {
                "tasks": None if tasks is None else list(tasks),
                "count": value,
            }
        if axis.kind == "robots_needed":
            types = _joint_types(doc, spec, p, axis, k)
            return edit.with_problem(set_robots_needed(p, dict.fromkeys(types, value))), {
                "tasks": list(types),
                "value": value,
            }
        at = axis.options["at"]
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
    except PlaceError as e:  # the axis's `at`, whichever value
        raise doc.error(str(e), (*axis.path, "at")) from None
    except TransformError as e:
        raise doc.error(f"{axis.kind}: {e}", where) from None


def _joint_types(
    doc: SweepDoc, spec: VariantSpec, p: Problem, axis: Axis, k: int
) -> tuple[str, ...]:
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
    doc: SweepDoc, spec: VariantSpec, problem: Problem, combo: Iterable[tuple[Axis, int]]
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
