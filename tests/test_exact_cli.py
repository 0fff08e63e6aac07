"""`kanoa solve --strategy exact` and `kanoa bound` through the command's entry point
(runner.cli.main, in this process): the hospital's front proven point by point and complete, what
a time limit leaves unproven, what the constraint model refuses (recovery after failure, the
kanoa-2022 semantics) in one line with nothing written, and the proven gaps of the exact front."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import PROBLEMS

from runner.cli import main

HOSPITAL = PROBLEMS / "hospital.mydsl"
RETRY = PROBLEMS / "hospital-retry.mydsl"
HOSPITAL_FAILURE = 0.4184428856670477
EXIT_BAD_INPUT = 2


def kanoa(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    """`kanoa ARGS` in this process: exit code, stdout, stderr."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@dataclass(frozen=True)
class Run:
    code: int
    out: str
    err: str
    folder: Path


@pytest.fixture(scope="module")
def exact_run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The hospital solved by `--strategy exact`, once for the module (about 5 s): capsys is
    per test, so the output is caught here as tests/test_solve.py's `solve` does."""
    folder = tmp_path_factory.mktemp("exact") / "hospital"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["solve", str(HOSPITAL), "--strategy", "exact", "--out", str(folder)])
    return Run(code, out.getvalue(), err.getvalue(), folder)


def _rows(folder: Path) -> list[dict[str, str]]:
    return list(csv.DictReader((folder / "pareto.csv").open()))


def test_the_hospitals_front_is_proven_point_by_point(exact_run: Run) -> None:
    assert exact_run.code == 0, exact_run.err
    assert exact_run.err == ""
    lines = exact_run.out.splitlines()
    points = [x for x in lines if x.startswith("point ")]
    assert len(points) == 2, exact_run.out
    assert all("proven Pareto-optimal" in x for x in points), points
    assert points[0].startswith("point 0.418442886 idle 1 travel 57: proven Pareto-optimal (")
    assert points[1].startswith("point 0.418442886 idle 2 travel 56: proven Pareto-optimal (")
    assert "the front is proven complete: 2 points" in exact_run.out
    assert "not proven" not in exact_run.out
    summary = json.loads((exact_run.folder / "summary.json").read_text())
    cert = summary["certificate"]
    assert cert["complete"] is True and cert["proven"] == 2 and cert["points"] == 2, cert
    assert cert["stopped"] is None and cert["solves"] >= 3, cert
    assert [v[1:] for v in summary["front"]] == [[1, 57], [2, 56]]
    assert all(abs(v[0] - HOSPITAL_FAILURE) <= 1e-9 for v in summary["front"])
    rows = _rows(exact_run.folder)
    assert [(r["idle"], r["travel"]) for r in rows] == [("1", "57"), ("2", "56")]
    for r in rows:
        assert abs(float(r["failure_probability"]) - HOSPITAL_FAILURE) <= 1e-9
        assert r["allocation"] and r["orders"]
        assert (exact_run.folder / r["plan"]).is_file()


def test_a_tiny_time_limit_proves_nothing(tmp_path: Path, capsys) -> None:
    """Out of time before the first plan: the front is said not to be proven complete, in the
    output and in summary.json, and the run fails (no plan to write)."""
    folder = tmp_path / "out"
    code, out, err = kanoa(
        capsys, "solve", HOSPITAL, "--strategy", "exact", "--time-limit", "0.01", "--out", folder
    )
    assert code != 0, out + err
    assert "Traceback" not in out + err
    assert "the front is not proven complete (time limit): 0 of 0 points proven" in out
    assert "proven complete:" not in out
    assert not [x for x in out.splitlines() if x.startswith("point ")], out
    cert = json.loads((folder / "summary.json").read_text())["certificate"]
    assert cert["complete"] is False and cert["stopped"] == "time limit", cert
    assert cert["proven"] == 0 and cert["points"] == 0, cert
    assert _rows(folder) == []
    _one_line(err)


