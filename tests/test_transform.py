"""Problem transformations (kanoa/model/transform.py), on the project's hospital, without a sweep
file."""

from __future__ import annotations

import math

import pytest
from branches import reached
from conftest import PROBLEMS
from hypothesis import example, given, settings
from hypothesis import strategies as st

from kanoa.language import parse_file, validate
from kanoa.model import (
    CONTINUE,
    AtomicTask,
    Edit,
    Layout,
    Problem,
    Recovery,
    TransformError,
    chain,
    clone,
    distances,
    expand_mission,
    replicate,
    set_constraints,
    set_retries,
    set_robots_needed,
)
from kanoa.schedule import sub_problem

HOSPITAL = parse_file(PROBLEMS / "hospital.mydsl")


def instance_ids(problem: Problem) -> list[str]:
    return [i.id for i in expand_mission(problem).instances]


def test_constraint_edits_replace_only_what_they_name() -> None:
    edited = set_constraints(HOSPITAL, {"time_available": 60, "robots_needed": {"move": 1}})
    assert edited.constraints.time_available == 60
    assert edited.constraints.max_idle == HOSPITAL.constraints.max_idle
    move = edited.task["move"]
    assert isinstance(move, AtomicTask) and move.robots_needed == 1
    assert set_constraints(HOSPITAL, {}) == HOSPITAL
    assert set_robots_needed(HOSPITAL, {"floor": 1}) == HOSPITAL  # already 1
    assert HOSPITAL.task["move"].robots_needed == 2  # type: ignore[union-attr]  # not changed


def test_retries_are_set_for_the_named_atomic_tasks_of_every_robot_able() -> None:
    def recovery(p: Problem) -> dict[tuple[str, str], Recovery]:
        return {(r.name, c.task): c.recovery for r in p.robots for c in r.capabilities}

    before = recovery(HOSPITAL)
    assert set(before.values()) == {CONTINUE}
    twice = recovery(set_retries(HOSPITAL, ["floor", "sanitise"], 2))
    assert {k for k, v in twice.items() if v != CONTINUE} == {
        k for k in before if k[1] in ("floor", "sanitise")
    }
    assert {v for k, v in twice.items() if k[1] == "floor"} == {Recovery("retry", 2)}
    every = recovery(set_retries(HOSPITAL, None, 1))  # every atomic task type
    assert set(every.values()) == {Recovery("retry", 1)} and every.keys() == before.keys()
    assert set_retries(set_retries(HOSPITAL, None, 3), ["move"], 0).robots == (
        set_retries(HOSPITAL, ["floor", "sanitise", "notify"], 3).robots
    )  # 0: continue, as without recovery
    with pytest.raises(TransformError, match="retry count -1: it cannot be negative"):
        set_retries(HOSPITAL, None, -1)
    for name in ("clean", "nothing"):  # compound, or no task type at all
        with pytest.raises(TransformError, match=f"'{name}' is not an atomic task type"):
            set_retries(HOSPITAL, ["floor", name], 1)


def test_a_chain_repeats_the_task_in_order() -> None:
    assert chain(HOSPITAL, ["m3"], 1) == HOSPITAL
    chained = chain(HOSPITAL, ["m3"], 3)
    validate(chained)
    m3 = chained.mission[2]
    assert m3.task == "patient_chain3" and chained.task["patient_chain3"].subtasks == (  # type: ignore[union-attr]
        "patient",
        "patient_chain2",
    )
    ids = [i for i in instance_ids(chained) if i.startswith("m3/")]
    # patient is notify then clean (floor, sanitise): 3 leaves, done three times
    assert len(ids) == 9 and ids[:3] == ["m3/0/0", "m3/0/1/0", "m3/0/1/1"]
    assert [i for i in instance_ids(chained) if not i.startswith("m3/")] == [
        i for i in instance_ids(HOSPITAL) if not i.startswith("m3/")
    ]


def test_a_chain_refuses_a_name_that_is_taken() -> None:
    with pytest.raises(TransformError, match="chain task name 'patient_chain2' is already"):
        chain(chain(HOSPITAL, ["m3"], 2), ["m4"], 3)


def test_copies_at_existing_places_keep_their_locations() -> None:
    copied = replicate(HOSPITAL, ["m1", "m3"], 3)
    validate(copied)
    names = [m.name for m in copied.mission]
    assert names == [*(m.name for m in HOSPITAL.mission), "m1_2", "m3_2", "m1_3", "m3_3"]
    assert copied.locations == HOSPITAL.locations and copied.paths == HOSPITAL.paths
    with pytest.raises(TransformError, match="copy name 'm1_2' is already a mission task"):
        replicate(copied, ["m1"], 2)


