"""`python -m runner.reference`: reproduce the original tool's hospital evaluations.

Evaluates (allocation, permutation) pairs of the original's Allocations.csv and permutations.csv
under the `kanoa-2022` semantics, one Storm check per distinct cluster model, and compares them
with all_combinations_reference_semantics.csv (all 290 pairs): the feasible flag, travel and
failure probability (to 1e-8) on every row, idle (exactly) on feasible rows; and with the 10
rows of optimalData.csv. Prints summary tables.

On infeasible rows the reference still lists a travel and a failure probability: travel is the
hop sum of the orders plus one, failure probability the allocation's 1 - product of success
probabilities, as if every step ran. An evaluation gives both on every row too.

    python -m runner.reference [--reference DIR] [--unreduced] [--pairs A:P ...]

With --unreduced (the original's model shape, up to 1.08e7 states per model) it takes about 45 min
on one core.
"""

from __future__ import annotations

import argparse
import ast
import collections
import csv
import math
import sys
import time
from collections.abc import Hashable, MutableMapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from kanoa.language import parse_file
from kanoa.mdp import BUILDERS, DEFAULT_BUILDER, CheckResult, Limits, job_key, run_check
from kanoa.model import Distances, Mission, Problem, distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA_2022, Allocation, Orders, cluster_robots, make_job

REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference" / "kanoa" / "hospital"
FAIL_TOLERANCE = 1e-8
# Storm's value iteration leaves float noise on the integer idle and travel values
# (3.9999999999999996): they are compared rounded to this many digits.
DIGITS = 6

Cache = MutableMapping[Hashable, CheckResult]  # by job_key


@dataclass(frozen=True)
class Reference:
    """The original's hospital inputs, in this project's terms."""

    problem: Problem
    mission: Mission
    distances: Distances
    allocations: dict[str, Allocation]
    permutations: dict[tuple[str, int], Orders]
    folder: Path

    def expected(self) -> dict[tuple[str, int], dict[str, str]]:
        """all_combinations_reference_semantics.csv by (allocation, permutation)."""
        with (self.folder / "all_combinations_reference_semantics.csv").open() as f:
            return {(r["allocation"], int(r["permutation"])): r for r in csv.DictReader(f)}

    def optimal(self) -> list[tuple[str, int, float, float, float]]:
        """optimalData.csv (Table 1 of the paper): (allocation, permutation, failure
        probability, idle, travel). Its header names a `clusters` column that the rows lack."""
        out = []
        with (self.folder / "optimalData.csv").open() as f:
            for row in list(csv.reader(f))[1:]:
                prob, idle, travel, _feasible, alloc, perm = row
                out.append((alloc, int(perm), float(prob), float(idle), float(travel)))
        return out


def original_names(mission: Mission) -> dict[str, str]:
    """The original tool numbered instances depth first in mission order: at1_move_0, ..."""
    return {f"{i.type}_{n}": i.id for n, i in enumerate(mission.instances)}


def read_allocations(path: Path, mission: Mission) -> dict[str, Allocation]:
    """Allocations.csv: `|`-separated; the fifth field is `robot:[instances]::...`."""
    name = original_names(mission)
    out = {}
    for line in path.read_text().splitlines():
        fields = line.strip().split("|")
        robots_of: dict[str, list[str]] = collections.defaultdict(list)
        for part in fields[4].split("::"):
            part = part.strip(":")
            if part:
                robot, listed = part.split(":", 1)
                for inst in ast.literal_eval(listed):
                    robots_of[name[inst]].append(robot)
        out[fields[1]] = Allocation(
            tuple((i.id, tuple(sorted(robots_of[i.id]))) for i in mission.instances)
        )
    return out


def read_permutations(path: Path, mission: Mission) -> dict[tuple[str, int], Orders]:
    """permutations.csv: allocation,,number,,robot,,"['r4_at4_notify_8', ...]"."""
    name = original_names(mission)
    per: dict[tuple[str, int], dict[str, tuple[str, ...]]] = collections.defaultdict(dict)
    for line in path.read_text().splitlines()[1:]:
        alloc, number, robot, listed = line.split(",,")
        items = ast.literal_eval(ast.literal_eval(listed))
        per[alloc, int(number)][robot] = tuple(name[x.split("_", 1)[1]] for x in items)
    return {key: Orders.of_mapping(v) for key, v in per.items()}


