"""The test suite itself: a clone with nothing beside it (no ../shared) collects every test and
skips those that need the shared reference data, each saying why."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import ROOT


@pytest.mark.slow
def test_a_clone_without_the_shared_data_skips_what_needs_it_with_a_reason(tmp_path) -> None:
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: nothing to clone")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True, timeout=120)
    assert not (tmp_path / "shared").exists()
    collected = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--collect-only"],
        cwd=clone,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert collected.returncode == 0, collected.stdout[-2000:]
    assert "error" not in collected.stdout.lower().split("tests collected")[-1]
    # the tests that read ../shared: they skip, naming what is missing; the rest of those
    # files passes
    files = ["tests/test_reference_2022.py", "tests/test_dialects.py"]
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", *files],
        cwd=clone,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-2000:]
    assert "is absent (it lives in ../shared, next to the clone)" in done.stdout
    assert " passed" in done.stdout and " skipped" in done.stdout
