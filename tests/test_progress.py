"""The sweep's progress: live bars on a terminal, a plain log otherwise
(runner/execute/progress.py)."""

from __future__ import annotations

import io
import re
from pathlib import Path
from types import SimpleNamespace

from rich.console import Console

from runner.execute import Outcome
from runner.execute.progress import SweepProgress

ROOT = Path(__file__).resolve().parent.parent
LOG_LINE = re.compile(r"\[ *\d+\.\d s\] (.*)")
TERMINAL_CONTROL = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\r")  # the live display's redrawing


def log_lines(text: str) -> list[str]:
    """The log's messages without their elapsed-time stamps (and, on a terminal, without the
    codes that redraw the bars around them)."""
    lines = TERMINAL_CONTROL.sub("\n", text).splitlines()
    return [m.group(1).rstrip() for m in map(LOG_LINE.fullmatch, lines) if m]


def test_a_terminal_shows_the_sweep_bar_and_one_bar_per_running_variant() -> None:
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=200, color_system=None)
    progress = SweepProgress(console, total=3)
    assert progress.live
    progress.skipped(("a-s1",))
    progress.variant_started("b-s1")
    progress.variant_update("b-s1", SimpleNamespace(evaluations=12, feasible=5, best=None))
    assert progress.progress is not None
    progress.progress.refresh()
    frame = out.getvalue()
    assert "sweep" in frame and "1/3" in frame
    assert "b-s1" in frame and "12 evaluated, 5 feasible" in frame and "best" not in frame
    best = SimpleNamespace(evaluations=40, feasible=9, best=(0.3439, 1.0, 33.0))
    progress.variant_update("b-s1", best)
    progress.variant_update("gone-s1", best)  # a variant without a bar is ignored
    progress.progress.refresh()
    assert "40 evaluated, 9 feasible best 0.3439/1/33" in out.getvalue()
    progress.variant_done(Outcome("b-s1", "ok", seconds=1.25))
    progress.variant_started("c-s1")
    progress.variant_done(Outcome("c-s1", "failed", "time limit of 5 s reached", seconds=5.0))
    assert progress.bars == {} and progress.done == 3
    progress.progress.refresh()
    assert "3/3" in out.getvalue()
    progress.close()
    assert log_lines(out.getvalue()) == [
        "a-s1: skipped (recorded before with the same parameters and code)",
        "b-s1: ok in 1.2 s",
        "c-s1: failed (time limit of 5 s reached) in 5.0 s",
    ]


def test_a_sweep_without_a_terminal_logs_each_variant_and_skips_on_resume(
    tmp_path: Path,
) -> None:
    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    variants = expand(load_sweep(ROOT / "sweeps" / "smoke.yaml"))
    names = [v.name for v in variants]
    logs = []
    for _ in range(2):
        out = io.StringIO()
        run_sweep(variants, "smoke", tmp_path / "run", jobs=2, console=Console(file=out, width=200))
        logs.append(log_lines(out.getvalue()))
    first, second = logs
    assert sorted(line for line in first if line.endswith(": started")) == sorted(
        f"{n}: started" for n in names
    )
    done = [line for line in first if not line.endswith(": started")]
    assert sorted(line.split(":")[0] for line in done) == sorted(names)
    assert all(re.fullmatch(r"[\w-]+: ok in \d+\.\d s", line) for line in done), done
    for name in names:  # each variant starts before it ends
        assert first.index(f"{name}: started") < first.index(
            next(x for x in done if x.startswith(name + ":"))
        )
    assert second == [
        f"{n}: skipped (recorded before with the same parameters and code)" for n in names
    ]
