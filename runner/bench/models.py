"""Cluster models of growing size: the explicit builder against PRISM text."""

from __future__ import annotations

from rich.table import Table

from kanoa.mdp import Limits, run_check
from kanoa.model import (
    AtomicTask,
    Capability,
    CompoundTask,
    Constraints,
    Location,
    MissionTask,
    Problem,
    Robot,
    distances,
    expand_mission,
    needed_pairs,
)
from kanoa.schedule import KANOA, Allocation, Cluster, Job, canonical_orders, make_job
from runner.bench.targets import Targets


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


def cluster_scaling(targets: Targets) -> Table:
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
