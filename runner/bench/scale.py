"""`make bench`, search as missions grow: the direct search at its default settings (sized from
the mission, kanoa.search.settings.sized_settings) against fronts that are known.

- hospital copies (kanoa/model/copies.py): exact front K + 1 points by formula;
- copies of the lab mission (sweeps/problems/lab.mydsl, a 10-point front): exact front from the
  exhaustive strategy, which combines the copies' fronts;
The floors of sweeps/large.yaml, against the best-known fronts committed beside them, are
measured by running that sweep (`kanoa sweep sweeps/large.yaml`, then `kanoa report`).

And the memetic step (kanoa/search/local/improve.py) on and off, on the same problem and seed; and
independent parts searched together (then recombined) or each apart.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from rich.table import Table

from kanoa.exact import exact_front
from kanoa.language import parse_file
from kanoa.model import Problem, disjoint_copies, distances, expand_mission, needed_pairs
from kanoa.pareto import Point, combine, part_front, quality
from kanoa.schedule import KANOA, independent_parts, part_problem
from kanoa.search import Settings, search, sized_settings
from runner.bench.targets import PROBLEMS, ROOT

LARGE = ROOT / "sweeps" / "large"
SEEDS = (1, 2, 3)


def _read_front(path: Path) -> list[Point]:
    lines = [x for x in path.read_text().splitlines() if x and not x.startswith("#")][1:]
    return [tuple(float(v) for v in x.split(",")[:3]) for x in lines]  # type: ignore[misc]


def _setup(p: Problem) -> tuple[Any, Any]:
    m = expand_mission(p)
    return m, distances(p, needed_pairs(p, m.sites))


def _default_search(p: Problem, m: Any, d: Any, seed: int, **kw: Any) -> tuple[Any, float]:
    population, generations = sized_settings(p, m)
    settings = Settings(seed=seed, population=population, generations=generations, **kw)
    start = time.perf_counter()
    result = search(p, m, d, KANOA, settings)
    return result, time.perf_counter() - start


def growing_missions() -> Table:
    hospital = parse_file(PROBLEMS / "hospital.mydsl")
    lab = parse_file(PROBLEMS / "lab.mydsl")
    cases: list[tuple[str, Problem, str, list[Point] | None]] = []
    for k in (2, 4, 8):
        exact = [(1 - 0.581557114**k, float(k + j), float(57 * k - j)) for j in range(k + 1)]
        cases.append((f"hospital x{k}", disjoint_copies(hospital, k), "exact", exact))
    for k in (2, 4):
        cases.append((f"lab x{k}", disjoint_copies(lab, k), "exact", None))
    t = Table(
        title="Search as missions grow: disjoint copies at default settings, seeds 1-3, "
        "against their exact fronts",
        title_justify="left",
    )
    for col in (
        "problem",
        "robots/instances",
        "reference",
        "exact points per seed",
        "hypervolume ratio per seed",
        "search per seed",
    ):
        t.add_column(col, justify="left" if col in ("problem", "reference") else "right")
    for name, p, kind, reference in cases:
        m, d = _setup(p)
        if reference is None:  # exhaustive over the copies: parts combined exactly
            reference = [pt.vector for pt in exact_front(p, m, d, KANOA).points]
        ratios, exact, seconds = [], [], []
        for seed in SEEDS:
            r, s = _default_search(p, m, d, seed)
            q = quality([c.vector for c in r.front], reference)
            ratios.append(q.hypervolume_ratio)
            exact.append(q.exact_points)
            seconds.append(s)
        t.add_row(
            name,
            f"{len(p.robots)}/{len(m.instances)}",
            f"{kind}, {len(reference)} points",
            " ".join(f"{n}" for n in exact),
            " ".join(f"{x:.3f}" for x in ratios),
            " ".join(f"{x:.0f} s" for x in seconds),
        )
    return t


def memetic_step() -> Table:
    """The same search with and without the memetic step, against the same reference."""
    t = Table(
        title="The memetic step (kanoa/search/local/improve.py): default settings, seed 1, "
        "with and without",
        title_justify="left",
    )
    for col in ("problem", "reference", "with: ratio, points, time", "without", "ratio of ratios"):
        t.add_column(col, justify="left" if col == "problem" else "right")
    lab4 = disjoint_copies(parse_file(PROBLEMS / "lab.mydsl"), 4)
    floor = parse_file(LARGE / "floor24.mydsl")
    for name, p in (("lab x4", lab4), ("floor24", floor)):
        m, d = _setup(p)
        if name == "floor24":
            reference = _read_front(LARGE / "floor24-front.csv")
        else:
            reference = [pt.vector for pt in exact_front(p, m, d, KANOA).points]
        cells = []
        ratios = []
        for local in (True, False):
            r, s = _default_search(p, m, d, 1, local_search=local)
            q = quality([c.vector for c in r.front], reference)
            ratios.append(q.hypervolume_ratio)
            cells.append(f"{q.hypervolume_ratio:.3f}, {q.exact_points}, {s:.0f} s")
        ratio = f"{ratios[0] / ratios[1]:.2f}x" if ratios[1] else "-"  # no ratio of nothing
        t.add_row(name, f"{len(reference)} points", *cells, ratio)
    return t


def parts_together() -> Table:
    """Independent parts searched together (one search over the whole mission, whose plans
    are then recombined part by part: kanoa.search.nsga.recombine_parts) against each part searched
    apart at its own sized settings, on hospital x16 (32 parts), seed 1."""
    t = Table(
        title="Independent parts: searched together and recombined, or each apart "
        "(hospital x16, 32 parts, seed 1, default settings)",
        title_justify="left",
    )
    for col in ("how", "front points (exact: 17)", "time", "ratio"):
        t.add_column(col, justify="left" if col == "how" else "right")
    p = disjoint_copies(parse_file(PROBLEMS / "hospital.mydsl"), 16)
    m, d = _setup(p)
    together, seconds = _default_search(p, m, d, 1)
    start = time.perf_counter()
    fronts = []
    for part in independent_parts(p, m):
        if part.instances:
            sp = part_problem(p, part)
            sm, sd = _setup(sp)
            r, _ = _default_search(sp, sm, sd, 1)
            # kanoa.pareto.combination's points: (success, idle, travel, sources)
            fronts.append([(1 - v[0], v[1], v[2], ()) for v in _vectors(r.front)])
    combined = combine([part_front(f) for f in fronts])
    apart = time.perf_counter() - start
    t.add_row("together, recombined", str(len(together.front)), f"{seconds:.1f} s", "1.00x")
    t.add_row("apart, combined", str(len(combined)), f"{apart:.1f} s", f"{apart / seconds:.2f}x")
    return t


def _vectors(front: Any) -> list[tuple[float, float, float]]:
    return [c.vector for c in front if c.vector is not None]
