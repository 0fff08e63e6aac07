"""What a recording says about where it came from: the code's version (the hash of the sources
that make recordings), the git commit, library versions and the host."""

from __future__ import annotations

import contextlib
import hashlib
import platform
import socket
import subprocess
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from runner.sweep import Variant

ROOT = Path(__file__).resolve().parents[2]  # the project
PACKAGES = ("kanoa", "stormpy", "ompl", "pymoo", "mcap", "joblib", "numpy", "lark")


# What makes a recording: the pipeline, and the runner code that expands, runs and writes it.
# Readers of recordings (report, replay, nightly) and the command line are left out, so that
# changing them does not make a resumed sweep redo every variant.
_RECORDING_SOURCES = (
    "kanoa/**/*.py",  # the pipeline's packages too
    "kanoa/**/*.lark",
    "runner/execute/*.py",
    "runner/record/*.py",
    "runner/sweep/*.py",
)


def code_version() -> str:
    """A hash of the source that makes recordings: a rerun redoes variants once it changed."""
    h = hashlib.sha256()
    for pattern in _RECORDING_SOURCES:
        for path in sorted(ROOT.glob(pattern)):
            h.update(path.relative_to(ROOT).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[name] = metadata.version(name)
    return out


def run_message(sweep: str, variant: Variant, version: str) -> dict[str, Any]:
    return {
        "sweep": sweep,
        "variant": variant.name,
        "params": dict(variant.params),
        "seed": variant.seed,
        "versions": versions(),
        "git_commit": git_commit(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "code_version": version,
    }
