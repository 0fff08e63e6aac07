"""The search on the hospital and on its copies: times to the exact front, per seed."""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from rich.table import Table

from kanoa.exact import CandidateBudget, PartEnumeration, exact_front
from kanoa.language import parse_file
from kanoa.mdp import BUILDERS, Cache, Limits
from kanoa.model import Problem, disjoint_copies, distances, expand_mission, needed_pairs
from kanoa.pareto import quality
from kanoa.schedule import KANOA, sub_problem
from kanoa.search import Settings, search
from runner.bench.targets import PROBLEMS, Targets


def hospital_search(p: Problem, m: Any, d: Any, targets: Targets) -> Table:
    """The exact front for 5 of 5 seeds under both builders, side by side: the search's own
    time, and `kanoa solve`'s wall time with start-up and outputs (median of the 5 seeds)."""
    expected = [(0.418442886, 1.0, 57.0), (0.418442886, 2.0, 56.0)]
    t = Table(
        title="Hospital search, default settings (kanoa semantics), explicit vs PRISM builder; "
        "targets: the exact front {(0.418442886, 1, 57), (0.418442886, 2, 56)} for every seed; "
        "explicit: median search <= 1.5 s and kanoa solve <= 2.5 s wall",
        title_justify="left",
    )
    for col in ("builder", "seeds exact", "candidates", "cache hits", "search s (5 seeds)"):
        t.add_column(col, justify="right")
    for col in ("search median", "solve wall median", "ratio to PRISM", ""):
        t.add_column(col, justify="right")
    figures: dict[str, tuple[float, float]] = {}
    rows = []
    for builder in BUILDERS:
        searches, walls, exact, cands, hits = [], [], 0, [], []
        for seed in range(1, 6):
            start = time.perf_counter()
            r = search(p, m, d, KANOA, Settings(seed=seed, builder=builder))
            searches.append(time.perf_counter() - start)
            front = [(round(c.vector[0], 9), c.vector[1], c.vector[2]) for c in r.front]
            exact += front == expected
            cands.append(len(r.archive))
            hits.append(r.cache_hit_rate)
            walls.append(_solve_wall(PROBLEMS / "hospital.mydsl", seed, builder))
        figures[builder] = (statistics.median(searches), statistics.median(walls))
        rows.append((builder, exact, cands, hits, searches))
    for builder, exact, cands, hits, searches in rows:
        med, wall = figures[builder]
        ratio = figures["prism"][1] / wall
        verdict = targets.mark(
            f"hospital search, {builder} builder",
            exact == 5 and (builder != "explicit" or (med <= 1.5 and wall <= 2.5)),
        )
        t.add_row(
            builder,
            f"{exact}/5",
            ", ".join(map(str, cands)),
            f"{min(hits):.0%}-{max(hits):.0%}",
            ", ".join(f"{x:.2f}" for x in searches),
            f"{med:.2f} s",
            f"{wall:.2f} s",
            f"{ratio:.1f}x" if builder != "prism" else "1",
            verdict,
        )
    return t


