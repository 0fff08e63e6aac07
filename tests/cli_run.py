"""The kanoa command inside the test's own process: what a user sees of it (exit status,
standard output, standard error), without a new interpreter loading the pipeline again for
every call (1-3 s each, a sixth of the suite's time). Cases about the process itself
(signals, time and memory limits, `python -m runner.cli`) run it as a process."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

from runner.cli import main


def kanoa(
    *args: str, cwd: Path | None = None, columns: int | None = None
) -> subprocess.CompletedProcess[str]:
    """`kanoa ARGS` as subprocess.run(..., capture_output=True, text=True) gives it, run in
    `cwd` with COLUMNS=`columns` if given. An exception the command lets out (a traceback for
    the user) fails the calling test."""
    out, err = io.StringIO(), io.StringIO()
    env = {} if columns is None else {"COLUMNS": str(columns)}
    with (
        contextlib.chdir(cwd or os.getcwd()),
        mock.patch.dict(os.environ, env),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
    ):
        try:
            code = main(list(args))
        except SystemExit as e:  # argparse's errors and --help
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            if isinstance(e.code, str):
                print(e.code, file=sys.stderr)
    return subprocess.CompletedProcess(["kanoa", *args], code, out.getvalue(), err.getvalue())


def kanoa_process(
    *args: str, cwd: Path | None = None, columns: int | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """`kanoa ARGS` run as a user runs it, in a process of its own."""
    env = {**os.environ, **({} if columns is None else {"COLUMNS": str(columns)})}
    return subprocess.run(
        [sys.executable, "-m", "runner.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env,
    )