# an exact run stopped by --time-limit before its first plan said "no feasible plan: no
# candidate could be evaluated", although the hospital has plans
def test_a_tiny_time_limit_does_not_say_there_is_no_plan(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "out"
    args = ("solve", HOSPITAL, "--strategy", "exact", "--time-limit", "0.01", "--out", folder)
    code, _, err = kanoa(capsys, *args)
    assert "no feasible plan:" not in err, err
    assert code == 3 and "may still have one" in err, err


@pytest.mark.parametrize(
    ("problem", "args", "message"),
    [
        (RETRY, [], "recovery after failure"),
        (HOSPITAL, ["--semantics", "kanoa-2022"], "the kanoa semantics only, not kanoa-2022"),
    ],
    ids=["recovery", "kanoa-2022"],
)
def test_what_the_model_cannot_express_is_refused_in_one_line(
    tmp_path: Path, capsys, problem: Path, args: list[str], message: str
) -> None:
    folder = tmp_path / "out"
    code, out, err = kanoa(capsys, "solve", problem, "--strategy", "exact", *args, "--out", folder)
    assert code == EXIT_BAD_INPUT, out + err
    line = _one_line(err)
    assert line.startswith("error: --strategy exact: "), line
    assert message in line, line
    assert out == ""
    assert not folder.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary folder left either


def test_bound_proves_the_exact_front_optimal_in_failure_and_travel(
    exact_run: Run, tmp_path: Path, capsys
) -> None:
    """The exact front's pareto.csv (its plans are the solver's first guesses): its best
    failure is the proven optimum (most reliable robots: no solve needed); its travel is
    proven optimal where CP-SAT finishes within its time, which a busy machine may not give
    it, and never below the bound."""
    assert exact_run.code == 0, exact_run.err
    front = exact_run.folder / "pareto.csv"
    target = tmp_path / "F.json"
    code, out, err = kanoa(
        capsys, "bound", HOSPITAL, "--front", front, "--time-limit", "10", "--out", target
    )
    assert code == 0, err
    assert err == ""
    content = json.loads(target.read_text())
    assert content["problem"] == "hospital" and content["semantics"] == "kanoa"
    assert content["front"] == str(front)
    failure = content["ideal"]["failure"]
    assert abs(failure["lower_bound"] - HOSPITAL_FAILURE) <= 1e-9, failure
    assert content["ideal"]["travel"]["lower_bound"] <= 56 + 1e-9
    gaps = content["gaps"]
    assert gaps["failure"]["relative"] == 0, gaps
    assert gaps["travel"]["relative"] >= 0 and not gaps["travel"]["below_bound"], gaps
    travel = content["ideal"]["travel"]
    assert (gaps["travel"]["relative"] == 0) == travel["optimal"], (gaps, travel)
    assert abs(gaps["failure"]["best"] - HOSPITAL_FAILURE) <= 1e-9 and gaps["travel"]["best"] == 56
    assert "failure probability: optimal (proven)" in out
    assert ("travel: optimal (proven)" in out) == travel["optimal"], out
    assert f"written to {target}" in out


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "cannot read the reference front"),
        ("failure_probability,idle\n0.5,1\n", "missing column travel"),
    ],
    ids=["missing file", "missing column"],
)
def test_bound_refuses_a_bad_front_in_one_line(
    tmp_path: Path, capsys, content: str | None, message: str
) -> None:
    front = tmp_path / "front.csv"
    if content is not None:
        front.write_text(content)
    target = tmp_path / "F.json"
    code, out, err = kanoa(capsys, "bound", HOSPITAL, "--front", front, "--out", target)
    assert code == EXIT_BAD_INPUT, out + err
    line = _one_line(err)
    assert line.startswith(f"error: {front}"), line
    assert message in line, line
    assert out == ""
    assert not target.exists()


@pytest.mark.parametrize(
    ("problem", "args", "message"),
    [
        (RETRY, [], "recovery after failure"),
        (HOSPITAL, ["--semantics", "kanoa-2022"], "the kanoa semantics only, not kanoa-2022"),
    ],
    ids=["recovery", "kanoa-2022"],
)
def test_bound_refuses_what_the_model_cannot_express(
    tmp_path: Path, capsys, problem: Path, args: list[str], message: str
) -> None:
    target = tmp_path / "F.json"
    code, out, err = kanoa(capsys, "bound", problem, *args, "--out", target)
    assert code == EXIT_BAD_INPUT, out + err
    line = _one_line(err)
    assert line.startswith(f"error: {problem}: "), line
    assert message in line, line
    assert out == ""
    assert not target.exists()


def test_a_front_better_than_the_proven_bounds_is_refused(tmp_path: Path, capsys) -> None:
    """A front below a proven bound is not a front of the problem: one line, exit 2."""
    front = tmp_path / "impossible.csv"
    front.write_text("failure_probability,idle,travel\n0.1,0,10\n")
    out_file = tmp_path / "bound.json"
    code, out, err = kanoa(
        capsys, "bound", HOSPITAL, "--front", front, "--time-limit", "3", "--out", out_file
    )
    assert code == EXIT_BAD_INPUT, out + err
    line = _one_line(err)
    assert str(front) in line and "below the proven bound" in line, line
    assert not out_file.exists()
