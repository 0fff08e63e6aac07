"""Pre-scheduling clusters against the original tool's 29 hospital allocations."""

from __future__ import annotations

import dataclasses

import reference_data as ref
from branches import reached
from hypothesis import event, given, settings
from hypothesis import strategies as st
from strategies import small_problems

from kanoa.language import parse, parse_file
from kanoa.model import AtomicTask, Capability, MissionTask, Problem, expand_mission
from kanoa.schedule import Allocation, allocations, cluster_robots, constrained_subtrees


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


@st.composite
def shared_problems(draw: st.DrawFn) -> Problem:
    """A small problem of 2 to 4 robots that can do most atomic types, with a mission task or
    two more, two times in three one of a joint type: its allocations deploy several robots
    that constraints tie together (most small problems' deploy one, which shares no
    constraint with anyone)."""
    problem = draw(small_problems(global_rules=False, min_robots=2))
    types = [t.name for t in problem.tasks if isinstance(t, AtomicTask)]
    tasks, robots = problem.tasks, []
    for r in problem.robots:
        left_out = draw(st.lists(st.sampled_from(types), unique=True, max_size=len(types) - 1))
        added = tuple(
            Capability(t, 2.0, 0.9) for t in types if t not in left_out and not r.can_do(t)
        )
        robots.append(dataclasses.replace(r, capabilities=r.capabilities + added))
    again = draw(st.lists(st.sampled_from(problem.mission), min_size=1, max_size=2))
    mission = problem.mission + tuple(
        dataclasses.replace(m, name=f"m{len(problem.mission) + k}") for k, m in enumerate(again)
    )
    if draw(st.integers(0, 2)):
        where = draw(st.sampled_from(problem.locations)).name
        tasks += (AtomicTask("lift", 2, where),)
        robots = [
            dataclasses.replace(r, capabilities=(*r.capabilities, Capability("lift", 1.0, 0.9)))
            for r in robots
        ]
        mission += (MissionTask(f"m{len(mission)}", "lift", "atomic"),)
    return dataclasses.replace(problem, tasks=tasks, robots=tuple(robots), mission=mission)


@settings(max_examples=60, deadline=None)
@given(shared_problems())
def test_clusters_share_no_constraint(problem: Problem) -> None:
    mission = expand_mission(problem)
    linked = False  # robots that a joint or ordered instance ties together
    several = False
    for a in allocations(problem, 3, seed=0):
        clusters = cluster_robots(mission, a)
        several |= len(clusters) > 1
        linked |= any(len(robots) > 1 for _, robots in a.robots) or any(
            set(a.of[p]) != set(robots)
            for inst, robots in a.robots
            for p in mission.predecessors[inst]
        )
        home = {r: k for k, c in enumerate(clusters) for r in c.robots}
        for inst, robots in a.robots:
            assert len({home[r] for r in robots}) == 1  # joint partners share a cluster
            for p in mission.predecessors[inst]:
                assert {home[r] for r in a.of[p]} == {home[r] for r in robots}
        assert sorted(i for c in clusters for i in c.instances) == sorted(
            i.id for i in mission.instances
        )
    event(f"several clusters: {several}")
    reached(linked, "robots tied by a constraint")


def test_unconstrained_leaf_is_its_own_cluster() -> None:
    problem = parse(
        """ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0)
    b : (x 3.0 y 4.0)
TasksModel:
    lift : 2 robots needed
    wipe : 1 robots needed
RobotsModel:
  robots:
    r1: at initial location a has velocity 1.0
        can do (lift - time required: 1.0, success probability: 0.9,
                wipe - time required: 1.0, success probability: 0.9)
    r2: at initial location a has velocity 1.0
        can do (lift - time required: 1.0, success probability: 0.9)
    r3: at initial location b has velocity 1.0
        can do (wipe - time required: 1.0, success probability: 0.9)
Mission:
    m1: atomic task lift at a
    m2: atomic task wipe at b
    m3: atomic task wipe at a
}""",
        "leaf.mydsl",
    )
    mission = expand_mission(problem)
    alone = Allocation((("m1", ("r1", "r2")), ("m2", ("r3",)), ("m3", ("r3",))))
    assert [c.robots for c in cluster_robots(mission, alone)] == [("r1", "r2"), ("r3",)]
    shared = Allocation((("m1", ("r1", "r2")), ("m2", ("r3",)), ("m3", ("r1",))))
    # m3 is an unconstrained leaf: r1 doing it does not pull r3 into r1's cluster
    clusters = cluster_robots(mission, shared)
    assert [c.robots for c in clusters] == [("r1", "r2"), ("r3",)]
    assert [c.instances for c in clusters] == [("m1", "m3"), ("m2",)]
