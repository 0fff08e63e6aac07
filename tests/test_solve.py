"""kanoa solve end to end: files written, figures, plans valid, no plan, interruption."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time

import matplotlib.image as mpimg
from plan_rules import plan_violations

from kanoa.language import parse_file


def run(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "runner.cli", *args], capture_output=True, text=True, timeout=timeout
    )


def test_solve_hospital_writes_front_plans_and_figures(tmp_path, hospital_file) -> None:
    out = tmp_path / "solve"
    done = run("solve", str(hospital_file), "--out", str(out), "--seed", "2")
    assert done.returncode == 0, done.stderr
    assert "0.418442886" in done.stdout and "hypervolume" in done.stdout
    rows = list(csv.DictReader((out / "pareto.csv").open()))
    assert [(r["idle"], r["travel"]) for r in rows] == [("1", "57"), ("2", "56")]
    assert all(abs(float(r["failure_probability"]) - 0.418442886) < 1e-9 for r in rows)
    problem = parse_file(hospital_file)
    for r in rows:
        plan = json.loads((out / r["plan"]).read_text())
        assert plan_violations(problem, plan) == []
        assert (plan["objectives"]["idle"], plan["objectives"]["travel"]) == (
            int(r["idle"]),
            int(r["travel"]),
        )
    for name, min_w, min_h in (("pareto.png", 1000, 300), ("gantt.png", 800, 250)):
        image = mpimg.imread(out / name)
        h, w = image.shape[:2]
        assert w >= min_w and h >= min_h, (name, w, h)
        assert image[..., :3].std() > 0.05  # not a blank canvas
    summary = json.loads((out / "summary.json").read_text())
    assert summary["hypervolume"] > 0.47 and summary["reference_point"][0] == 1.0
    assert not list(tmp_path.glob(".solve.*"))  # no temporary folder left


def test_no_feasible_plan_exits_3_with_an_empty_valid_csv(tmp_path, hospital_file) -> None:
    problem = tmp_path / "rush.mydsl"
    problem.write_text(
        hospital_file.read_text().replace("time available: 100", "time available: 25")
    )
    out = tmp_path / "solve"
    done = run("solve", str(problem), "--out", str(out), "--population", "8", "--generations", "3")
    assert done.returncode == 3, done.stdout + done.stderr
    assert "no feasible plan: " in done.stderr and "time available 25 is too short" in done.stderr
    rows = list(csv.reader((out / "pareto.csv").open()))
    assert rows == [
        ["point", "failure_probability", "idle", "travel", "allocation", "orders", "plan"]
    ]


def test_bad_arguments_are_one_line(tmp_path, hospital_file) -> None:
    for args in (["--population", "0"], ["--strategy", "random"], ["--generations", "x"]):
        done = run("solve", str(hospital_file), "--out", str(tmp_path / "o"), *args)
        assert done.returncode == 2
        assert len([x for x in done.stderr.splitlines() if x.strip()]) == 1, done.stderr
        assert not (tmp_path / "o").exists()


def test_ctrl_c_still_writes_the_best_front(tmp_path, hospital_file) -> None:
    out = tmp_path / "solve"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "runner.cli",
            "solve",
            str(hospital_file),
            "--out",
            str(out),
            "--generations",
            "100000",
            "--stall",
            "0",
            "--jobs",
            "1",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A shell running the tests in the background ignores SIGINT, and children inherit
        # that (Python then installs no Ctrl-C handler): give the command the default back.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        time.sleep(6)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:  # never leave an endless search behind when the test fails
        proc.kill()
        proc.wait()
    assert proc.returncode == 0, stderr
    assert "interrupted" in stdout
    assert (out / "pareto.csv").exists() and (out / "summary.json").exists()
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
