"""Sweep files: the shipped sweeps, what each axis makes, and bad files as one-line errors.

No search runs here: a sweep is only loaded, expanded and checked.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import pytest
from conftest import PROBLEMS, ROOT
from rich.console import Console

from kanoa.language import validate
from kanoa.model import ProblemError, distances, expand_mission, needed_pairs
from kanoa.search import Settings
from runner.sweep import (
    MAX_REPEATS,
    MAX_SEED,
    Variant,
    dry_run_table,
    expand,
    load_sweep,
    process_address_space_mb,
    select_variants,
)

SWEEPS = ROOT / "sweeps"
HOSPITAL = PROBLEMS / "hospital.mydsl"
WAREHOUSE = PROBLEMS / "warehouse.mydsl"


def by_name(variants: list[Variant]) -> dict[str, Variant]:
    return {v.name: v for v in variants}


def sweep_of(tmp_path: Path, text: str, name: str = "s.yaml") -> list[Variant]:
    path = tmp_path / name
    path.write_text(text)
    return expand(load_sweep(path))


# ---- shipped sweeps


@pytest.mark.parametrize(
    ("file", "count"),
    [("smoke.yaml", 4), ("paper.yaml", 18), ("scaling.yaml", 32), ("windows.yaml", 10)],
)
def test_shipped_sweeps_expand_to_valid_uniquely_named_variants(file: str, count: int) -> None:
    variants = expand(load_sweep(SWEEPS / file))
    assert len(variants) == count
    assert len({v.name for v in variants}) == count
    assert len({v.key for v in variants}) == count
    for v in variants:
        validate(v.problem)
        json.dumps(v.params)  # JSON-ready
        assert v.settings.seed == v.seed and v.name.endswith(f"-s{v.seed}")


def test_paper_variants_have_the_papers_sizes() -> None:
    v = by_name(expand(load_sweep(SWEEPS / "paper.yaml")))
    sizes = {
        name: (v[f"{name}-s1"].instance_count, v[f"{name}-s1"].robot_count)
        for name in ("v1", "v2", "v3", "v4", "v5", "hospital")
    }
    assert sizes == {
        "v1": (2, 2),
        "v2": (6, 2),
        "v3": (12, 1),
        "v4": (12, 2),
        "v5": (12, 3),
        "hospital": (14, 5),
    }
    v2 = v["v2-s1"].problem
    assert {i.location for i in expand_mission(v2).instances} == {f"room{k}" for k in range(1, 7)}
    assert all(i.joint for i in expand_mission(v2).instances)
    assert [r.name for r in v["v5-s3"].problem.robots] == ["r3", "r4", "r5"]
    assert v["v5-s3"].seed == 3


def test_scaling_covers_6_to_48_instances_and_2_to_12_robots() -> None:
    variants = expand(load_sweep(SWEEPS / "scaling.yaml"))
    v = by_name(variants)
    assert min(x.instance_count for x in variants) == 6
    assert max(x.instance_count for x in variants) >= 48
    assert min(x.robot_count for x in variants) == 2
    assert max(x.robot_count for x in variants) >= 12
    assert (
        v["wings-tasks8-robots8-t40-s1"].instance_count,
        v["wings-tasks8-robots8-t40-s1"].robot_count,
    ) == (48, 16)
    assert (
        v["fleet-robots12-t100-s1"].instance_count,
        v["fleet-robots12-t100-s1"].robot_count,
    ) == (12, 12)
    assert v["load-tasks8-t240-s1"].instance_count == 48
    assert v["chains-depth8-t120-s1"].instance_count == 48
    times = {x.problem.constraints.time_available for x in variants if x.name.startswith("wings")}
    assert times == {40, 100}


def test_smoke_sweep_is_small() -> None:
    variants = expand(load_sweep(SWEEPS / "smoke.yaml"))
    assert all(v.instance_count <= 6 and v.settings.generations <= 5 for v in variants)
    assert {v.problem_file for v in variants} == {
        str(SWEEPS / "problems" / "hospital.mydsl"),
        str(SWEEPS / "problems" / "warehouse.mydsl"),
    }


def test_dry_run_table_renders() -> None:
    variants = expand(load_sweep(SWEEPS / "paper.yaml"))
    console = Console(record=True, width=200)
    console.print(dry_run_table(variants))
    text = console.export_text()
    assert "hospital-s2" in text and "generations" in text and "kanoa" in text
    row = next(line for line in text.splitlines() if "v3-s1" in line)
    assert row.split("│")[2].strip() == "12" and row.split("│")[3].strip() == "1"


def test_dry_run_table_shows_each_variants_settings_in_its_cells(tmp_path: Path) -> None:
    """One row per variant: its constraints ("-" for none), strategy and sizes, numbers
    right-aligned under their headings."""
    variants = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
variants:
  - name: a
    constraints: {{max_idle: 20}}
    search: {{strategy: pool, population: 12, generations: 3}}
  - name: b
    search: {{strategy: direct, population: 7, generations: 4}}
""",
    )
    console = Console(file=io.StringIO(), width=300)
    console.print(dry_run_table(variants))
    lines = console.file.getvalue().splitlines()
    header = next(line for line in lines if "time available" in line).split("┃")[1:-1]
    headings = [h.strip() for h in header]
    rows = {}
    for line in lines:
        parts = line.split("│")[1:-1]
        if len(parts) == len(headings):
            rows[parts[0].strip()] = dict(zip(headings, parts, strict=True))
    a, b = rows["a-s1"], rows["b-s1"]
    shown = ("time available", "max idle", "strategy", "population", "generations")
    assert [a[h].strip() for h in shown] == ["100", "20", "pool", "12", "3"]
    assert [b[h].strip() for h in shown] == ["100", "-", "direct", "7", "4"]
    width = len(header[headings.index("time available")])
    assert a["time available"] == "100".rjust(width - 1) + " "  # right-aligned
    assert a["strategy"] == " " + "pool".ljust(len(a["strategy"]) - 1)
    for h in ("instances", "robots", "max idle", "population", "generations", "seed"):
        assert a[h] == a[h].strip().rjust(len(a[h]) - 1) + " ", h  # numbers right-aligned
    for h in ("variant", "strategy", "semantics"):
        assert a[h] == " " + a[h].strip().ljust(len(a[h]) - 1), h  # words left-aligned


