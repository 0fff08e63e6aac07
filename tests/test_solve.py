"""kanoa solve end to end: files written, figures, plans valid, no plan, interruption."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time

import matplotlib.image as mpimg
import pytest
from cli_run import kanoa as run
from cli_run import kanoa_process
from conftest import ROOT
from plan_rules import plan_violations

from kanoa.language import parse_file
from kanoa.pareto import Candidate, quality
from kanoa.schedule import Allocation, Orders
from kanoa.search import SearchResult
from runner.commands.solve import tightest
from runner.files.fronts import read_front


def test_solve_hospital_writes_front_plans_and_figures(tmp_path, hospital_file) -> None:
    out = tmp_path / "solve"
    done = kanoa_process("solve", str(hospital_file), "--out", str(out), "--seed", "2")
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
    # the reference point: the nadir of the feasible points evaluated plus a margin, beyond
    # the front and far inside what the world's longest distance gave (16 hops x 19)
    ref = summary["reference_point"]
    assert 0.9 < summary["hypervolume"] <= 1.0
    assert ref[0] > 0.418442886 and ref[1] > 2 and 57 < ref[2] < 16 * 19
    assert not list(tmp_path.glob(".solve.*"))  # no temporary folder left


def test_no_feasible_plan_exits_3_with_an_empty_valid_csv(tmp_path, hospital_file) -> None:
    problem = tmp_path / "rush.mydsl"
    problem.write_text(
        hospital_file.read_text().replace("time available: 100", "time available: 25")
    )
    out = tmp_path / "solve"
    done = run("solve", str(problem), "--out", str(out), "--population", "8", "--generations", "3")
    assert done.returncode == 3, done.stdout + done.stderr
    assert done.stderr.startswith(
        "no feasible plan: cluster r1, r2: time available 25 is too short "
        "(the earliest schedule ends at 37) (the closest of "
    ), done.stderr
    rows = list(csv.reader((out / "pareto.csv").open()))
    assert rows == [
        ["point", "failure_probability", "idle", "travel", "allocation", "orders", "plan"]
    ]


def test_bad_arguments_are_one_line(tmp_path, hospital_file) -> None:
    for args in (
        ["--population", "0"],
        ["--strategy", "random"],
        ["--generations", "x"],
        ["--seed", "-5"],
        ["--seed", "4294967296"],
        ["--time-limit", "-1"],
        ["--time-limit", "0"],
        ["--time-limit", "nan"],
        ["--time-limit", "inf"],
        ["--orders", "3"],
        ["--allocations", "3", "--strategy", "direct"],
    ):
        done = run("solve", str(hospital_file), "--out", str(tmp_path / "o"), *args)
        assert done.returncode == 2, (args, done.stderr)
        assert len([x for x in done.stderr.splitlines() if x.strip()]) == 1, done.stderr
        assert "Traceback" not in done.stderr
        assert not (tmp_path / "o").exists()
    done = run("solve", str(hospital_file), "--orders", "3")
    assert "--orders applies to --strategy pool" in done.stderr


def _read_until(fd: int, pattern: re.Pattern[bytes], seconds: float) -> bytes:
    """What the terminal at `fd` shows until `pattern` appears (or the process ends, or
    `seconds` pass: that bounds a hang, the test then fails on what it read)."""
    seen = b""
    deadline = time.monotonic() + seconds
    while not pattern.search(seen) and time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(fd, 65536)
            except OSError:  # the other end closed: the process ended
                break
            if not chunk:
                break
            seen += chunk
    return seen


def test_ctrl_c_still_writes_the_best_front(tmp_path, hospital_file) -> None:
    """Ctrl-C once the search shows a front (its progress line, on a terminal: the command
    runs in a pseudo-terminal, so the test waits for that event instead of a fixed sleep that
    a busy machine outlasts): the best front is written, exit 0."""
    out = tmp_path / "solve"
    terminal, child = pty.openpty()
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
        stdin=subprocess.DEVNULL,
        stdout=child,
        stderr=child,
        env={**os.environ, "TERM": "xterm", "COLUMNS": "200"},
        # A shell running the tests in the background ignores SIGINT, and children inherit
        # that (Python then installs no Ctrl-C handler): give the command the default back.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    os.close(child)
    try:
        shown = _read_until(terminal, re.compile(rb"front [1-9]"), 300)
        assert re.search(rb"front [1-9]", shown), shown[-2000:]
        proc.send_signal(signal.SIGINT)
        shown += _read_until(terminal, re.compile(rb"written to"), 120)
        proc.wait(timeout=120)
    finally:  # never leave an endless search behind when the test fails
        proc.kill()
        proc.wait()
        os.close(terminal)
    text = shown.decode(errors="replace")
    assert proc.returncode == 0, text[-2000:]
    assert "interrupted" in text
    assert (out / "pareto.csv").exists() and (out / "summary.json").exists()
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True


def solve(*args: str) -> tuple[int, str]:
    """kanoa solve in this process (no start-up cost): exit code and stderr."""
    from runner.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["solve", *args])
    return code, err.getvalue()


def test_bad_out_is_one_line_before_the_search(tmp_path, hospital_file, monkeypatch) -> None:
    import runner.commands.solve

    def no_search(*args, **kwargs):
        raise AssertionError("searched before --out was checked")

    monkeypatch.setattr(runner.commands.solve, "solve", no_search)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("mine\n")
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "notes.txt").write_text("mine\n")
    (tmp_path / "mixed").mkdir()  # an earlier result the user added a file to
    (tmp_path / "mixed" / "summary.json").write_text("{}\n")
    (tmp_path / "mixed" / "notes.txt").write_text("mine\n")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    for out, message in (
        ("user", "holds files that are not an earlier kanoa solve result (notes.txt)"),
        ("mixed", "holds files that are not an earlier kanoa solve result (notes.txt)"),
        ("afile", "is a file, not a folder"),
        ("afile/sub", "is a file, so no folder can be made under it"),
        ("/proc/kanoa-out", "cannot write in /proc"),  # fails for root too
        (".", "is the current folder"),
        (str(tmp_path), "is the current folder"),
    ):
        code, err = solve(str(hospital_file), "--out", out)
        lines = [x for x in err.splitlines() if x.strip()]
        assert code == 2 and len(lines) == 1, (out, err)
        assert lines[0].startswith(f"error: --out {out}: ") and message in lines[0], lines[0]
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    assert (tmp_path / "afile").read_text() == "mine\n"


def test_an_earlier_result_is_replaced_whole_with_normal_permissions(
    tmp_path, hospital_file
) -> None:
    out = tmp_path / "solve"
    small = ("--population", "4", "--generations", "1", "--out", str(out))
    old_mask = os.umask(0o027)
    try:
        assert solve(str(hospital_file), *small)[0] == 0
        (out / "plans" / "plan-9.json").write_text("{}\n")  # as if from a larger earlier front
        assert solve(str(hospital_file), *small, "--seed", "5")[0] == 0
    finally:
        os.umask(old_mask)
    assert not (out / "plans" / "plan-9.json").exists()
    assert (out / "plans" / "plan-1.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["solve"]  # no temporary folder left
    for folder in (out, out / "plans"):
        assert folder.stat().st_mode & 0o777 == 0o750, folder
    for name in ("pareto.csv", "summary.json", "plans/plan-1.json"):
        assert (out / name).stat().st_mode & 0o777 == 0o640, name


def test_ctrl_c_before_anything_feasible_says_interrupted(tmp_path, hospital_file) -> None:
    problem = tmp_path / "rush.mydsl"
    problem.write_text(
        hospital_file.read_text().replace("time available: 100", "time available: 25")
    )
    out = tmp_path / "solve"
    # Nothing is feasible, and a large population makes the first generation last.
    command = ["solve", str(problem), "--out", str(out), "--population", "5000"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "runner.cli", *command, "--generations", "5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 60
        while not list(tmp_path.glob(".solve.*")):  # made just before the search starts
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, stdout + stderr
    assert "interrupted" in stderr and "no feasible plan:" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["generations"] == 0
    rows = list(csv.reader((out / "pareto.csv").open()))
    assert rows == [
        ["point", "failure_probability", "idle", "travel", "allocation", "orders", "plan"]
    ]


def test_no_allocation_exits_3_naming_the_rule_with_an_empty_csv(tmp_path, hospital_file) -> None:
    limit = "limit max number of tasks per robot to 2"
    problem = tmp_path / "limit.mydsl"
    problem.write_text(
        hospital_file.read_text().replace("time available: 100", f"time available: 100\n{limit}")
    )
    line = problem.read_text().splitlines().index(limit) + 1
    out = tmp_path / "solve"
    code, err = solve(str(problem), "--out", str(out))
    assert code == 3, err
    assert f"no feasible plan: {problem}:{line}:" in err
    assert "no allocation satisfies the task limits (at most 2 per robot)" in err
    rows = list(csv.reader((out / "pareto.csv").open()))
    assert rows == [
        ["point", "failure_probability", "idle", "travel", "allocation", "orders", "plan"]
    ]
    assert json.loads((out / "summary.json").read_text())["candidates"] == 0


def _result(*reasons: str) -> SearchResult:
    archive = tuple(
        Candidate(k, 0, (), Allocation(()), Orders(()), False, None, r, 0, 0, 0.0)
        for k, r in enumerate(reasons)
    )
    return SearchResult((), archive, (), 0.0, (1.0, 1.0, 1.0), 0, 0, 0.0, False)


def test_tightest_scores_the_minimum_success_by_its_shortfall() -> None:
    late = "cluster r3: time available 100 is too short (the earliest schedule ends at {})"
    unsafe = "success probability below the minimum 0.9 (found {})"
    # 0.9 missed by 35% beats 100 missed by 80%, and loses to 100 missed by 10%
    found = tightest(_result(late.format(180), unsafe.format(0.581557114), unsafe.format(0.42)))
    assert found.startswith(unsafe.format(0.581557114)), found
    found = tightest(_result(late.format(180), unsafe.format(0.581557114), late.format(110)))
    assert found.startswith(late.format(110)), found


def test_a_minimum_success_no_plan_meets_is_named(tmp_path, hospital_file) -> None:
    problem = tmp_path / "reliable.mydsl"
    problem.write_text(
        hospital_file.read_text().replace(
            "time available: 100", "time available: 100\nminimum success probability: 0.9"
        )
    )
    code, err = solve(
        str(problem), "--out", str(tmp_path / "o"), "--population", "8", "--generations", "2"
    )
    assert code == 3, err
    assert "no feasible plan: success probability below the minimum 0.9" in err


@pytest.mark.slow
def test_solve_reports_its_quality_against_a_reference_front(tmp_path, hospital_file) -> None:
    """The hospital's exact front written out: ratio 1, IGD+ 0 and 2/2 points; with a planted
    better point the same front scores below 1 and holds 2 of 3."""
    exact = tmp_path / "exact.csv"
    exact.write_text("failure_probability,idle,travel\n0.418442886,1,57\n0.418442886,2,56\n")
    planted = tmp_path / "planted.csv"
    planted.write_text(exact.read_text() + "0.3,5,60\n")  # less failure, more idle
    for reference, ratio, points in ((exact, 1.0, (2, 2)), (planted, None, (2, 3))):
        out = tmp_path / reference.stem
        done = run("solve", str(hospital_file), "--out", str(out), "--reference", str(reference))
        assert done.returncode == 0, done.stderr
        q = json.loads((out / "summary.json").read_text())["quality"]
        assert (q["exact_points"], q["reference_points"]) == points
        assert q["reference"] == str(reference)
        line = next(x for x in done.stdout.splitlines() if x.startswith("quality against"))
        assert f"exact points {points[0]}/{points[1]}" in line
        if ratio is not None:
            assert abs(q["hypervolume_ratio"] - 1.0) < 1e-9 and abs(q["igd_plus"]) < 1e-12
        else:
            assert q["hypervolume_ratio"] < 0.95 and q["igd_plus"] > 0.3
            assert abs(q["epsilon"] - 1.0) < 1e-6


def test_a_bad_reference_front_fails_before_the_search(tmp_path, hospital_file) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("failure_probability,idle,travel\n1.5,1,57\n")
    out = tmp_path / "out"
    done = run("solve", str(hospital_file), "--out", str(out), "--reference", str(bad))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.splitlines() == [
        f"error: {bad}:2:1: failure_probability '1.5' is not in [0, 1]"
    ]
    assert not out.exists()


@pytest.mark.slow
def test_solve_exhaustive_writes_the_exact_front_or_refuses(tmp_path, hospital_file) -> None:
    """The hospital's exact front, enumerated (two parts; the bound leaves almost nothing of
    the cleaners' 531,441 allocations), is what the search finds: as its reference, ratio 1,
    IGD+ 0 and 2/2 for each seed. Over the limit, one line with the count."""
    out = tmp_path / "exact"
    done = run("solve", str(hospital_file), "--strategy", "exhaustive", "--out", str(out))
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / "pareto.csv").open()))
    assert [(r["idle"], r["travel"]) for r in rows] == [("1", "57"), ("2", "56")]
    assert all(r["plan"] for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["candidates"] == len(rows) and summary["feasible"] == len(rows)
    for seed in ("1", "2", "3"):
        found = tmp_path / f"seed{seed}"
        reference = str(out / "pareto.csv")
        done = run(
            "solve",
            str(hospital_file),
            "--seed",
            seed,
            "--out",
            str(found),
            "--reference",
            reference,
        )
        assert done.returncode == 0, done.stderr
        q = json.loads((found / "summary.json").read_text())["quality"]
        assert (q["exact_points"], q["reference_points"]) == (2, 2), seed
        assert abs(q["hypervolume_ratio"] - 1.0) < 1e-9 and abs(q["igd_plus"]) < 1e-12
    refused = tmp_path / "refused"
    done = run(
        "solve",
        str(hospital_file),
        "--strategy",
        "exhaustive",
        "--max-candidates",
        "1000",
        "--out",
        str(refused),
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.splitlines() == [
        "error: --strategy exhaustive: 531,442 valid allocations over 2 independent parts, more "
        "than the limit of 1,000 candidates; raise --max-candidates or use another strategy"
    ]
    assert not refused.exists()


def test_solve_copies_against_their_exact_front(tmp_path, hospital_file) -> None:
    """`--copies 2`: two hospitals 300 apart, whose exact front follows from one hospital's
    (failure 1 - 0.581557114^2, idle + travel = 116), written out as the reference; a wrong
    front, one of its points, scores visibly worse."""
    success = 0.581557114**2
    exact = tmp_path / "x2.csv"
    exact.write_text(
        "failure_probability,idle,travel\n"
        + "".join(f"{1 - success:.9f},{2 + j},{114 - j}\n" for j in range(3))
    )
    out = tmp_path / "x2"
    done = run(
        "solve", str(hospital_file), "--copies", "2", "--out", str(out), "--reference", str(exact)
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["problem"] == "hospital-x2"
    assert summary["parts"] == [{"robots": 2, "instances": 2}, {"robots": 3, "instances": 12}] * 2
    assert "4 independent parts (robots/instances: 2/2, 3/12, 2/2, 3/12)" in done.stdout
    q = summary["quality"]
    assert (q["exact_points"], q["reference_points"]) == (3, 3)
    assert abs(q["hypervolume_ratio"] - 1.0) < 1e-9
    one = quality([(1 - success, 2.0, 114.0)], read_front(exact))
    assert one.exact_points == 1 and one.hypervolume_ratio < 0.7


@pytest.mark.slow
def test_jobs_2_checks_in_two_processes_and_finds_the_same_front(tmp_path, hospital_file) -> None:
    """`--jobs 2`: the cluster models are checked by two processes; the search and its
    candidates are the same as with one."""
    fronts = {}
    for jobs in ("1", "2"):
        out = tmp_path / f"jobs{jobs}"
        done = run("solve", str(hospital_file), "--jobs", jobs, "--seed", "3", "--out", str(out))
        assert done.returncode == 0, done.stderr
        summary = json.loads((out / "summary.json").read_text())
        rows = list(csv.DictReader((out / "pareto.csv").open()))
        fronts[jobs] = (summary["candidates"], [(r["idle"], r["travel"]) for r in rows])
    assert fronts["1"] == fronts["2"]
    assert fronts["1"][1] == [("1", "57"), ("2", "56")]


def test_a_time_limit_stops_the_search_with_the_front_it_has(tmp_path) -> None:
    """`--time-limit 2` on floor6 (connected, 16 instances) with generations enough for hours:
    the limit, checked after each generation, stops it with the front it has, whose plans
    keep every rule. Its first generation holds feasible plans (the greedy seeds), so a busy
    machine only gets fewer generations; no assertion on the clock."""
    problem = ROOT / "sweeps" / "large" / "floor6.mydsl"
    out = tmp_path / "limited"
    done = run(
        "solve",
        str(problem),
        *("--time-limit", "2", "--generations", "100000", "--stall", "0"),
        *("--out", str(out)),
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert 1 <= summary["generations"] < 100000 and summary["interrupted"] is False
    rows = list(csv.DictReader((out / "pareto.csv").open()))
    assert rows and len(rows) == len(summary["front"])
    parsed = parse_file(problem)
    for r in rows:
        assert plan_violations(parsed, json.loads((out / r["plan"]).read_text())) == []
