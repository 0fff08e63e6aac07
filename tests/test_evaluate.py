"""Evaluating robot orders end to end: kanoa evaluate, plans, infeasibility, bad orders files."""

from __future__ import annotations

import json

import pytest
from cli_run import kanoa as run
from cli_run import kanoa_process
from conftest import PROBLEMS
from plan_rules import plan_violations

from kanoa.language import parse_file
from kanoa.schedule import Plan

ORDERS = PROBLEMS.parent / "orders"
BEST = ORDERS / "hospital-best.yaml"


def test_evaluate_writes_a_valid_plan_and_models(tmp_path, hospital_file) -> None:
    out = kanoa_process("evaluate", str(hospital_file), str(BEST), "--out", str(tmp_path / "ev"))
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
        "evaluation.json",  # marks the folder as a kanoa evaluate result
        "gantt.png",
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
    # the movers' joint moves cannot end before 37 (r3's cleaning is too long as well: the
    # first cluster is named)
    assert out.stderr == (
        "infeasible: cluster r1, r2: time available 30 is too short "
        "(the earliest schedule ends at 37)\n"
    )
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
    ("nested list", "r1: [m1, [m2]]\n", 1, 10, "expected an instance id in the order of r1"),
    # rule errors point at the robot and item they name
    (
        "ordered",
        BEST.read_text().replace("m3/0, m3/1/0, m3/1/1", "m3/1/0, m3/1/1, m3/0"),
        4,
        6,
        "ordered rule: r3 does m3/1/0 before m3/0",
    ),
    (
        "consecutive",
        BEST.read_text().replace("m3/0, m3/1/0, m3/1/1, m4/0", "m3/0, m3/1/0, m4/0, m3/1/1"),
        4,
        20,
        "consecutive rule: r3 does m3/1/0 and m3/1/1",
    ),
    (
        "deadlock",
        BEST.read_text().replace("r2: [m1, m2]", "r2: [m2, m1]"),
        2,
        6,
        "deadlock rule: no schedule can follow these orders: r1 does m1 before m2",
    ),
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
    assert "tag:yaml.org" not in lines[0]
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
    # the original tool's semantics did not enforce consecutive groups: the same orders are
    # a feasible plan there (r3 goes to room 4 between floor and sanitising of room 3)
    out = run(
        "evaluate",
        str(hospital_file),
        str(orders),
        "--out",
        str(tmp_path / "o"),
        "--semantics",
        "kanoa-2022",
    )
    assert out.returncode == 0, out.stderr
    assert "feasible: failure probability 0.418442886, idle 1, travel 62" in out.stdout
    written = json.loads((tmp_path / "o" / "evaluation.json").read_text())["objectives"]
    assert written["idle"] == 1 and written["travel"] == 62
    assert abs(written["failure_probability"] - (1 - 0.9**4 * 0.99**12)) < 1e-9


def test_a_rule_of_the_problem_points_at_the_robot_breaking_it(tmp_path, hospital_file) -> None:
    problem = tmp_path / "limit.mydsl"
    problem.write_text(
        hospital_file.read_text().replace(
            "time available: 100", "time available: 100\nlimit max number of tasks in robot r3 to 5"
        )
    )
    out = run("evaluate", str(problem), str(BEST), "--out", str(tmp_path / "o"))
    assert out.returncode == 2, out.stderr
    assert f"{BEST}:4:1: the allocation breaks the task limit rule: r3 has 6" in out.stderr


def _evaluate(*args: str) -> tuple[int, str]:
    """kanoa evaluate in this process (no start-up cost): exit code and stderr."""
    import contextlib
    import io

    from runner.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["evaluate", *args])
    return code, err.getvalue()


def test_bad_out_is_one_line_before_any_model_is_checked(
    tmp_path, hospital_file, monkeypatch
) -> None:
    import runner.commands.evaluate

    def no_evaluation(*args, **kwargs):
        raise AssertionError("evaluated before --out was checked")

    monkeypatch.setattr(runner.commands.evaluate, "evaluate", no_evaluation)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("mine\n")
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "notes.txt").write_text("mine\n")
    for out, message in (
        ("afile", "is a file, not a folder"),
        ("afile/sub", "is a file, so no folder can be made under it"),
        ("/proc/kanoa-out", "cannot write in /proc"),  # fails for root too
        ("user", "holds files that are not an earlier kanoa evaluate result (notes.txt)"),
        (".", "is the current folder"),
    ):
        code, err = _evaluate(str(hospital_file), str(BEST), "--out", out)
        lines = [x for x in err.splitlines() if x.strip()]
        assert code == 2 and len(lines) == 1, (out, err)
        assert lines[0].startswith(f"error: --out {out}: ") and message in lines[0], lines[0]
    assert (tmp_path / "afile").read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["afile", "notes.txt", "user"]


def test_an_earlier_result_is_replaced_whole(tmp_path, hospital_file) -> None:
    folder = tmp_path / "o"
    assert _evaluate(str(hospital_file), str(BEST), "--out", str(folder))[0] == 0
    assert (folder / "plan.json").exists()
    short = tmp_path / "short.mydsl"
    short.write_text(hospital_file.read_text().replace("time available: 100", "time available: 30"))
    code, err = _evaluate(str(short), str(BEST), "--out", str(folder))
    assert code == 3 and "time available 30 is too short" in err
    # the earlier plan said feasible: it must not survive next to the infeasible verdict
    assert not (folder / "plan.json").exists()
    verdict = json.loads((folder / "evaluation.json").read_text())
    assert verdict["feasible"] is False and "time available 30" in verdict["reason"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "short.mydsl"]  # no temp folder
