"""`make bench`: measured figures of the pipeline stages, printed as a table.

Long measurements live here, not in the tests. Each figure is the median of a few runs.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from rich.table import Table

from kanoa.allocate import allocation_rules, allocations, count_allocations
from kanoa.cluster import cluster_robots
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.orders import random_orders
from kanoa.world import distances, needed_pairs

PROBLEMS = Path(__file__).resolve().parent.parent / "sweeps" / "problems"


def _median(fn: Callable[[], object], runs: int = 5) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    hospital = PROBLEMS / "hospital.mydsl"
    warehouse = PROBLEMS / "warehouse.mydsl"
    rows: list[tuple[str, str]] = []

    def cli_check(path: Path) -> None:
        subprocess.run(
            [sys.executable, "-m", "runner.cli", "check", str(path)],
            check=True,
            capture_output=True,
        )

    rows.append(
        (
            "kanoa check hospital (process, incl. start-up)",
            f"{_median(lambda: cli_check(hospital), 3):.2f} s",
        )
    )
    rows.append(
        (
            "kanoa check warehouse (process, incl. roadmap)",
            f"{_median(lambda: cli_check(warehouse), 3):.2f} s",
        )
    )
    rows.append(
        ("parse + validate hospital", f"{_median(lambda: parse_file(hospital)) * 1e3:.1f} ms")
    )

    p = parse_file(warehouse)
    m = expand_mission(p)
    pairs = needed_pairs(p, m.sites)
    rows.append(
        (
            f"warehouse distance table ({len(pairs)} pairs, roadmap)",
            f"{_median(lambda: distances(p, pairs), 3):.2f} s",
        )
    )

    p = parse_file(hospital)
    m = expand_mission(p)
    rules = allocation_rules(p, m)
    rows.append(("hospital count_allocations", f"{count_allocations(p, rules):,}"))
    rows.append(
        (
            "hospital 1000 allocations",
            f"{_median(lambda: allocations(p, 1000, seed=1, rules=rules)) * 1e3:.1f} ms",
        )
    )
    allocs = allocations(p, 1000, seed=1, rules=rules)

    def orders_all() -> None:
        for k, a in enumerate(allocs):
            random_orders(m, a, 20, seed=k)

    rows.append(
        ("hospital 20 orders for each of 1000 allocations", f"{_median(orders_all, 3):.2f} s")
    )
    rows.append(
        (
            "hospital clusters of 1000 allocations",
            f"{_median(lambda: [cluster_robots(m, a) for a in allocs]) * 1e3:.1f} ms",
        )
    )

    table = Table(title="kanoa bench", title_justify="left")
    table.add_column("measure")
    table.add_column("value", justify="right")
    for row in rows:
        table.add_row(*row)
    Console().print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