def test_only_selects_by_glob_with_the_seed_or_without_in_the_sweeps_order() -> None:
    variants = expand(load_sweep(SWEEPS / "paper.yaml"))
    names = [v.name for v in variants]
    assert [v.name for v in select_variants(variants, [])] == names
    assert [v.name for v in select_variants(variants, ["v1"])] == ["v1-s1", "v1-s2", "v1-s3"]
    picked = select_variants(variants, ["hospital-s2", "v[23]-s1", "v3"])  # overlapping
    assert [v.name for v in picked] == ["v2-s1", "v3-s1", "v3-s2", "v3-s3", "hospital-s2"]
    # a pattern matches the whole name: "v" alone is no prefix, "s1" no suffix
    for pattern in ("v", "s1", "V1", "hospital-s"):
        with pytest.raises(ProblemError) as e:
            select_variants(variants, ["v1", pattern])
        assert (e.value.file, e.value.pos) == (f"--only {pattern}", None)
        assert str(e.value).endswith(
            "matches no variant (the variants: hospital, v1, v2, v3, v4, v5)"
        ), str(e.value)


# ---- what the axes make


def test_defaults_one_variant_named_after_the_problem(tmp_path: Path) -> None:
    [v] = sweep_of(tmp_path, f"problem: {HOSPITAL}\n")
    assert v.name == "hospital-s1" and v.instance_count == 14 and v.robot_count == 5
    s = v.settings
    assert (s.strategy, s.population, s.generations, s.jobs, v.semantics) == (
        "direct",
        Settings().population,
        100,
        1,
        "kanoa",
    )
    assert v.process_seconds is None and v.memory_limit_mb is None
    assert v.params["problem"] == str(HOSPITAL) and len(v.params["problem_sha256"]) == 64


def test_replicate_at_existing_copies_mission_tasks_in_place(tmp_path: Path) -> None:
    [v] = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
