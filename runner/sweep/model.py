"""What a sweep file describes: the sweep, its variant entries and axes, and the expanded
variants that run (with the keys and limits of each)."""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

from kanoa.exact import DEFAULT_MAX_CANDIDATES
from kanoa.mdp import address_space
from kanoa.model import Pos, Problem, expand_mission
from kanoa.pipeline import SolveSettings
from kanoa.search import Settings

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
    "events",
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
    "events",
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
    "relax",
    "bound",
    "max_candidates",
    "roadmap_seed",
)
LIMIT_KEYS = ("time", "memory")
CONSTRAINT_KEYS = ("time_available", "max_idle", "robots_needed", "all_deployed", "min_success")
AXES = (
    "tasks",
    "robots",
    "time_available",
    "max_idle",
    "robots_needed",
    "chain_depth",
    "window_width",
    "retries",
)
AXIS_KEYS = ("combine", *AXES)
# the names of sweeps, problems and variants, which name files and folders
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*\Z")
# numpy's generators (pymoo's search) take seeds in 0..2**32-1 only, as `kanoa solve --seed`.
MAX_SEED = 2**32 - 1
# `repeats: n` makes n runs of every combination; more than this is a typo, not a sweep, and
# would expand millions of variants before any work starts.
MAX_REPEATS = 1000


# ---- the public model


@dataclass(frozen=True)
class Variant:
    """One run of a sweep: a validated problem, its search settings, seed and limits."""

    name: str
    problem: Problem
    params: Mapping[str, Any] = field(hash=False)
    seed: int
    settings: Settings = field(hash=False)
    semantics: str
    process_seconds: float | None  # the variant's process (limits: time)
    memory_limit_mb: int | None
    problem_file: str  # the base problem file as opened
    description: str | None = field(default=None, compare=False)
    # the front the result is scored against: "exact" (enumerated first), "best-known" (every
    # front recorded for the problem, runner/files/best_known.py), "exact-or-best-known",
    # "certified" (the exact strategy first, kanoa/exact/certified.py) or a file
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

    @property
    def solve_settings(self) -> SolveSettings:
        """What kanoa.solve is asked, as `kanoa solve` would be with the same settings."""
        search = self.params["search"]
        relax = search.get("relax")  # true (or constraints) or drop-critical when given
        how = "drop-critical" if relax == "drop-critical" else "constraints"
        return SolveSettings(
            search=replace(self.settings, jobs=1),  # the sweep's workers are the parallelism
            semantics=self.semantics,
            roadmap_seed=search.get("roadmap_seed", 1),
            max_candidates=search.get("max_candidates", DEFAULT_MAX_CANDIDATES),
            relax=how if relax else None,
            bound_seconds=search.get("bound"),
            reference=self.reference,
        )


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
    # `events:` (spec §10): {"point": k, "events": [...]} as in /run's params, and where each
    # event stands in the sweep file (for errors found against the variant's problem)
    events: Mapping[str, Any] | None = field(default=None, hash=False)
    event_paths: tuple[YamlPath, ...] = ()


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


def process_address_space_mb() -> int:
    """This process's address space in MiB, 0 when unknown (not Linux). A variant's process is
    forked from a process like this one, so its RLIMIT_AS memory limit must be above this."""
    return address_space() >> 20
