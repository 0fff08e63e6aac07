"""Recovery after failure (spec §8): model sizes and times with and without retries, and the
hospital searched with and without recovery."""

from __future__ import annotations

import dataclasses
import time

from rich.table import Table

from kanoa.language import parse_file
from kanoa.mdp import Limits, run_check
from kanoa.model import distances, expand_mission, needed_pairs
from kanoa.schedule import KANOA, Job
from kanoa.search import Settings, search
from runner.bench.models import synthetic_cluster
from runner.bench.targets import PROBLEMS


def with_recovery(job: Job, recovery: tuple[str, int]) -> Job:
    """The job where every step recovers so, with time enough for every attempt."""
    robots = tuple(
        dataclasses.replace(
            r, steps=tuple(dataclasses.replace(s, recovery=recovery) for s in r.steps)
        )
        for r in job.robots
    )
    return dataclasses.replace(job, robots=robots, time_available=4 * job.time_available)


def recovery_models() -> Table:
    t = Table(
        title="Cluster models with recovery (every step `retry n` or `help 5`) against today's "
        "(continue), by the explicit builder, the PRISM parser's time beside: for one robot "
        "the states grow linearly with the steps and the retries; robots whose clocks drift "
        "apart multiply them (joint steps bring them together again)",
        title_justify="left",
    )
    columns = ("robots", "instances", "recovery", "states", "transitions", "build+check")
    for col in (*columns, "PRISM", "states x"):
        t.add_column(col, justify="right")
    for n_robots, n_instances in ((1, 8), (1, 16), (1, 32), (2, 8), (2, 16), (4, 8), (4, 16)):
        plain = synthetic_cluster(n_robots, n_instances)
        base = None
        for recovery in (("continue", 0), ("retry", 1), ("retry", 2), ("retry", 3), ("help", 5)):
            job = with_recovery(plain, recovery)
            row = (str(n_robots), str(len(job.instances)), " ".join(map(str, recovery)))
            r = run_check(job, Limits())
            if r.status != "ok":  # over the state or time limit
                t.add_row(*row, r.message, "", "", "", "")
                continue
            prism = run_check(job, Limits(), builder="prism")
            assert (prism.states, prism.transitions) == (r.states, r.transitions)
            base = base or r.states
            t.add_row(
                *row,
                f"{r.states:,}",
                f"{r.transitions:,}",
                f"{(r.build_time + r.check_time) * 1e3:.1f} ms",
                f"{(prism.build_time + prism.check_time) * 1e3:.0f} ms",
                f"{r.states / base:.1f}",
            )
    return t


def recovery_search() -> Table:
    t = Table(
        title="The hospital searched with and without recovery (default settings, seed 1): "
        "hospital-retry.mydsl's cleaners retry, its movers get help",
        title_justify="left",
    )
    for col in ("problem", "front", "least failure", "least idle", "candidates", "seconds"):
        t.add_column(col, justify="left" if col == "problem" else "right")
    for name in ("hospital", "hospital-retry"):
        p = parse_file(PROBLEMS / f"{name}.mydsl")
        m = expand_mission(p)
        d = distances(p, needed_pairs(p, m.sites))
        start = time.perf_counter()
        result = search(p, m, d, KANOA, Settings(seed=1))
        seconds = time.perf_counter() - start
        vectors = [c.vector for c in result.front if c.vector is not None]
        t.add_row(
            name,
            str(len(vectors)),
            f"{min(v[0] for v in vectors):.6f}",
            f"{min(v[1] for v in vectors):g}",
            str(len(result.archive)),
            f"{seconds:.1f}",
        )
    return t