variants: [{{name: c, mission: [m1, m3], axes: {{tasks: {{replicate: [3]}}}}}}]
""",
    )
    assert v.name == "c-tasks3-s1"
    assert [m.name for m in v.problem.mission] == ["m1", "m3", "m1_2", "m3_2", "m1_3", "m3_3"]
    mission = expand_mission(v.problem)
    assert len(mission.instances) == 3 * (1 + 3)
    assert mission.instance["m3_3/1/0"].location == "room2"
    assert mission.instance["m1_2"].joint
    assert v.params["axes"]["tasks"] == {"mission": ["m1", "m3"], "replicate": 3, "at": "existing"}


def test_replicate_at_generated_builds_wings_with_given_distances(tmp_path: Path) -> None:
    [v] = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
axes:
  tasks: {{replicate: [2], at: generated, mission: [m3, m4]}}
  robots: {{clone: [r3], times: [6], at: generated}}
""",
    )
    p = v.problem
    loc = p.location
    assert (loc["room2_2"].x - loc["room2"].x, loc["room2_2"].y - loc["room2"].y) == (16, 0)
    assert (loc["dock3_5"].x - loc["dock3"].x, loc["dock3_5"].y - loc["dock3"].y) == (0, 17)
    m = expand_mission(p)
    assert m.instance["m4_2/1/1"].location == "room3_2"
    assert p.robot["r3_6"].start == "dock3_6" and len(p.robots) == 5 + 5
    table = distances(p, needed_pairs(p, m.sites))
    assert set(table.source.values()) <= {"given", "same"}
    assert table("room2", "room3_2") == p.path[("room2", "room3")] + 16
    assert table("room2_2", "room3_2") == p.path[("room2", "room3")]
    assert table("dock3_6", "room2_2") == p.path[("dock3", "room2")] + 17  # wing 6 below wing 2


def test_clone_copies_capabilities_at_given_starts(tmp_path: Path) -> None:
    [v] = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
axes: {{robots: {{clone: [r1, r5], times: [3], at: [room1, room6]}}}}
""",
    )
    p = v.problem
    assert [r.name for r in p.robots] == [
        "r1",
        "r2",
        "r3",
        "r4",
        "r5",
        "r1_2",
        "r5_2",
        "r1_3",
        "r5_3",
    ]
    assert p.robot["r5_3"].capabilities == p.robot["r5"].capabilities
    assert p.robot["r5_3"].velocity == 2.0
    assert (p.robot["r1_2"].start, p.robot["r1_3"].start) == ("room1", "room6")
    assert p.capable_robots("move") == ("r1", "r2", "r1_2", "r1_3")


def test_constraint_axes_and_edits(tmp_path: Path) -> None:
    variants = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
variants:
  - name: m
    mission: [m1, m2, m3]
    constraints: {{max_idle: 20, all_deployed: false, min_success: 0.1}}
    axes:
      robots: {{clone: [r1], times: [3]}}
      robots_needed: [2, 3, 4]
      max_idle: [5, 50]
""",
    )
    assert [v.name for v in variants] == [
        f"m-robots3-need{n}-idle{i}-s1" for n in (2, 3, 4) for i in (5, 50)
    ]
    v = by_name(variants)["m-robots3-need4-idle50-s1"]
    assert v.problem.task["move"].robots_needed == 4
    assert v.problem.task["notify"].robots_needed == 1
    assert v.problem.constraints.max_idle == 50 and v.problem.constraints.min_success == 0.1
    assert v.params["axes"]["robots_needed"] == {"tasks": ["move"], "value": 4}
    assert v.params["edits"]["constraints"]["max_idle"] == 20


def test_a_robots_needed_axis_sets_the_types_it_names(tmp_path: Path) -> None:
    """Named types: those get the value (notify, one robot each by default), and the mission's
    joint type (move) keeps its own."""
    [v] = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
axes: {{robots_needed: {{tasks: [notify], values: [3]}}}}
""",
    )
    assert v.problem.task["notify"].robots_needed == 3
    assert v.problem.task["move"].robots_needed == 2
    assert v.params["axes"]["robots_needed"] == {"tasks": ["notify"], "value": 3}


def test_chain_depth_nests_ordered_copies(tmp_path: Path) -> None:
    [v1, v3] = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
variants: [{{name: c, axes: {{chain_depth: {{mission: [m1, m3], values: [1, 3]}}}}}}]
""",
    )
    assert v1.problem.mission == load_sweep_problem()
    m = expand_mission(v3.problem)
    assert len(m.instances) == 14 + 2 * 1 + 2 * 3
    assert v3.problem.task["move_chain3"].subtasks == ("move", "move_chain2")
    assert m.instance["m1/1/1"].location == "room1" and m.instance["m1/1/1"].joint
    assert m.predecessors["m1/1/0"] == {"m1/0"}
    assert m.predecessors["m3/1/1/1/0"] >= {"m3/1/1/0", "m3/1/0/0", "m3/0/0"}  # third job
    assert m.predecessors["m3/1/0/0"] == {"m3/0/0", "m3/0/1/0", "m3/0/1/1"}


