"""`make bench`: measured figures of the pipeline stages, printed as tables.

Long measurements live here, not in the tests. Each figure is the median of a few runs. A figure
with a target (from the issues) is marked met or MISSED, and `make bench` exits 1 if any is missed.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from kanoa.allocate import Allocation, allocation_rules, allocations, count_allocations
from kanoa.cluster import Cluster, cluster_robots
from kanoa.copies import disjoint_copies
from kanoa.evaluate import BUILDERS, Cache, Limits, run_check
from kanoa.exhaustive import _Budget, _Enumeration, exact_front
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.orders import canonical_orders, random_orders
from kanoa.parts import sub_problem
from kanoa.problem import (
    AtomicTask,
    Capability,
    CompoundTask,
    Constraints,
    Location,
    MissionTask,
    Problem,
    Robot,
)
from kanoa.quality import quality
from kanoa.search import Settings, search
from kanoa.semantics import KANOA, Job, make_job
from kanoa.world import distances, needed_pairs
from runner.bench_backends import backends
from runner.bench_scale import growing_missions, memetic_step, parts_together

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "sweeps" / "problems"


class Targets:
    """The targets of one bench run: each figure is checked as it is added to a table."""

    def __init__(self) -> None:
        self.missed: list[str] = []

    def mark(self, name: str, met: bool) -> str:
        if not met:
            self.missed.append(name)
        return "met" if met else "MISSED"


def _median(fn: Callable[[], object], runs: int = 5) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m runner.bench", description="Print measured figures against targets."
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="only the first two tables (parsing to model sizes, about half a minute)",
    )
    quick = parser.parse_args(argv).quick
    hospital = PROBLEMS / "hospital.mydsl"
    warehouse = PROBLEMS / "warehouse.mydsl"
    targets = Targets()
    rows: list[tuple[str, ...]] = []

    def row(measure: str, value: str, target: str = "", met: bool | None = None) -> None:
        verdict = "" if met is None else targets.mark(measure, met)
        rows.append((measure, value, target, verdict))

    def cli_check(path: Path) -> None:
        subprocess.run(
            [sys.executable, "-m", "runner.cli", "check", str(path)],
            check=True,
            capture_output=True,
        )

    seconds = _median(lambda: cli_check(hospital), 3)
    row("kanoa check hospital (process, incl. start-up)", f"{seconds:.2f} s", "< 2 s", seconds < 2)
    row(
        "kanoa check warehouse (process, incl. roadmap)",
        f"{_median(lambda: cli_check(warehouse), 3):.2f} s",
    )
    row("parse + validate hospital", f"{_median(lambda: parse_file(hospital)) * 1e3:.1f} ms")

    p = parse_file(warehouse)
    m = expand_mission(p)
    pairs = needed_pairs(p, m.sites)
    row(
        f"warehouse distance table ({len(pairs)} pairs, roadmap)",
        f"{_median(lambda: distances(p, pairs), 3):.2f} s",
    )

    p = parse_file(hospital)
    m = expand_mission(p)
    d = distances(p, needed_pairs(p, m.sites))
    rules = allocation_rules(p, m)
    count = count_allocations(p, rules)
    row("hospital count_allocations", f"{count:,}", "531,441", count == 3**12)
    row(
        "hospital 1000 allocations",
        f"{_median(lambda: allocations(p, 1000, seed=1, rules=rules)) * 1e3:.1f} ms",
    )
    allocs = allocations(p, 1000, seed=1, rules=rules)

    def allocations_and_orders() -> None:
        for k, a in enumerate(allocations(p, 1000, seed=1, rules=rules)):
            random_orders(m, a, 20, seed=k)

    seconds = _median(allocations_and_orders, 3)
    row("hospital 1000 allocations and 20 orders each", f"{seconds:.2f} s", "< 1 s", seconds < 1)
    row(
        "hospital clusters of 1000 allocations",
        f"{_median(lambda: [cluster_robots(m, a) for a in allocs]) * 1e3:.1f} ms",
    )

    jobs = []
    for k, a in enumerate(allocs[:40]):
        o = random_orders(m, a, 1, seed=k)[0]
        for c in cluster_robots(m, a, tuple(r.name for r in p.robots)):
            jobs.append(make_job(p, m, d, a, c, o.restrict(c.robots), KANOA))
    means = {}
    for builder in BUILDERS:
        run_check(jobs[0], Limits(), builder=builder)  # warm up
        per_model = [run_check(j, Limits(), builder=builder) for j in jobs]
        means[builder] = statistics.mean(r.build_time + r.check_time for r in per_model) * 1e3
    explicit, prism = means["explicit"], means["prism"]
    row(
        f"hospital cluster models, mean build+check ({len(jobs)} models), explicit builder",
        f"{explicit:.2f} ms ({prism / explicit:.0f}x faster)",
        "<= 1 ms",
        explicit <= 1,
    )
    row(  # for comparison: the target of one model (< 20 ms) is the explicit builder's now
        f"hospital cluster models, mean build+check ({len(jobs)} models), PRISM builder",
        f"{prism:.1f} ms",
    )

    table = Table(title="kanoa bench", title_justify="left")
    for col in ("measure", "value", "target", ""):
        table.add_column(col, justify="left" if col == "measure" else "right")
    for r in rows:
        table.add_row(*r)
    console = Console(width=None if sys.stdout.isatty() else 140)  # no cut-off columns in logs
    console.print(table)
    console.print(_cluster_scaling(targets))
    if quick:
        return _verdict(console, targets)
    console.print(_hospital_search(p, m, d, targets))
    console.print(_copies_search(p, targets))
    console.print(_exact_fronts(p, targets))
    console.print(_copies_fronts(p, targets))
    console.print(growing_missions())
    console.print(memetic_step())
    console.print(parts_together())
    console.print(_paper_sweep(targets))
    console.print(backends(targets.mark))
    return _verdict(console, targets)


def _verdict(console: Console, targets: Targets) -> int:
    if targets.missed:
        console.print(f"targets missed: {'; '.join(targets.missed)}", markup=False)
        return 1
    console.print("every target met", markup=False)
    return 0


def _paper_sweep(targets: Targets) -> Table:
    """The runner's two figures on sweeps/paper.yaml: what recording costs and what the second
    worker gains. The three configurations (2 workers recording or not, 1 worker recording)
    alternate, three runs each, so that drifts in the machine's speed hit all; the wall figures
    compare medians, and the CPU figure (the parent's recording time over the variants' own CPU
    time) is what the wall times would show on a quiet machine."""
    import io
    import tempfile

    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    variants = expand(load_sweep(ROOT / "sweeps" / "paper.yaml"))
    quiet = Console(file=io.StringIO())
    walls: dict[tuple[int, bool], list[float]] = {}
    recording: list[float] = []
    variant_cpu: list[float] = []
    plan = [(2, False), (2, True), (1, True)] * 3
    with tempfile.TemporaryDirectory() as tmp:
        for k, (jobs, record) in enumerate(plan):
            summary = run_sweep(
                variants,
                "paper",
                Path(tmp) / str(k),
                jobs=jobs,
                force=True,
                console=quiet,
                record=record,
            )
            failed = [o.variant for o in summary.outcomes if o.status != "ok"]
            assert not failed, f"paper.yaml variants failed: {failed}"
            walls.setdefault((jobs, record), []).append(summary.seconds)
            if record:
                recording.append(summary.recording_seconds)
                variant_cpu.append(sum(o.cpu_seconds or 0.0 for o in summary.outcomes))
    off, on, one = (statistics.median(walls[key]) for key in ((2, False), (2, True), (1, True)))
    t = Table(
        title=f"sweeps/paper.yaml ({len(variants)} variants): recording and workers",
        title_justify="left",
    )
    t.add_column("measure")
    t.add_column("value", justify="right")
    t.add_column("target", justify="right")
    t.add_column("")

    def runs(key: tuple[int, bool]) -> str:
        return ", ".join(f"{x:.1f}" for x in walls[key]) + " s"

    t.add_row("2 workers, recording off: wall of each run", runs((2, False)), "", "")
    t.add_row("2 workers, recording on: wall of each run", runs((2, True)), "", "")
    t.add_row("1 worker, recording on: wall of each run", runs((1, True)), "", "")
    wall_overhead = on / off - 1
    t.add_row(
        "recording overhead, wall (median on / median off - 1)",
        f"{wall_overhead:+.1%}",
        "<= 10%",
        targets.mark("recording overhead, wall", wall_overhead <= 0.10),
    )
    cpu_overhead = statistics.mean(recording) / statistics.mean(variant_cpu)
    t.add_row(
        "recording overhead, CPU (parent's recording / variants' CPU)",
        f"{statistics.mean(recording):.1f} s / {statistics.mean(variant_cpu):.0f} s = "
        f"{cpu_overhead:.1%}",
        "<= 10%",
        targets.mark("recording overhead, CPU", cpu_overhead <= 0.10),
    )
    t.add_row(
        "2 workers / 1 worker, wall (medians)",
        f"{on / one:.2f}",
        "<= 0.65",
        targets.mark("2 workers / 1 worker", on / one <= 0.65),
    )
    return t


def _hospital_search(p: Problem, m: Any, d: Any, targets: Targets) -> Table:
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


def _copies_search(hospital: Problem, targets: Targets) -> Table:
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


def _copies_fronts(hospital: Problem, targets: Targets) -> Table:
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


def _exact_fronts(hospital: Problem, targets: Targets) -> Table:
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
    for way in ("_bounds", "_bounds_one_by_one"):
        e = _Enumeration(v5, d, KANOA, Cache(), Limits(), "explicit", _Budget(10**7, 0))
        e._bounds()  # the robots' route programmes, shared by both ways
        start = time.perf_counter()
        getattr(e, way)()
        times[way] = time.perf_counter() - start
    t.caption = (
        f"v5's allocation bounds: {times['_bounds']:.2f} s over the product with numpy, "
        f"{times['_bounds_one_by_one']:.2f} s one by one "
        f"({times['_bounds_one_by_one'] / times['_bounds']:.1f}x)"
    )
    return t


def synthetic_cluster(n_robots: int, n_instances: int) -> Job:
    """One cluster of `n_robots` chained by joint tasks: the j-th joint carry needs robots j and
    j+1 (mod n), and the first n-1 of them connect every robot; after those, carries and single
    scans alternate, and every third mission task is an ordered pair of scans."""
    locations = tuple(Location(f"l{i}", float(i % 7) * 3, float(i // 7) * 3) for i in range(12))
    robots = tuple(
        Robot(
            f"r{i}",
            f"l{i % 12}",
            1.0 + (i % 3) * 0.5,
            (Capability("carry", 4.0 + i % 3, 0.97), Capability("scan", 2.0, 0.99)),
        )
        for i in range(n_robots)
    )
    tasks = (
        AtomicTask("carry", 2),
        AtomicTask("scan", 1),
        CompoundTask("inspect", ("scan", "scan"), ordered=True),
    )
    mission: list[MissionTask] = []
    size, joint, k = 0, 0, 0
    while size < n_instances:
        # The first n-1 joint carries chain every robot into one cluster.
        chain = joint < n_robots - 1
        if not chain and k % 3 == 2 and size <= n_instances - 2:
            mission.append(MissionTask(f"m{k}", "inspect", "compound_at", location=f"l{k % 12}"))
            size += 2
        else:
            kind = "carry" if chain or k % 2 == 0 else "scan"
            mission.append(MissionTask(f"m{k}", kind, "atomic_at", location=f"l{k % 12}"))
            joint += kind == "carry"
            size += 1
        k += 1
    problem = Problem(
        "synthetic",
        locations,
        (),
        (),
        tasks,
        robots,
        tuple(mission),
        Constraints(time_available=1000),
    )
    mission_x = expand_mission(problem)
    of = []
    joint = 0
    for j, inst in enumerate(mission_x.instances):
        if inst.joint:
            pick: tuple[int, ...] = (joint % n_robots, (joint + 1) % n_robots)
            joint += 1
        else:
            pick = (j % n_robots,)
        of.append((inst.id, tuple(f"r{x}" for x in sorted(set(pick)))))
    allocation = Allocation(tuple(of))
    orders = canonical_orders(mission_x, allocation)
    table = distances(problem, needed_pairs(problem, mission_x.sites))
    cluster = Cluster(tuple(r.name for r in robots), tuple(i.id for i in mission_x.instances))
    return make_job(problem, mission_x, table, allocation, cluster, orders, KANOA)


def _cluster_scaling(targets: Targets) -> Table:
    t = Table(
        title="Compact cluster models: robots sharing joint tasks; target for 8 robots and 32 "
        "instances: < 1e5 states and < 1 s",
        title_justify="left",
    )
    for col in ("robots", "instances", "states", "transitions", "build+check", "PRISM", ""):
        t.add_column(col, justify="right")
    for n_robots in (2, 4, 8):
        for n_instances in (8, 16, 32):
            job = synthetic_cluster(n_robots, n_instances)
            r = run_check(job, Limits())
            prism = run_check(job, Limits(), builder="prism")
            assert r.status == prism.status == "ok", (r.message, prism.message)
            assert (r.states, r.transitions) == (prism.states, prism.transitions)
            seconds = r.build_time + r.check_time
            verdict = ""
            if (n_robots, n_instances) == (8, 32):
                verdict = targets.mark("8 robots, 32 instances", r.states < 1e5 and seconds < 1)
            t.add_row(
                str(n_robots),
                str(len(job.instances)),
                f"{r.states:,}",
                f"{r.transitions:,}",
                f"{seconds * 1e3:.1f} ms",
                f"{(prism.build_time + prism.check_time) * 1e3:.0f} ms",
                verdict,
            )
    return t


if __name__ == "__main__":
    sys.exit(main())
