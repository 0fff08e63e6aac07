"""The `kanoa` command end to end, as a user runs it."""

from __future__ import annotations

import subprocess
import sys
import time

from conftest import PROBLEMS


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "runner.cli", *args], capture_output=True, text=True, timeout=60
    )


def test_check_hospital_summary_under_two_seconds() -> None:
    start = time.perf_counter()
    out = run("check", str(PROBLEMS / "hospital.mydsl"))
    elapsed = time.perf_counter() - start
    assert out.returncode == 0, out.stderr
    assert elapsed < 2.0, f"kanoa check took {elapsed:.2f} s"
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


def test_check_warehouse_marks_roadmap_distances() -> None:
    out = run("check", str(PROBLEMS / "warehouse.mydsl"))
    assert out.returncode == 0, out.stderr
    assert "28*" in out.stdout  # dock -> packing, around both racks
