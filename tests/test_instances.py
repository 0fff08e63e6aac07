"""Mission expansion: instance ids, locations of every mission form, constraint structure."""

from __future__ import annotations

from conftest import reference
from test_language import ALL_CONSTRUCTS

from kanoa.language import parse, parse_file
from kanoa.model import expand_mission


def test_hospital_instances(hospital_file) -> None:
    mission = expand_mission(parse_file(hospital_file))
    ids = [i.id for i in mission.instances]
    assert len(ids) == 14
    assert ids[:5] == ["m1", "m2", "m3/0", "m3/1/0", "m3/1/1"]
    assert mission.joint == ("m1", "m2")
    cleaning = [i for i in mission.instances if not i.joint]
    assert len(cleaning) == 12
    assert len(mission.ordered_groups) == 4
    assert mission.ordered_groups[0] == (("m3/0",), ("m3/1/0", "m3/1/1"))
    assert sorted(i for g in mission.ordered_groups for sub in g for i in sub) == sorted(
        i.id for i in cleaning
    )
    assert mission.consecutive_groups == (
        ("m3/1/0", "m3/1/1"),
        ("m4/1/0", "m4/1/1"),
        ("m5/1/0", "m5/1/1"),
        ("m6/1/0", "m6/1/1"),
    )
    assert mission.predecessors["m5/1/1"] == {"m5/0"}
    assert mission.predecessors["m5/0"] == frozenset()
    assert mission.instance["m4/1/0"].location == "room3"
    assert mission.instance["m4/1/0"].type == "floor"
    assert mission.sites == ("room1", "room6", "room2", "room3", "room4", "room5")


def test_reference_hospital_instances_follow_the_original_tree() -> None:
    mission = expand_mission(parse_file(reference("hospital", "hospital.mydsl")))
    # The original numbered instances depth first in mission order (at1_move_0 ... at3_sanit_13).
    original = [
        line.split(",,")[0]
        for line in reference("hospital", "modelMissionsTree.txt").read_text().splitlines()[1:]
        if line.startswith("at")
    ]
    assert [f"{i.type}_{n}" for n, i in enumerate(mission.instances)] == original


def test_locations_of_every_mission_form() -> None:
    mission = expand_mission(parse(ALL_CONSTRUCTS, "all.mydsl"))
    where = {i.id: i.location for i in mission.instances}
    assert where["m1"] == "c"  # the atomic task's own location
    assert where["m2"] == "a"  # atomic task ... at a
    # job = [scan (own: b), wash (own: a) = [wipe, dry]]
    assert [where[f"m3/{p}"] for p in ("0", "1/0", "1/1")] == ["b", "a", "a"]  # as specified
    assert [where[f"m4/{p}"] for p in ("0", "1/0", "1/1")] == ["b", "b", "b"]  # at b
    assert [where[f"m5/{p}"] for p in ("0", "1/0", "1/1")] == ["c", "a", "a"]  # at [c, a]
    assert [where[f"m6/{p}"] for p in ("0", "1/0", "1/1")] == ["b", "c", "c"]  # at b but [-, c]
    assert [where[f"m7/{p}"] for p in ("0", "1/0", "1/1")] == ["a", "a", "a"]  # as spec. but
    assert mission.instance["m1"].joint and mission.instance["m1"].robots_needed == 2
    assert mission.predecessors["m7/1/0"] == {"m7/0"}
    assert ("m3/1/0", "m3/1/1") in mission.consecutive_groups


def test_nested_ordered_tasks_chain_predecessors() -> None:
    text = ALL_CONSTRUCTS.replace(
        "wash : subtasks [wipe, dry] at a consecutive: true",
        "wash : subtasks [wipe, dry] at a ordered: true consecutive: true",
    )
    mission = expand_mission(parse(text, "nested.mydsl"))
    assert mission.predecessors["m4/1/0"] == {"m4/0"}
    assert mission.predecessors["m4/1/1"] == {"m4/0", "m4/1/0"}
    assert len(mission.ordered_groups) == 2 * 5
