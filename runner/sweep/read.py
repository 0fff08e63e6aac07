"""Reading a sweep file into a Sweep: every key checked, every defect one line at its
position."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from kanoa.language import parse_file
from kanoa.mdp import BUILDERS
from kanoa.model import AtomicTask, Pos, Problem, ProblemError
from kanoa.pipeline import REFERENCE_KINDS, RELAXATIONS
from kanoa.schedule import SEMANTICS
from kanoa.search import STRATEGIES
from runner.files.events import EVENT_KEYS, event_of, read_events
from runner.files.fronts import read_front
from runner.files.yaml_file import read_yaml
from runner.sweep.doc import SweepDoc, path_label, value_name, yaml_positions
from runner.sweep.expand import expand
from runner.sweep.model import (
    AXIS_KEYS,
    CONSTRAINT_KEYS,
    LIMIT_KEYS,
    MAX_REPEATS,
    MAX_SEED,
    SAFE_NAME,
    SEARCH_KEYS,
    TOP_KEYS,
    VARIANT_KEYS,
    Axes,
    Axis,
    Sweep,
    VariantSpec,
    YamlPath,
)


def load_sweep(path: str | Path, *, memory_floor_mb: int | None = None) -> Sweep:
    """Read a sweep file and its problems; raise the first defect as one ProblemError.

    Every variant is expanded and validated here, so a bad sweep fails before any work starts.
    `memory_floor_mb`: the address space (MiB) a variant's process has when it starts (see
    `process_address_space_mb`); a `memory` limit not above it could never be met.
    """
    file = str(path)
    data, root = read_yaml(path, "sweep file")
    doc = SweepDoc(
        file, yaml_positions(root, file) if root is not None else {(): (None, Pos(1, 1, ""))}
    )
    doc.memory_floor_mb = memory_floor_mb or None
    sweep = _read_sweep(doc, data, Path(path))
    expand(sweep)
    return sweep


# ---- reading the file


def _read_sweep(doc: SweepDoc, data: Any, path: Path) -> Sweep:
    if data is None:
        raise doc.error("empty sweep file: expected a mapping with at least 'problem'", ())
    top = doc.mapping(data, (), TOP_KEYS)
    name = doc.safe_name(top["name"], ("name",)) if "name" in top else path.stem
    if not SAFE_NAME.match(name):
        raise doc.error(f"sweep name {name!r} (from the file name) is not filesystem-safe", ())
    description = doc.string(top["description"], ("description",)) if "description" in top else None
    search = _search(doc, top.get("search", {}), ("search",)) if "search" in top else {}
    seeds = _seeds(doc, top, ()) or (1,)
    limits = _limits(doc, top["limits"], ("limits",)) if "limits" in top else {}
    axes = _axes(doc, top["axes"], ("axes",)) if "axes" in top else Axes()
    reference = _reference(doc, top, (), path.parent)
    events = _events(doc, top["events"], ("events",), path.parent) if "events" in top else None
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
                    f"missing key 'problem' in {path_label(where)} (and no sweep-level 'problem')",
                    where,
                )
            made = _variant_spec(
                doc, spec, where, written, opened, problems[opened], search, seeds, limits, axes
            )
            own = _reference(doc, spec, where, path.parent) if "reference" in spec else reference
            at = (*where, "reference") if "reference" in spec else ("reference",)
            happen = (
                _events(doc, spec["events"], (*where, "events"), path.parent)
                if "events" in spec
                else events
            )
            made = replace(made, reference=own)
            if happen is not None:
                made = replace(made, events=happen[0], event_paths=happen[1])
            specs.append(_one_problem(doc, made, at))
    else:
        if default_problem is None:
            raise doc.error("missing key 'problem' (the base problem file)", ())
        written, opened = default_problem
        problem = problems[opened]
        if not SAFE_NAME.match(problem.name):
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
                events=events[0] if events else None,
                event_paths=events[1] if events else (),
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
    doc: SweepDoc,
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
    doc: SweepDoc,
    value: Any,
    path: YamlPath,
    known: Sequence[str],
    kind: str,
    problem: Problem,
    empty: str,
) -> tuple[str, ...]:
    if isinstance(value, list) and not value:
        raise doc.error(f"{value_name(path)}: an empty list {empty}", path)
    names = doc.names(value, path, f"{kind} names")
    for i, n in enumerate(names):
        if n not in known:
            raise doc.error(
                f"unknown {kind} {n!r} in {path_label(path)} "
                f"({kind}s of {Path(problem.file).name}: {', '.join(known)})",
                (*path, i),
            )
    return names


def _reference(doc: SweepDoc, spec: Mapping[str, Any], where: YamlPath, folder: Path) -> str | None:
    """`reference: exact` (the front enumerated before the search, kanoa/exact/exhaustive.py),
    `best-known` (every front recorded for the same problem, runner/files/best_known.py),
    `exact-or-best-known` (exact where the enumeration is within its limit, else best-known:
    for families whose small members can be enumerated), `certified` (the exact strategy's
    front first, kanoa/exact/certified.py, within the variant's search time limit or 300 s) or a
    front file relative to the sweep file (read here: its defects before any work)."""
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


def _events(
    doc: SweepDoc, value: Any, path: YamlPath, folder: Path
) -> tuple[dict[str, Any], tuple[YamlPath, ...]]:
    """`events:` (spec §10), what happens to the plan of front point `point` (0, the first,
    unless given) once the front is found: a list of events, an events file (relative to the
    sweep file, as `kanoa replan` reads it) or {point, events}. Returns the params' form and
    where each event stands."""
    point = 0
    if isinstance(value, dict):
        spec = doc.mapping(value, path, ("point", "events"), required=("events",))
        if "point" in spec:
            point = doc.integer(spec["point"], (*path, "point"), 0)
        value, path = spec["events"], (*path, "events")
    if isinstance(value, str):
        target = folder / value
        if not target.is_file():
            raise doc.error(f"events file {value!r} not found (looked for {target})", path)
        events, _ = read_events(str(target))  # its defects at its own lines
        paths: tuple[YamlPath, ...] = (path,) * len(events)
    else:
        items = doc.items(value, path, "events")
        events = []
        for i, item in enumerate(items):
            here = (*path, i)
            fields = doc.mapping(item, here, EVENT_KEYS)

            def fail(message: str, key: str | None, here: YamlPath = here) -> Exception:
                return doc.error(message, here if key is None else (*here, key))

            events.append(event_of(fields, fail))
        paths = tuple((*path, i) for i in range(len(events)))
    return {"point": point, "events": [e.to_json() for e in events]}, paths


def _one_problem(doc: SweepDoc, spec: VariantSpec, where: YamlPath) -> VariantSpec:
    """A reference front file fits one problem: not a variant that axes expand."""
    if spec.reference not in (None, *REFERENCE_KINDS) and spec.axes.axes:
        raise doc.error(
            "a reference front file fits one problem, not every combination of axes: "
            "give 'exact' or no axes",
            where,
        )
    return spec


def _search(doc: SweepDoc, value: Any, path: YamlPath) -> dict[str, Any]:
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
        elif key in ("time_limit", "bound"):  # bound: seconds (kanoa solve --bound)
            out[key] = doc.number(v, here, positive=True)
        elif key == "population":
            out[key] = doc.integer(v, here, 2)  # NSGA-II needs two parents
        elif key == "stall":
            out[key] = doc.integer(v, here, 0)
        elif key == "local_search":
            out[key] = doc.boolean(v, here)
        elif key == "relax":  # true, false, constraints or drop-critical (kanoa solve --relax)
            out[key] = v if v in RELAXATIONS else doc.boolean(v, here)
        elif key == "roadmap_seed":  # OMPL's: it ignores seed 0 and keeps 32 bits
            why = " (OMPL's seeds, as kanoa check --roadmap-seed)"
            out[key] = doc.integer(v, here, 1, why, MAX_SEED)
        else:
            out[key] = doc.integer(v, here, 1)
    return out


def _limits(doc: SweepDoc, value: Any, path: YamlPath) -> dict[str, Any]:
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
                f"{path_label(here)} {memory} MiB is not above the {floor} MiB of address space a "
                "variant's process starts with; give more (or leave the limit out)",
                here,
            )
    return out


def _seeds(doc: SweepDoc, spec: Mapping[str, Any], where: YamlPath) -> tuple[int, ...]:
    if "seeds" in spec and "repeats" in spec:
        raise doc.error(
            f"give either 'seeds' or 'repeats' {'in ' if where else 'at '}{path_label(where)}, "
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
                f"{value_name((*where, 'repeats'))} must be at most {MAX_REPEATS}, not {repeats}",
                (*where, "repeats"),
            )
        return tuple(range(1, repeats + 1))
    return ()


def _constraints(doc: SweepDoc, value: Any, path: YamlPath, problem: Problem) -> dict[str, Any]:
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


def _axes(doc: SweepDoc, value: Any, path: YamlPath) -> Axes:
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


def _axis(doc: SweepDoc, kind: str, value: Any, path: YamlPath) -> Axis:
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
    else:  # robots_needed, chain_depth, window_width: a list of values, or a mapping naming
        # what they apply to
        target = "tasks" if kind in ("robots_needed", "retries") else "mission"
        least = 0 if kind == "retries" else 1
        if isinstance(value, dict):
            spec = doc.mapping(value, path, (target, "values"), required=("values",))
            key = "values"
            values = doc.integers(spec[key], (*path, key), least)
            if target in spec:
                options[target] = doc.names(spec[target], (*path, target), f"{target} names")
        else:
            key = ""
            values = doc.integers(value, path, least)
    at_values: YamlPath = (*path, key) if key else path
    return Axis(kind, values, options, path, tuple((*at_values, i) for i in range(len(values))))


_TASK_AT = ("existing", "generated")
