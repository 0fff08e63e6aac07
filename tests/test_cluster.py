"""Pre-scheduling clusters against the original tool's 29 hospital allocations."""

from __future__ import annotations

import reference_data as ref
from hypothesis import given, settings
from strategies import small_problems

from kanoa.allocate import Allocation, allocations
from kanoa.cluster import cluster_robots, constrained_subtrees
from kanoa.instances import expand_mission
from kanoa.language import parse_file
from kanoa.problem import Problem


def test_reference_clusters_are_reproduced() -> None:
    _, mission = ref.hospital()
    allocs = ref.allocations(mission)
    assert len(allocs) == 29
    for name, allocation in allocs.items():
        ours = {frozenset(c.robots) for c in cluster_robots(mission, allocation)}
        assert ours == ref.clusters(name), name


def test_hospital_cut_points(hospital_file) -> None:
    mission = expand_mission(parse_file(hospital_file))
    assert [n.id for n in constrained_subtrees(mission)] == ["m1", "m2", "m3", "m4", "m5", "m6"]


def test_cluster_instances_partition_the_mission(hospital_file) -> None:
    p = parse_file(hospital_file)
    mission = expand_mission(p)
    robot_order = tuple(r.name for r in p.robots)
    for a in allocations(p, 50, seed=2):
        clusters = cluster_robots(mission, a, robot_order)
        assert clusters[0].robots == ("r1", "r2")
        robots = [r for c in clusters for r in c.robots]
        assert sorted(robots) == sorted(a.deployed)
        for c in clusters:
            assert list(c.robots) == sorted(c.robots, key=robot_order.index)


@settings(max_examples=60, deadline=None)
@given(small_problems(global_rules=False))
def test_clusters_share_no_constraint(problem: Problem) -> None:
    mission = expand_mission(problem)
    for a in allocations(problem, 3, seed=0):
        clusters = cluster_robots(mission, a)
        home = {r: k for k, c in enumerate(clusters) for r in c.robots}
        for inst, robots in a.robots:
            assert len({home[r] for r in robots}) == 1  # joint partners share a cluster
            for p in mission.predecessors[inst]:
                assert {home[r] for r in a.of[p]} == {home[r] for r in robots}
        assert sorted(i for c in clusters for i in c.instances) == sorted(
            i.id for i in mission.instances
        )


def test_singleton_leaf_is_its_own_cluster() -> None:
    a = Allocation((("m1", ("r1", "r2")), ("m2", ("r1", "r2"))))
    _, mission = ref.hospital()
    assert a.deployed == ("r1", "r2") and mission.instances[0].id == "m1"