def _solve_wall(problem: Path, seed: int, builder: str) -> float:
    """`kanoa solve` as a user runs it: a fresh process, start-up and outputs included."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        command = [sys.executable, "-m", "runner.cli", "solve", str(problem)]
        command += ["--seed", str(seed), "--builder", builder, "--out", f"{tmp}/out"]
        subprocess.run(command, check=True, capture_output=True)
        return time.perf_counter() - start


def copies_search(hospital: Problem, targets: Targets) -> Table:
    """Eight disjoint copies of the hospital (112 instances, 40 robots; copy j shifted 300 in x
    per copy): the search under both builders, seed 1."""
    p = disjoint_copies(hospital, 8)
    m = expand_mission(p)
    d = distances(p, needed_pairs(p, m.sites))
    t = Table(
        title=f"Eight hospital copies ({len(m.instances)} instances, {len(p.robots)} robots), "
        "default settings, seed 1; target: explicit <= 12 s",
        title_justify="left",
    )
    for col in ("builder", "front", "candidates", "cache hits", "search", "ratio to PRISM", ""):
        t.add_column(col, justify="right")
    runs = {}
    for builder in BUILDERS:
        start = time.perf_counter()
        r = search(p, m, d, KANOA, Settings(seed=1, builder=builder))
        runs[builder] = (r, time.perf_counter() - start)
    fronts = {b: [c.vector for c in r.front] for b, (r, _) in runs.items()}
    for builder, (r, seconds) in runs.items():
        verdict = ""
        if builder == "explicit":
            same = fronts["explicit"] == fronts["prism"]
            verdict = targets.mark("eight hospital copies", seconds <= 12 and same)
        t.add_row(
            builder,
            f"{len(r.front)} points",
            str(len(r.archive)),
            f"{r.cache_hit_rate:.0%}",
            f"{seconds:.1f} s",
            f"{runs['prism'][1] / seconds:.1f}x" if builder != "prism" else "1",
            verdict,
        )
    return t


def copies_fronts(hospital: Problem, targets: Targets) -> Table:
    """K disjoint hospital copies at default settings, seeds 1-5, against their exact front:
    K + 1 points, failure 1 - 0.581557114^K, (idle, travel) = (K + j, 57K - j)."""
    t = Table(
        title="Hospital copies, default settings, seeds 1-5, against the exact front; targets: "
        "exact for every seed, x8 <= 30 s, x16 <= 120 s",
        title_justify="left",
    )
    for col in ("copies", "instances", "exact points per seed", "slowest search", ""):
        t.add_column(col, justify="right")
    for k, limit in ((4, None), (8, 30.0), (16, 120.0)):
        p = disjoint_copies(hospital, k)
        m = expand_mission(p)
        d = distances(p, needed_pairs(p, m.sites))
        exact = [(1 - 0.581557114**k, float(k + j), float(57 * k - j)) for j in range(k + 1)]
        found, slowest = [], 0.0
        for seed in range(1, 6):
            start = time.perf_counter()
            r = search(p, m, d, KANOA, Settings(seed=seed))
            slowest = max(slowest, time.perf_counter() - start)
            found.append(quality([c.vector for c in r.front], exact).exact_points)
        met = all(n == k + 1 for n in found) and (limit is None or slowest <= limit)
        t.add_row(
            f"x{k}",
            str(len(m.instances)),
            " ".join(f"{n}/{k + 1}" for n in found),
            f"{slowest:.1f} s",
            targets.mark(f"hospital x{k} exact", met),
        )
    return t


def exact_fronts(hospital: Problem, targets: Targets) -> Table:
    """The exhaustive strategy on the paper's variants, the whole hospital and four copies of
    it, against their known fronts; and the allocations' bounds computed two ways."""
    moves = parse_file(PROBLEMS / "hospital-moves.mydsl")
    cleaning = ("m3", "m4", "m5", "m6")
    cases = [
        ("v1", sub_problem(hospital, ("m1", "m2"), ("r1", "r2")), 2),
        ("v2", sub_problem(moves, None, ("r1", "r2")), 1),
        ("v3", sub_problem(hospital, cleaning, ("r3",)), 1),
        ("v4", sub_problem(hospital, cleaning, ("r3", "r4")), 1),
        ("v5", sub_problem(hospital, cleaning, ("r3", "r4", "r5")), 1),
        ("hospital", hospital, 2),
        ("hospital x4", disjoint_copies(hospital, 4), 5),
    ]
    t = Table(
        title="Exact fronts (--strategy exhaustive); targets: the known fronts, the hospital "
        "<= 10 s",
        title_justify="left",
    )
    for col in ("problem", "allocations", "parts", "examined", "order sets", "front", "time", ""):
        t.add_column(col, justify="right")
    for name, problem, points in cases:
        m = expand_mission(problem)
        d = distances(problem, needed_pairs(problem, m.sites))
        start = time.perf_counter()
        e = exact_front(problem, m, d, KANOA)
        seconds = time.perf_counter() - start
        met = len(e.points) == points and (name != "hospital" or seconds <= 10)
        t.add_row(
            name,
            f"{e.allocations:,}",
            str(len(e.parts)),
            f"{e.expanded:,}",
            f"{e.order_sets:,}",
            f"{len(e.points)} points",
            f"{seconds:.1f} s",
            targets.mark(f"exact front of {name}", met),
        )
    # the bounds of v5's 531,441 allocations: numpy over the product, and one by one
    v5 = cases[4][1]
    m = expand_mission(v5)
    d = distances(v5, needed_pairs(v5, m.sites))
    times = {}
    for way in ("allocation_bounds", "allocation_bounds_one_by_one"):
        budget = CandidateBudget(10**7, 0)
        e = PartEnumeration(v5, d, KANOA, Cache(), Limits(), "explicit", budget)
        e.allocation_bounds()  # the robots' route programmes, shared by both ways
        start = time.perf_counter()
        getattr(e, way)()
        times[way] = time.perf_counter() - start
    product, one_by_one = times["allocation_bounds"], times["allocation_bounds_one_by_one"]
    t.caption = (
        f"v5's allocation bounds: {product:.2f} s over the product with numpy, "
        f"{one_by_one:.2f} s one by one ({one_by_one / product:.1f}x)"
    )
    return t
