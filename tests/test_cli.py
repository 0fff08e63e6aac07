"""The `kanoa` command end to end, as a user runs it."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys

from cli_run import kanoa as run
from cli_run import kanoa_process
from conftest import PROBLEMS

from runner.cli import build_parser


def test_check_hospital_summary() -> None:
    # its speed (the target: under 2 s with start-up) is measured by `make bench`
    out = kanoa_process("check", str(PROBLEMS / "hospital.mydsl"))
    assert out.returncode == 0, out.stderr
    for heading in (
        "Locations",
        "Robots",
        "Task types",
        "Task instances",
        "Constraints",
        "Distances",
        "Allocations: 531,441 valid",
    ):
        assert heading in out.stdout
    assert "14 instances (2 joint)" in out.stdout
    assert "m3/1/0" in out.stdout and out.stderr == ""
    # the clusters of one allocation: the movers together, the cleaners (all three or fewer)
    rows = [x for x in out.stdout.splitlines() if x.startswith("│") and ":r" in x]
    assert "r1, r2" in rows[0] and "m1:r1+r2 m2:r1+r2" in rows[0]
    assert all(name in out.stdout.split("m1:r1+r2 m2:r1+r2")[1] for name in ("m3/0:", "m6/1/1:"))


def test_check_rejects_a_time_available_no_plan_can_meet(tmp_path) -> None:
    """`time available: 0`, and any bound under which some instance has too few robots able
    to reach and finish it (the candidacy bound): an error at the constraint's line. The
    hospital's joint move m1 ends at 21 at the earliest for r1 and 22 for r2, so 21 is
    refused and 22 accepted."""
    text = (PROBLEMS / "hospital.mydsl").read_text()
    line = next(k for k, x in enumerate(text.splitlines(), 1) if "time available" in x)
    for limit, expected in (
        (
            0,
            "time available 0: no plan can meet it: m1 needs 2 robots finishing by then; 0 can "
            "(the first to finish is r1, at 21) (and 13 more instances)",
        ),
        (
            21,
            "time available 21: no plan can meet it: m1 needs 2 robots finishing by then; 1 "
            "can (the first to finish is r1, at 21) (and 1 more instance)",
        ),
        (22, None),
    ):
        path = tmp_path / f"hospital-{limit}.mydsl"
        path.write_text(re.sub(r"time available: \d+", f"time available: {limit}", text))
        out = run("check", str(path))
        if expected is None:
            assert out.returncode == 0, out.stderr
            continue
        assert out.returncode == 2 and out.stdout == ""
        assert out.stderr.strip() == f"error: {path}:{line}:21: {expected}"


def test_check_warehouse_marks_roadmap_distances() -> None:
    out = run("check", str(PROBLEMS / "warehouse.mydsl"))
    assert out.returncode == 0, out.stderr
    assert "28*" in out.stdout  # dock -> packing, around both racks
    # another roadmap seed: another roadmap, the same rounded-up distances here
    seeded = run("check", str(PROBLEMS / "warehouse.mydsl"), "--roadmap-seed", "7")
    assert seeded.returncode == 0 and seeded.stdout == out.stdout
    bad = run("check", str(PROBLEMS / "warehouse.mydsl"), "--roadmap-seed", "0")
    assert bad.returncode == 2 and "--roadmap-seed" in bad.stderr and bad.stdout == ""


def dominates(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all(x <= y for x, y in zip(a, b, strict=True)) and a != b


def test_solve_in_the_papers_configuration(tmp_path) -> None:
    out = tmp_path / "paper"
    paper = ["--strategy", "pool", "--allocations", "30", "--orders", "10"]
    paper += ["--semantics", "kanoa-2022", "--out", str(out)]
    paper += ["--generations", "4"]  # the paper's pool, fewer generations: a minute saved in CI
    done = subprocess.run(
        [sys.executable, "-m", "runner.cli", "solve", str(PROBLEMS / "hospital.mydsl"), *paper],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr

    def vector(row: dict[str, str]) -> tuple[float, float, float]:
        # failure probabilities told apart at 9 digits, as the front does
        return (
            round(float(row["failure_probability"]), 9),
            float(row["idle"]),
            float(row["travel"]),
        )

    front = [vector(r) for r in csv.DictReader((out / "pareto.csv").open())]
    candidates = list(csv.DictReader((out / "candidates.csv").open()))
    feasible = [vector(r) for r in candidates if r["feasible"] == "1"]
    expected = {p for p in feasible if not any(dominates(q, p) for q in feasible)}
    assert front and len(front) == len(set(front))
    assert set(front) == expected
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["candidates"], summary["feasible"]) == (len(candidates), len(feasible))
    # objectives rounded as in pareto.csv (this run once wrote travel 111.99999999999999)
    assert [v[1:] for v in summary["front"]] == [list(v[1:]) for v in front]
    assert all(x == round(x) for v in summary["front"] for x in v[1:])


def test_the_builder_option_offers_kanoa_mdps_builders() -> None:
    """--builder's choices and default, spelled out in runner/cli.py, are kanoa.mdp's."""
    from kanoa.mdp import BUILDERS, DEFAULT_BUILDER

    for command in ("evaluate", "solve"):
        files = ["p.mydsl", "o.yaml"] if command == "evaluate" else ["p.mydsl"]
        assert build_parser().parse_args([command, *files]).builder == DEFAULT_BUILDER
        for builder in BUILDERS:
            assert build_parser().parse_args([command, *files, "--builder", builder])
        refused = run(command, *files, "--builder", "nope")
        assert refused.returncode == 2
        assert ", ".join(repr(b) for b in BUILDERS) in refused.stderr, refused.stderr
