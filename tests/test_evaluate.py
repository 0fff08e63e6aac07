"""Evaluating robot orders end to end: kanoa evaluate, plans, infeasibility, bad orders files."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import PROBLEMS
from plan_rules import plan_violations

from kanoa.language import parse_file
from kanoa.plan import Plan

ORDERS = PROBLEMS.parent / "orders"
BEST = ORDERS / "hospital-best.yaml"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "runner.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_evaluate_writes_a_valid_plan_and_models(tmp_path, hospital_file) -> None:
    out = run("evaluate", str(hospital_file), str(BEST), "--out", str(tmp_path / "ev"))
    assert out.returncode == 0, out.stderr
    assert "failure probability 0.418442886, idle 1, travel 57" in out.stdout
    folder = tmp_path / "ev"
    assert sorted(p.name for p in folder.iterdir()) == [
        "cluster-1.prism",
        "cluster-1.props",
        "cluster-2.prism",
        "cluster-2.props",
        "cluster-3.prism",
        "cluster-3.props",
        "plan.json",
    ]
    plan = json.loads((folder / "plan.json").read_text())
    assert plan["format"] == "kanoa-plan/1" and plan["feasible"] is True
    assert plan["objectives"] == {
        "failure_probability": pytest.approx(0.418442886, abs=1e-9),
        "idle": 1,
        "travel": 57,
    }
    assert plan["robots"]["r1"][0] == {
        "instance": "m1",
        "type": "move",
        "location": "room1",
        "depart": 0,
        "arrive": 11,
        "start": 12,
        "end": 22,
    }
    assert plan_violations(parse_file(hospital_file), plan) == []
    assert Plan.from_json(plan).to_json() == plan  # what replay --plan reads back
    model = (folder / "cluster-1.prism").read_text()
    assert "module r1" in model and "[m1_joint]" in model and "// order of r1:" in model
    assert 'label "done"' in model and 'rewards "idle"' in model


def test_unreduced_models_give_the_same_objectives(tmp_path, hospital_file) -> None:
    orders = tmp_path / "movers.yaml"
    text = BEST.read_text()
    orders.write_text(text)
    reduced = run("evaluate", str(hospital_file), str(orders), "--out", str(tmp_path / "a"))
    full = run(
        "evaluate", str(hospital_file), str(orders), "--out", str(tmp_path / "b"), "--unreduced"
    )
    assert reduced.returncode == full.returncode == 0, full.stderr
    assert reduced.stdout.splitlines()[-2] == full.stdout.splitlines()[-2]


def test_movers_in_room6_first(tmp_path, hospital_file) -> None:
    orders = tmp_path / "room6.yaml"
    orders.write_text(BEST.read_text().replace("[m1, m2]", "[m2, m1]"))
    out = run("evaluate", str(hospital_file), str(orders), "--out", str(tmp_path / "o"))
    assert out.returncode == 0, out.stderr
    assert "idle 2, travel 56" in out.stdout


def test_infeasible_plan_exits_3_naming_the_constraint(tmp_path, hospital_file) -> None:
    problem = tmp_path / "short.mydsl"
    problem.write_text(
        hospital_file.read_text().replace("time available: 100", "time available: 30")
    )
    out = run("evaluate", str(problem), str(BEST), "--out", str(tmp_path / "o"))
    assert out.returncode == 3
    assert "time available 30 is too short" in out.stderr
    assert "earliest schedule ends at" in out.stderr
    assert not (tmp_path / "o" / "plan.json").exists()
    problem.write_text(
        hospital_file.read_text().replace("time available: 100", "time available: 100\nmax idle: 0")
    )
    out = run("evaluate", str(problem), str(BEST), "--out", str(tmp_path / "o2"))
    assert out.returncode == 3 and "max idle 0 is too small" in out.stderr


BAD_ORDERS = [
    ("unknown robot", "r9: [m1]\n", 1, 1, "unknown robot 'r9'"),
    ("unknown instance", "r1: [m1, m7]\nr2: [m1]\n", 1, 10, "unknown instance 'm7'"),
    ("cannot do", "r1: [m1, m3/0]\n", 1, 10, "robot r1 cannot do m3/0 (notify)"),
    ("too few", "r1: [m1, m2]\nr2: [m2]\n", 1, 6, "m1 needs 2 robot(s), 1 list it"),
    ("missing", "r1: [m1, m2]\nr2: [m1, m2]\n", 1, 1, "instance m3/0 (notify) is in no robot"),
    ("twice", "r1: [m1, m1]\n", 1, 10, "r1 lists m1 twice"),
    ("not a list", "r1: m1\n", 1, 5, "must be a list"),
    ("yaml syntax", "r1: [m1, m2\n", 2, 1, "YAML syntax error"),
    ("not a mapping", "- r1\n", 1, 1, "expected a mapping"),
]


@pytest.mark.parametrize(
    ("name", "text", "line", "column", "message"), BAD_ORDERS, ids=[b[0] for b in BAD_ORDERS]
)
def test_bad_orders_files_give_one_line(
    tmp_path, hospital_file, name, text, line, column, message
) -> None:
    orders = tmp_path / "bad.yaml"
    orders.write_text(text)
    out = run("evaluate", str(hospital_file), str(orders), "--out", str(tmp_path / "o"))
    assert out.returncode == 2, out
    lines = [x for x in out.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in out.stderr
    assert f"{orders}:{line}:{column}:" in lines[0], lines[0]
    assert message in lines[0]
    assert not (tmp_path / "o").exists()  # nothing written for bad input


def test_orders_breaking_a_rule_name_it(tmp_path, hospital_file) -> None:
    orders = tmp_path / "deadlock.yaml"
    orders.write_text(BEST.read_text().replace("r2: [m1, m2]", "r2: [m2, m1]"))
    out = run("evaluate", str(hospital_file), str(orders), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "deadlock" in out.stderr
    orders.write_text(
        BEST.read_text().replace("m3/0, m3/1/0, m3/1/1, m4/0", "m3/0, m3/1/0, m4/0, m3/1/1")
    )
    out = run("evaluate", str(hospital_file), str(orders), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "consecutive" in out.stderr
    # the original tool's semantics did not enforce consecutive groups
    out = run(
        "evaluate",
        str(hospital_file),
        str(orders),
        "--out",
        str(tmp_path / "o"),
        "--semantics",
        "kanoa-2022",
    )
    assert "consecutive" not in out.stderr
