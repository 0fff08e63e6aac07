"""Shared fixtures: the project's example problems and the read-only reference data."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# CI replays the same examples on every run so that a red build is reproducible; a developer's
# `make test` keeps exploring new ones (and saves what it finds in .hypothesis).
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "explore"))

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "sweeps" / "problems"
REFERENCE = ROOT.parent / "shared" / "reference" / "kanoa"


def reference(*parts: str) -> Path:
    """A file of ../shared/reference/kanoa; skips the test when the folder is absent."""
    path = REFERENCE.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"reference data {path} is absent (it lives in ../shared, next to the clone)")
    return path


@pytest.fixture
def hospital_file() -> Path:
    return PROBLEMS / "hospital.mydsl"