def load(folder: Path = REFERENCE) -> Reference:
    problem = parse_file(folder / "hospital.mydsl")
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    allocs = read_allocations(folder / "Allocations.csv", mission)
    perms = read_permutations(folder / "permutations.csv", mission)
    return Reference(problem, mission, table, allocs, perms, folder)


@dataclass(frozen=True)
class PairResult:
    allocation: str
    permutation: int
    status: str  # "ok" unless some cluster hit a limit or an error
    feasible: bool
    fail_prob: float  # the model's when feasible, else 1 - product of all success probabilities
    idle: float | None  # None unless feasible
    travel_plus1: float  # sum of the clusters' travel (hop sums when infeasible) + 1
    states: int  # largest cluster model
    built: int  # cluster models built (not found in the cache)
    storm_seconds: float  # building and checking those models
    slowest: float  # the slowest of them
    seconds: float  # the whole evaluation


def evaluate_pair(
    ref: Reference,
    allocation: str,
    permutation: int,
    *,
    reduced: bool = True,
    cache: Cache | None = None,
    max_states: int = 20_000_000,
    time_limit: float = 600.0,
    builder: str = DEFAULT_BUILDER,
) -> PairResult:
    """One (allocation, permutation) pair under kanoa-2022: one model per cluster."""
    start = time.perf_counter()
    alloc = ref.allocations[allocation]
    orders = ref.permutations[allocation, permutation]
    robot_order = tuple(r.name for r in ref.problem.robots)
    status, feasible, success, everything = "ok", True, 1.0, 1.0
    idle, travel, states, built, storm, slowest = 0.0, 0.0, 0, 0, 0.0, 0.0
    for cluster in cluster_robots(ref.mission, alloc, robot_order):
        job = make_job(
            ref.problem,
            ref.mission,
            ref.distances,
            alloc,
            cluster,
            orders.restrict(cluster.robots),
            KANOA_2022,
        )
        key = job_key(job, reduced)
        result = cache.get(key) if cache is not None else None
        if result is None:
            t = time.perf_counter()
            limits = Limits(max_states=max_states, check_seconds=time_limit)
            result = run_check(job, limits, reduced=reduced, builder=builder)
            t = time.perf_counter() - t
            built, storm, slowest = built + 1, storm + t, max(slowest, t)
            if cache is not None and result.status == "ok":
                cache[key] = result
        states = max(states, result.states)
        everything *= math.prod(s.success for r in job.robots for s in r.steps)
        if result.status != "ok":
            status = result.status
        if result.is_feasible:
            success *= result.success
            idle += result.idle or 0.0
            travel += result.travel or 0.0
        else:
            feasible = False
            travel += job.travel_cost
    feasible = feasible and status == "ok"
    return PairResult(
        allocation,
        permutation,
        status,
        feasible,
        1.0 - (success if feasible else everything),
        idle if feasible else None,
        travel + KANOA_2022.travel_offset,
        states,
        built,
        storm,
        slowest,
        time.perf_counter() - start,
    )