def test_window_width_widens_the_windows_and_their_copies(tmp_path: Path) -> None:
    [v4, v10] = sweep_of(
        tmp_path,
        f"""
problem: {PROBLEMS / "hospital-meals.mydsl"}
variants:
  - name: lunch
    axes: {{tasks: {{replicate: [2], mission: [m7]}}, window_width: [4, 10]}}
""",
    )
    windows = {m.name: m.window for m in v4.problem.mission if m.window}
    assert windows == {"m4": (0, 4), "m7": (40, 44), "m8": (40, 44), "m7_2": (40, 44)}
    assert {m.name: m.window for m in v10.problem.mission if m.window}["m7_2"] == (40, 50)
    assert v4.name == "lunch-tasks2-window4-s1"
    assert v4.params["axes"]["window_width"] == {"mission": None, "width": 4}


def load_sweep_problem() -> tuple:
    from kanoa.language import parse_file

    return parse_file(HOSPITAL).mission


def test_product_zip_and_groups(tmp_path: Path) -> None:
    axes = """
  tasks: {replicate: [1, 2]}
  robots: {clone: [r3], times: [1, 2]}
  time_available: [50, 60, 70]"""
    product = sweep_of(tmp_path, f"problem: {HOSPITAL}\naxes:{axes}\n", "p.yaml")
    assert [v.name for v in product][:4] == [
        "hospital-tasks1-robots1-t50-s1",
        "hospital-tasks1-robots1-t60-s1",
        "hospital-tasks1-robots1-t70-s1",
        "hospital-tasks1-robots2-t50-s1",
    ]
    assert len(product) == 12
    grouped = sweep_of(
        tmp_path, f"problem: {HOSPITAL}\naxes:\n  combine: [[tasks, robots]]{axes}\n", "g.yaml"
    )
    assert [v.name for v in grouped] == [
        f"hospital-tasks{k}-robots{k}-t{t}-s1" for k in (1, 2) for t in (50, 60, 70)
    ]
    zipped = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
axes:
  combine: zip
  max_idle: [5, 6]
  time_available: [50, 60]
""",
        "z.yaml",
    )
    assert [v.name for v in zipped] == ["hospital-idle5-t50-s1", "hospital-idle6-t60-s1"]
    assert zipped[1].problem.constraints.max_idle == 6


def test_seeds_repeats_and_overrides(tmp_path: Path) -> None:
    variants = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
repeats: 2
search: {{population: 10, generations: 5, semantics: kanoa-2022}}
limits: {{time: 30, memory: 512}}
variants:
  - {{name: a}}
  - {{name: b, seeds: [7], search: {{generations: 9, strategy: pool}}, limits: {{time: 5}}}}
""",
    )
    assert [v.name for v in variants] == ["a-s1", "a-s2", "b-s7"]
    b = variants[2]
    assert (b.settings.strategy, b.settings.population, b.settings.generations) == ("pool", 10, 9)
    assert (b.semantics, b.seed, b.settings.seed) == ("kanoa-2022", 7, 7)
    assert (b.process_seconds, b.memory_limit_mb) == (5.0, 512)
    assert variants[0].key != variants[1].key


def test_seeds_span_numpys_range_and_repeats_up_to_the_bound(tmp_path: Path) -> None:
    variants = sweep_of(
        tmp_path,
        f"""
problem: {HOSPITAL}
seeds: [0, {MAX_SEED}]
variants:
  - {{name: a}}
  - {{name: b, repeats: {MAX_REPEATS}}}
""",
    )
    assert [v.name for v in variants[:2]] == ["a-s0", f"a-s{MAX_SEED}"]
    assert [v.settings.seed for v in variants[:2]] == [0, 4294967295]
    assert [v.seed for v in variants[2:]] == list(range(1, 1001))


