"""`make bench` and `make reference` in their quick modes: they run and print their tables.
Their figures are measurements, not tested here (the machine's speed varies); a missed target
is exit 1, a crash anything else."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from conftest import REFERENCE, ROOT, reference


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env={**os.environ, "COLUMNS": "200"},
    )


@pytest.mark.slow
def test_the_quick_bench_prints_its_first_tables() -> None:
    done = _run("runner.bench", "--quick")
    assert done.returncode in (0, 1), done.stderr  # 1: a speed target missed on a busy machine
    assert done.stderr == ""
    out = done.stdout
    assert "kanoa bench" in out and "hospital count_allocations" in out
    [count] = [line for line in out.splitlines() if "hospital count_allocations" in line]
    # the one exact figure of the table, whatever the widths of the columns
    assert re.search(r"531,441\s*│\s*531,441\s*│\s*met", count), count
    assert "Compact cluster models" in out
    assert "Hospital search" not in out  # the long tables are left out
    last = out.rstrip().splitlines()[-1]
    assert last == "every target met" or last.startswith("targets missed: "), last


def test_the_reference_on_two_pairs_matches_the_papers_rows() -> None:
    reference("hospital", "hospital.mydsl")  # skips without ../shared
    pairs = ["Allocation17:9", "Allocation5:5"]
    done = _run("runner.reference", "--reference", str(REFERENCE / "hospital"), "--pairs", *pairs)
    assert done.returncode == 0, done.stdout[-2000:]
    assert "rows matched" in done.stdout and "2 / 2" in done.stdout
    # the two rows of the paper's Table 1 (optimalData.csv) and ours, side by side
    assert "│ 17:9 │ 0.634238109 │ 0.634238109 │    6 │    6 │     80 │   80 │" in done.stdout
    assert "│  5:5 │ 0.519374286 │ 0.519374286 │   39 │   39 │    117 │  117 │" in done.stdout