def test_copies_in_generated_wings_keep_every_distance() -> None:
    """Copy j of every task and clone j of every robot in wing j: within a wing the distances
    are the base world's; between wings they grow by the rounded-up wing offset."""
    edit = Edit.of(HOSPITAL).replicate([m.name for m in HOSPITAL.mission], 2, "generated")
    edit = edit.clone([r.name for r in HOSPITAL.robots], 2, "generated")
    wings = edit.finish("hospital-x2")
    validate(wings)
    assert wings.name == "hospital-x2"
    twins = [x.name for x in wings.locations[len(HOSPITAL.locations) :]]
    assert len(twins) == len(set(twins)) == 11  # the robots' docks and the rooms, once each
    assert wings.robot["r3_2"].start == "dock3_2"
    layout = Layout.of(HOSPITAL)
    assert (layout.pitch_x, layout.pitch_y) == (16, 17)  # README: 16 and 17 for the hospital
    shift = math.ceil(math.dist(layout.offset(1), layout.offset(2)))
    pairs = [(a, b) for a in ("dock3", "room2") for b in ("room3", "room4") if a != b]
    pairs += [(f"{a}_2", f"{b}_2") for a, b in pairs] + [(f"{a}_2", b) for a, b in pairs[:2]]
    d = distances(wings, pairs)
    for a, b in pairs:
        oa, ob = a.removesuffix("_2"), b.removesuffix("_2")
        expected = HOSPITAL.path[(oa, ob)] + (shift if (a != oa) != (b != ob) else 0)
        assert d(a, b) == expected, (a, b)


def test_clones_at_listed_places_take_them_in_turn() -> None:
    cloned = clone(HOSPITAL, ["r3"], 4, ("dock1", "dock2"))
    assert [cloned.robot[f"r3_{j}"].start for j in (2, 3, 4)] == ["dock1", "dock2", "dock1"]
    assert cloned.robot["r3_2"].capabilities == HOSPITAL.robot["r3"].capabilities
    with pytest.raises(TransformError, match="unknown start location 'nowhere'"):
        clone(HOSPITAL, ["r3"], 2, ("nowhere",))
    with pytest.raises(TransformError, match="clone name 'r3_2' is already a robot"):
        clone(cloned, ["r3"], 2)


def test_a_task_with_a_place_per_subtask_is_copied_place_by_place() -> None:
    from dataclasses import replace

    spread = replace(
        HOSPITAL.mission[2], form="compound_at_list", location=None, locations=("room2", "room3")
    )
    problem = replace(HOSPITAL, mission=(spread,))
    validate(problem)
    copy = replicate(problem, ["m3"], 2, "generated").mission[1]
    assert (copy.name, copy.form, copy.locations) == (
        "m3_2",
        "compound_at_list",
        ("room2_2", "room3_2"),
    )


@settings(max_examples=20, deadline=None)
@given(
    # (mission copies, fleet copies): both copied, the case where the copies' names, places
    # and robots can clash; one side alone, or none, in the examples below
    counts=st.tuples(st.integers(2, 3), st.integers(2, 3)),
    keep=st.sets(st.sampled_from(["m1", "m2", "m3", "m4", "m5", "m6"]), min_size=1),
)
@example(counts=(1, 1), keep={"m1", "m3"})
@example(counts=(3, 1), keep={"m2", "m4"})
@example(counts=(1, 2), keep={"m1", "m5", "m6"})
def test_wing_copies_scale_the_mission_and_fleet(counts: tuple[int, int], keep: set[str]) -> None:
    """Whatever the subset and counts: k times the instances, k times the robots, and a valid
    problem whose originals are untouched."""
    tasks, robots = counts
    reached(tasks > 1 and robots > 1, "both the mission and the fleet copied")
    base = sub_problem(HOSPITAL, sorted(keep), None)
    edit = Edit.of(base, HOSPITAL).replicate(sorted(keep), tasks, "generated")
    grown = edit.clone([r.name for r in base.robots], robots, "generated").finish()
    validate(grown)
    assert len(instance_ids(grown)) == tasks * len(instance_ids(base))
    assert len(grown.robots) == robots * len(base.robots)
    assert grown.mission[: len(base.mission)] == base.mission
    assert grown.locations[: len(base.locations)] == base.locations