def mismatches(result: PairResult, row: dict[str, str]) -> list[str]:
    """How a result differs from a row of all_combinations_reference_semantics.csv."""
    out = []
    want_feasible = row["feasible"] == "1"
    if result.status != "ok":
        out.append(f"status {result.status}")
    if result.feasible != want_feasible:
        out.append(f"feasible {result.feasible} != {want_feasible}")
    if round(result.travel_plus1, DIGITS) != float(row["travel_plus1"]):
        out.append(f"travel {result.travel_plus1} != {row['travel_plus1']}")
    if abs(result.fail_prob - float(row["fail_prob"])) > FAIL_TOLERANCE:
        out.append(f"fail_prob {result.fail_prob!r} != {row['fail_prob']}")
    if want_feasible and result.feasible:
        idle = round(result.idle or 0.0, DIGITS)
        if idle != float(row["idle"]):
            out.append(f"idle {idle} != {row['idle']}")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m runner.reference", description=__doc__)
    parser.add_argument("--reference", type=Path, default=REFERENCE, help="hospital folder")
    parser.add_argument("--unreduced", action="store_true", help="original-shape models (slow)")
    parser.add_argument("--pairs", nargs="*", help="only these pairs, e.g. Allocation17:9")
    parser.add_argument("--builder", default="explicit", choices=BUILDERS, help="model builder")
    args = parser.parse_args(argv)
    console = Console()
    if not args.reference.is_dir():
        console.print(f"[red]error[/]: reference folder {args.reference} not found")
        return 2
    start = time.perf_counter()
    ref = load(args.reference)
    expected = ref.expected()
    keys = sorted(expected, key=lambda k: (int(k[0].removeprefix("Allocation")), k[1]))
    if args.pairs:
        wanted = {(a, int(p)) for a, p in (x.split(":") for x in args.pairs)}
        keys = [k for k in keys if k in wanted]
    cache: Cache = {}
    results, bad = [], []
    for key in keys:
        result = evaluate_pair(
            ref, *key, reduced=not args.unreduced, cache=cache, builder=args.builder
        )
        results.append(result)
        wrong = mismatches(result, expected[key])
        if wrong:
            bad.append((key, wrong))
    elapsed = time.perf_counter() - start
    feasible_rows = [r for r in results if expected[r.allocation, r.permutation]["feasible"] == "1"]
    fail_err = max(
        (
            abs(r.fail_prob - float(expected[r.allocation, r.permutation]["fail_prob"]))
            for r in results
        ),
        default=0.0,
    )
    idle_err = max(
        (
            abs((r.idle or 0.0) - float(expected[r.allocation, r.permutation]["idle"]))
            for r in feasible_rows
            if r.feasible
        ),
        default=0.0,
    )
    table = Table(
        title=f"kanoa-2022 vs {args.reference.name} reference "
        f"({'unreduced' if args.unreduced else 'reduced'} models, {args.builder} builder)"
    )
    table.add_column("figure")
    table.add_column("value", justify="right")
    table.add_row("pairs evaluated", str(len(results)))
    table.add_row("rows matched", f"{len(results) - len(bad)} / {len(results)}")
    table.add_row(
        "feasible (ours / reference)", f"{sum(r.feasible for r in results)} / {len(feasible_rows)}"
    )
    table.add_row("max abs error, failure probability", f"{fail_err:.2e}")
    table.add_row("max abs error, idle (feasible rows)", f"{idle_err:.2e}")
    built = sum(r.built for r in results)
    table.add_row("cluster models built (distinct)", str(built))
    table.add_row(
        "Storm time per model, mean / max",
        f"{sum(r.storm_seconds for r in results) / max(built, 1) * 1e3:.1f} / "
        f"{max((r.slowest for r in results), default=0.0) * 1e3:.1f} ms",
    )
    table.add_row(
        "max states of a cluster model", f"{max((r.states for r in results), default=0):,}"
    )
    table.add_row("total time (incl. loading)", f"{elapsed:.1f} s")
    console.print(table)
    optimal = ref.optimal()
    by_key = {(r.allocation, r.permutation): r for r in results}
    front = Table(title="optimalData.csv (Table 1): allocation:permutation")
    for col in ("pair", "failure", "ours", "idle", "ours", "travel", "ours"):
        front.add_column(col, justify="right", no_wrap=True)
    for alloc, perm, prob, idle, travel in optimal:
        got = by_key.get((alloc, perm))
        if got is None:
            continue
        front.add_row(
            f"{alloc.removeprefix('Allocation')}:{perm}",
            f"{prob:.9f}",
            f"{got.fail_prob:.9f}",
            f"{idle:g}",
            "-" if got.idle is None else f"{round(got.idle, DIGITS):g}",
            f"{travel:g}",
            f"{got.travel_plus1:g}",
        )
    console.print(front)
    for key, wrong in bad:
        console.print(f"[red]mismatch[/] {key[0]} permutation {key[1]}: {'; '.join(wrong)}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
