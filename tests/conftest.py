"""Shared fixtures: the project's example problems and the read-only reference data."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import branches
import pytest
from hypothesis import settings

# CI replays the same examples on every run so that a red build is reproducible; a developer's
# `make test` keeps exploring new ones (and saves what it finds in .hypothesis).
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)  # whatever loaded before
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "explore"))

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def branch_share(request: pytest.FixtureRequest):
    """A property that says which branch makes it discriminate (tests/branches.py) fails
    when too few of its examples reached it."""
    yield
    if os.environ.get("BRANCH_SHARES"):
        branches.record(request.node.nodeid, Path(os.environ["BRANCH_SHARES"]))
    why = branches.shortfall(request.node.nodeid)
    if why is not None:
        pytest.fail(why, pytrace=False)


PROBLEMS = ROOT / "sweeps" / "problems"
# mutmut tests its copy of the project in mutants/: ../shared is next to the project itself
CLONE = ROOT.parent if ROOT.name == "mutants" else ROOT
REFERENCE = CLONE.parent / "shared" / "reference" / "kanoa"


def reference(*parts: str) -> Path:
    """A file of ../shared/reference/kanoa; skips the test when the folder is absent."""
    path = REFERENCE.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"reference data {path} is absent (it lives in ../shared, next to the clone)")
    return path


@pytest.fixture
def hospital_file() -> Path:
    return PROBLEMS / "hospital.mydsl"


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the four MCAP files of a real run of sweeps/smoke.yaml (shared, read-only:
    copy a file before changing it)."""
    import io

    from rich.console import Console

    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    folder = tmp_path_factory.mktemp("smoke") / "run"
    variants = expand(load_sweep(ROOT / "sweeps" / "smoke.yaml"))
    summary = run_sweep(variants, "smoke", folder, console=Console(file=io.StringIO()))
    assert all(o.status == "ok" for o in summary.outcomes), summary.outcomes
    return folder


def sweep(
    *args: str, timeout: float = 300, under_make: bool = False
) -> subprocess.CompletedProcess[str]:
    """`kanoa sweep` as a user runs it: from a shell, or (`under_make`) from make, which the
    command tells by MAKELEVEL (the test suite itself may run under `make test`)."""
    env = {k: v for k, v in os.environ.items() if k != "MAKELEVEL"}
    if under_make:
        env["MAKELEVEL"] = "1"
    return subprocess.run(
        [sys.executable, "-m", "runner.cli", "sweep", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env=env,
    )


# a message's change: (topic, its index in the topic, the message to change in place)
Change = Callable[[str, int, dict[str, Any]], None]


def rewrite(
    src: Path,
    dst: Path,
    change: Change | None = None,
    *,
    until: int | None = None,
    abort: str | None = None,
) -> Path:
    """Record the messages of `src` again into `dst` (in their order, with their log times),
    each passed through `change(topic, k, message)`; with `until`, only those logged up to
    that time; with `abort`, finished as the sweep finishes a failed variant."""
    from runner.record import Recorder, read_run

    run = read_run(src)
    stream = sorted(
        (t, topic, k) for topic, times in run.log_times.items() for k, t in enumerate(times)
    )
    rec = Recorder.create(dst)
    for t, topic, k in stream:
        if until is not None and t > until:
            break
        message = copy.deepcopy(run.messages[topic][k])
        if change is not None:
            change(topic, k, message)
        rec.write(topic, message, log_time_ns=t)
    for name, a in run.attachments.items():
        rec.attach(name, a.data, a.media_type)
    if abort is not None:
        return rec.abort(abort, stage="run", kind="variant failed")
    return rec.finish()


def replay(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    """`kanoa replay ARGS` in this process: exit code, stdout, stderr."""
    from runner.cli import main

    code = main(["replay", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err
