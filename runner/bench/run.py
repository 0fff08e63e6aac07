"""The bench's run: its tables in order, each figure with a target marked met or MISSED, and
the exit code."""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from rich.console import Console
from rich.table import Table

from kanoa.language import parse_file
from kanoa.mdp import BUILDERS, Limits, run_check
from kanoa.model import distances, expand_mission, needed_pairs
from kanoa.schedule import (
    KANOA,
    allocation_rules,
    allocations,
    cluster_robots,
    count_allocations,
    make_job,
    random_orders,
)
from runner.bench.backends import backends
from runner.bench.certified import certified_fronts
from runner.bench.models import cluster_scaling
from runner.bench.recovery import recovery_models, recovery_search
from runner.bench.scale import growing_missions, memetic_step, parts_together
from runner.bench.search import copies_fronts, copies_search, exact_fronts, hospital_search
from runner.bench.sweeps import paper_sweep
from runner.bench.targets import PROBLEMS, Targets, median_seconds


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

    seconds = median_seconds(lambda: cli_check(hospital), 3)
    row("kanoa check hospital (process, incl. start-up)", f"{seconds:.2f} s", "< 2 s", seconds < 2)
    row(
        "kanoa check warehouse (process, incl. roadmap)",
        f"{median_seconds(lambda: cli_check(warehouse), 3):.2f} s",
    )
    row("parse + validate hospital", f"{median_seconds(lambda: parse_file(hospital)) * 1e3:.1f} ms")

    p = parse_file(warehouse)
    m = expand_mission(p)
    pairs = needed_pairs(p, m.sites)
    row(
        f"warehouse distance table ({len(pairs)} pairs, roadmap)",
        f"{median_seconds(lambda: distances(p, pairs), 3):.2f} s",
    )

    p = parse_file(hospital)
    m = expand_mission(p)
    d = distances(p, needed_pairs(p, m.sites))
    rules = allocation_rules(p, m)
    count = count_allocations(p, rules)
    row("hospital count_allocations", f"{count:,}", "531,441", count == 3**12)
    row(
        "hospital 1000 allocations",
        f"{median_seconds(lambda: allocations(p, 1000, seed=1, rules=rules)) * 1e3:.1f} ms",
    )
    allocs = allocations(p, 1000, seed=1, rules=rules)

    def allocations_and_orders() -> None:
        for k, a in enumerate(allocations(p, 1000, seed=1, rules=rules)):
            random_orders(m, a, 20, seed=k)

    seconds = median_seconds(allocations_and_orders, 3)
    row("hospital 1000 allocations and 20 orders each", f"{seconds:.2f} s", "< 1 s", seconds < 1)
    row(
        "hospital clusters of 1000 allocations",
        f"{median_seconds(lambda: [cluster_robots(m, a) for a in allocs]) * 1e3:.1f} ms",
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
    console.print(cluster_scaling(targets))
    if quick:
        return _verdict(console, targets)
    console.print(hospital_search(p, m, d, targets))
    console.print(copies_search(p, targets))
    console.print(exact_fronts(p, targets))
    console.print(copies_fronts(p, targets))
    console.print(certified_fronts(targets))
    console.print(growing_missions())
    console.print(memetic_step())
    console.print(parts_together())
    console.print(recovery_models())
    console.print(recovery_search())
    console.print(paper_sweep(targets))
    console.print(backends(targets.mark))
    return _verdict(console, targets)


def _verdict(console: Console, targets: Targets) -> int:
    if targets.missed:
        console.print(f"targets missed: {'; '.join(targets.missed)}", markup=False, soft_wrap=True)
        return 1
    console.print("every target met", markup=False)
    return 0