def test_memory_limits_must_be_above_the_processs_start(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    text = f"problem: {HOSPITAL}\nlimits: {{time: 9, memory: «1»}}\n"
    clean, line, column = at(text)
    path.write_text(clean)
    assert load_sweep(path).specs[0].limits["memory"] == 1  # no floor given: no check
    with pytest.raises(ProblemError) as caught:
        load_sweep(path, memory_floor_mb=500)
    assert str(caught.value) == (
        f"{path}:{line}:{column}: limits.memory 1 MiB is not above the 500 MiB of address space "
        "a variant's process starts with; give more (or leave the limit out)"
    )
    text = f"problem: {HOSPITAL}\nvariants:\n  - name: a\n    limits: {{memory: «500»}}\n"
    clean, line, column = at(text)
    path.write_text(clean)
    with pytest.raises(ProblemError) as caught:
        load_sweep(path, memory_floor_mb=500)
    assert str(caught.value).startswith(
        f"{path}:{line}:{column}: variants[0].limits.memory 500 MiB is not above the 500 MiB"
    )
    path.write_text(clean.replace("500", "4096"))
    [v] = expand(load_sweep(path, memory_floor_mb=500))
    assert v.memory_limit_mb == 4096
    assert expand(load_sweep(path, memory_floor_mb=0))  # 0: the size is unknown, no check


def test_process_address_space_is_this_processs_vmsize() -> None:
    status = Path("/proc/self/status")
    if not status.exists():
        assert process_address_space_mb() == 0
        return
    # the interpreter with kanoa's modules: some hundred MiB, and not a made-up number
    assert 50 < process_address_space_mb() < 1_000_000


def test_anchors_and_merges(tmp_path: Path) -> None:
    text = f"""
problem: {HOSPITAL}
variants:
  - &base {{name: a, mission: [m3], robots: [r3]}}
  - <<: *base
    name: b
    search: {{population: 6}}
"""
    a, b = sweep_of(tmp_path, text)
    assert (b.name, b.robot_count, b.instance_count, b.settings.population) == ("b-s1", 1, 3, 6)
    assert a.settings.population == Settings().population
    clean, line, column = at(text.replace("population", "«populaton»"))
    (tmp_path / "bad.yaml").write_text(clean)
    with pytest.raises(ProblemError, match=f"bad.yaml:{line}:{column}: unknown key 'populaton'"):
        load_sweep(tmp_path / "bad.yaml")


def test_key_is_stable_across_loads(tmp_path: Path) -> None:
    first = expand(load_sweep(SWEEPS / "smoke.yaml"))
    again = expand(load_sweep(SWEEPS / "smoke.yaml"))
    assert [v.key for v in first] == [v.key for v in again]
    assert [v.name for v in first] == [v.name for v in again]


# ---- bad sweep files: one line naming file, line, column and key


def at(text: str) -> tuple[str, int, int]:
    """Text without the «» markers, and the 1-based line and column of the marked token."""
    before = text[: text.index("«")]
    line = before.count("\n") + 1
    column = len(before) - (before.rfind("\n") + 1) + 1
    return text.replace("«", "").replace("»", ""), line, column


H = str(HOSPITAL)
W = str(WAREHOUSE)
M = str(PROBLEMS / "hospital-meals.mydsl")
BAD = [
    (f"problem: {H}\n«populaton»: 3\n", "unknown key 'populaton' (expected one of: name,"),
    (
        f"problem: {H}\nvariants:\n  - name: a\n    search: {{«populaton»: 10}}\n",
        "unknown key 'populaton' in variants[0].search (expected one of: strategy,",
    ),
    (
        f"problem: {H}\nsearch:\n  population: «ten»\n",
        "wrong type for 'population' in search: expected an integer, got a string ('ten')",
    ),
    (f"problem: {H}\nseeds: «3»\n", "wrong type for 'seeds': expected a list of integers"),
    (
        f"problem: {H}\nlimits: {{time: «{{s: 5}}»}}\n",
        "wrong type for 'time' in limits: expected a number, got a mapping",
    ),
    (
        f"problem: {H}\nvariants:\n  - name: a\n    constraints: {{all_deployed: «yes please»}}\n",
        "wrong type for 'all_deployed' in variants[0].constraints: expected true or false",
    ),
    ("problem: «nope.mydsl»\n", "problem file 'nope.mydsl' not found"),
    (
        "search: {population: 4}\nvariants:\n  - «name»: a\n",
        "missing key 'problem' in variants[0] (and no sweep-level 'problem')",
    ),
    (
        f"problem: {H}\nvariants:\n  - {{name: a, mission: [m1, «m9»]}}\n",
        "unknown mission task 'm9' in variants[0].mission (mission tasks of hospital.mydsl: m1,",
    ),
    (
        f"problem: {H}\nvariants:\n  - {{name: a, robots: [r1, «r9»]}}\n",
        "unknown robot 'r9' in variants[0].robots",
    ),
    (
        f"problem: {H}\nvariants:\n  - {{name: a, mission: «[]»}}\n",
        "'mission' in variants[0]: an empty list empties the mission",
    ),
    (
        f"problem: {H}\nvariants:\n  - {{name: a, robots: «[]»}}\n",
        "'robots' in variants[0]: an empty list leaves no robot",
    ),
    (
        f"problem: {H}\naxes:\n  tasks: {{replicate: [«0», 2]}}\n",
        "axes.tasks.replicate[0] must be at least 1, not 0 (0 would empty the mission",
    ),
    (
        f"problem: {H}\naxes:\n  robots: {{times: [1, «-2»]}}\n",
        "axes.robots.times[1] must be at least 1, not -2 (0 would leave no robot",
    ),
    (f"problem: {H}\nrepeats: «0»\n", "'repeats' must be at least 1, not 0"),
    (f"problem: {H}\nrepeats: «1001»\n", "'repeats' must be at most 1000, not 1001"),
    (
        f"problem: {H}\nvariants:\n  - {{name: a, repeats: «5000»}}\n",
        "'repeats' in variants[0] must be at most 1000, not 5000",
    ),
    (
        f"problem: {H}\nseeds: [1, «4294967296»]\n",
        "seeds[1] must be in 0..4294967295 (numpy's seeds, as kanoa solve --seed), not 4294967296",
    ),
    (
        f"problem: {H}\nvariants:\n  - name: a\n    seeds: [«-1»]\n",
        "variants[0].seeds[0] must be in 0..4294967295",
    ),
    (
        f"problem: {H}\nsearch: {{generations: «-5»}}\n",
        "'generations' in search must be at least 1, not -5",
    ),
    (f"problem: {H}\nlimits: {{time: «0»}}\n", "'time' in limits must be a positive number, not 0"),
    (
        f"problem: {H}\nvariants:\n  - name: a\n    limits: {{memory: «-512»}}\n",
        "'memory' in variants[0].limits must be at least 1, not -512",
    ),
    (
        f"problem: {H}\naxes:\n  robots_needed: [2, «3»]\n",
        "robots_needed 3 for 'move' in variant 'hospital' is more than the 2 robots that can do it "
        "(r1, r2)",
    ),
    (
        f"problem: {H}\nvariants:\n  - name: a\n"
        "    constraints: {robots_needed: «{move: 3}»}\n",
        "variant 'a': 'move' needs 3 robots but only 2 can do it (r1, r2)",
    ),
    (
        f"problem: {H}\nvariants:\n  - name: a\n"
        "    constraints: {robots_needed: {move: «0»}}\n",
        "'move' in variants[0].constraints.robots_needed must be at least 1, not 0",
    ),
    (
        f"problem: {H}\nvariants:\n  - name: a\n    mission: [m1, m3]\n    robots: «[r3, r4]»\n",
        "variant 'a': no robot can do 'move' (robots: r3, r4)",
    ),
    (
        f"problem: {H}\naxes:\n  combine: «zip»\n  max_idle: [1, 2]\n  time_available: [9]\n",
        "zipped axes need the same number of values: max_idle has 2, time_available has 1",
    ),
    (
        f"problem: {H}\nsearch: {{strategy: «random»}}\n",
        "unknown value 'random' for 'strategy' in search "
        "(expected one of: direct, pool, exhaustive, exact)",
    ),
    (f"problem: {H}\nseeds: [1]\n«repeats»: 2\n", "give either 'seeds' or 'repeats'"),
    (
        f"problem: {H}\nvariants:\n  - name: a\n  - name: «a»\n",
        "variant name 'a' is used twice (first in variants[0])",
    ),
    (
        f"problem: {H}\nvariants:\n  - name: «a/b»\n",
        "'a/b' is not a filesystem-safe name for 'name' in variants[0]",
    ),
    (
        f"problem: {H}\naxes: {{combine: [«time»], time_available: [5]}}\n",
        "combine names 'time', which is not an axis here (axes: time_available)",
    ),
    (
        f"problem: {H}\naxes: {{robots: {{clone: [r1, «r7»], times: [2]}}}}\n",
        "unknown robot 'r7' in axes.robots.clone for variant 'hospital'",
    ),
    (
        f"problem: {H}\naxes: {{window_width: [«5»]}}\n",
        "window_width: the mission has no time window to widen",
    ),
    (
        f"problem: {M}\naxes: {{window_width: {{mission: [m7, m1], values: [«5»]}}}}\n",
        "window_width: mission task 'm1' has no time window to widen",
    ),
    (
        f"problem: {M}\naxes: {{window_width: {{mission: [m7, «m9»], values: [5]}}}}\n",
        "unknown mission task 'm9' in axes.window_width.mission for variant 'hospital-meals'",
    ),
    (
        f"problem: {W}\naxes: {{chain_depth: [1, «2»]}}\n",
        "chain_depth: cannot chain mission task 'm2': its per-subtask locations",
    ),
    (
        f"problem: {H}\nvariants:\n  - name: a\n    «name»: b\n",
        "duplicate key 'name' in variants[0]",
    ),
    (f"problem: {H}\nvariants: [{{name: a}}\n«»", "YAML syntax error: expected ',' or ']'"),
]


@pytest.mark.parametrize(("text", "message"), BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_sweep_is_one_line_at_the_key(tmp_path: Path, text: str, message: str) -> None:
    clean, line, column = at(text)
    path = tmp_path / "bad.yaml"
    path.write_text(clean)
    with pytest.raises(ProblemError) as caught:
        load_sweep(path)
    error = caught.value
    assert "\n" not in str(error)
    assert str(error).startswith(f"{path}:{line}:{column}: "), str(error)
    assert message in error.message, error.message


def test_bad_problem_file_reports_its_own_position(tmp_path: Path) -> None:
    problem = tmp_path / "bad.mydsl"
    problem.write_text(
        HOSPITAL.read_text().replace(
            "m4: compound task patient at room3", "m4: compound task patient at room9"
        )
    )
    path = tmp_path / "s.yaml"
    path.write_text("problem: bad.mydsl\n")
    with pytest.raises(ProblemError) as caught:
        load_sweep(path)
    line = next(i for i, x in enumerate(problem.read_text().splitlines(), 1) if "room9" in x)
    column = problem.read_text().splitlines()[line - 1].index("room9") + 1
    assert str(caught.value) == f"{problem}:{line}:{column}: unknown location 'room9'"


def test_unreadable_problem_and_empty_sweep(tmp_path: Path) -> None:
    (tmp_path / "dir.mydsl").mkdir()
    path = tmp_path / "s.yaml"
    path.write_text("name: x\nproblem: dir.mydsl\n")
    with pytest.raises(ProblemError, match=r"s\.yaml:2:10: problem file 'dir.mydsl' not found"):
        load_sweep(path)
    path.write_text("# nothing\n")
    with pytest.raises(ProblemError, match=r"s\.yaml:1:1: empty sweep file"):
        load_sweep(path)
    with pytest.raises(ProblemError, match="cannot read sweep file"):
        load_sweep(tmp_path / "missing.yaml")


def test_references_exact_or_a_front_file(tmp_path: Path) -> None:
    front = tmp_path / "front.csv"
    front.write_text("failure_probability,idle,travel\n0.3439,1,33\n")
    head = f"problem: {PROBLEMS / 'hospital.mydsl'}\nreference: exact\nvariants:\n"
    movers = "    mission: [m1, m2]\n    robots: [r1, r2]\n"
    variants = sweep_of(
        tmp_path,
        head + "  - name: a\n" + movers + "  - name: b\n    reference: front.csv\n" + movers,
    )
    a, b = by_name(variants)["a-s1"], by_name(variants)["b-s1"]
    assert (a.reference, a.params["reference"]) == ("exact", "exact")
    assert b.reference == str(front) and len(b.params["reference"]) == 64  # its sha256
    bad = [
        ("reference: absent.csv\n", "2:12: reference front 'absent.csv'"),
        ("reference: 3\n", "2:12: wrong type for 'reference'"),
        (
            "reference: front.csv\naxes: {time_available: [50, 100]}\n",
            "2:12: a reference front file fits one problem",
        ),
    ]
    for text, message in bad:
        path = tmp_path / "bad.yaml"
        path.write_text(f"problem: {PROBLEMS / 'hospital.mydsl'}\n{text}")
        with pytest.raises(ProblemError) as e:
            load_sweep(path)
        assert message in str(e.value), str(e.value)


def test_generated_places_with_work_areas_are_refused_at_the_at_key(tmp_path: Path) -> None:
    problem = tmp_path / "areas.mydsl"
    problem.write_text(
        HOSPITAL.read_text().replace(
            "    time available: 100", "    time available: 100\n    all robots work in x leq 20"
        )
    )
    from kanoa.language import parse_file

    assert parse_file(problem).constraints.areas  # the line is a work area
    text = f"problem: {problem}\naxes: {{tasks: {{replicate: [2], at: «generated»}}}}\n"
    clean, line, column = at(text)
    path = tmp_path / "s.yaml"
    path.write_text(clean)
    with pytest.raises(ProblemError) as caught:
        load_sweep(path)
    assert str(caught.value) == (
        f"{path}:{line}:{column}: at: generated cannot be combined with work areas (the problem "
        "has 1); use at: existing"
    )


def test_resume_keys_change_with_the_problem_file_a_setting_and_the_code(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What decides that a recording is of this variant (runner/execute/schedule.py: the
    params, with the problem file's hash, and the code version): the same files give the same
    keys; one byte more in the problem file, another setting, or a changed source of the
    pipeline (a module in one of its packages too) give others; a reader's source does not."""
    from runner.execute import provenance

    problem = tmp_path / "p.mydsl"
    problem.write_text(HOSPITAL.read_text())
    sweep = tmp_path / "s.yaml"

    def keys(population: int) -> list[str]:
        sweep.write_text(
            f"name: s\nproblem: p.mydsl\nsearch: {{population: {population}, generations: 2}}\n"
        )
        return [v.key for v in expand(load_sweep(sweep))]

    first = keys(8)
    assert keys(8) == first
    assert keys(10) != first
    problem.write_text(HOSPITAL.read_text() + "\n")
    assert keys(8) != first

    code = tmp_path / "code"
    for name in ("kanoa", "runner"):
        shutil.copytree(ROOT / name, code / name, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(provenance, "ROOT", code)
    version = provenance.code_version()
    assert provenance.code_version() == version
    (code / "runner" / "report" / "table.py").write_text("# a reader\n", "utf-8")
    assert provenance.code_version() == version
    (code / "kanoa" / "engines").mkdir()
    (code / "kanoa" / "engines" / "new.py").write_text("x = 1\n")
    assert provenance.code_version() != version


def test_a_variant_name_too_long_for_its_file_is_refused_at_its_key(tmp_path: Path) -> None:
    """A recording is NAME.mcap(.partial): a name past 200 characters would fail when its
    file is opened, after the work; it is refused when the sweep is read, at its key (axis
    tags and the seed count)."""
    path = tmp_path / "long.yaml"
    path.write_text(
        f"problem: {H}\nvariants:\n  - name: {'v' * 195}\n    axes: {{tasks: {{replicate: [2]}}}}\n"
    )
    with pytest.raises(ProblemError) as caught:
        expand(load_sweep(path))
    assert str(caught.value) == (
        f"{path}:3:11: variant name {('v' * 40)!r}... is 205 characters long: at most 200 fit "
        "in its recording's file name"
    )
    path.write_text(f"problem: {H}\nvariants:\n  - name: {'v' * 197}\n")
    (variant,) = expand(load_sweep(path))  # and its seed tag: 200 characters
    assert variant.name == "v" * 197 + "-s1"
