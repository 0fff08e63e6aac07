"""sweeps/paper.yaml through the runner: what recording costs and what a second worker gains."""

from __future__ import annotations

import statistics
from pathlib import Path

from rich.console import Console
from rich.table import Table

from runner.bench.targets import ROOT, Targets


def paper_sweep(targets: Targets) -> Table:
    """The runner's two figures on sweeps/paper.yaml: what recording costs and what the second
    worker gains. The three configurations (2 workers recording or not, 1 worker recording)
    alternate, three runs each, so that drifts in the machine's speed hit all; the wall figures
    compare medians, and the CPU figure (the parent's recording time over the variants' own CPU
    time) is what the wall times would show on a quiet machine."""
    import io
    import tempfile

    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    variants = expand(load_sweep(ROOT / "sweeps" / "paper.yaml"))
    quiet = Console(file=io.StringIO())
    walls: dict[tuple[int, bool], list[float]] = {}
    recording: list[float] = []
    variant_cpu: list[float] = []
    plan = [(2, False), (2, True), (1, True)] * 3
    with tempfile.TemporaryDirectory() as tmp:
        for k, (jobs, record) in enumerate(plan):
            summary = run_sweep(
                variants,
                "paper",
                Path(tmp) / str(k),
                jobs=jobs,
                force=True,
                console=quiet,
                record=record,
            )
            failed = [o.variant for o in summary.outcomes if o.status != "ok"]
            assert not failed, f"paper.yaml variants failed: {failed}"
            walls.setdefault((jobs, record), []).append(summary.seconds)
            if record:
                recording.append(summary.recording_seconds)
                variant_cpu.append(sum(o.cpu_seconds or 0.0 for o in summary.outcomes))
    off, on, one = (statistics.median(walls[key]) for key in ((2, False), (2, True), (1, True)))
    t = Table(
        title=f"sweeps/paper.yaml ({len(variants)} variants): recording and workers",
        title_justify="left",
    )
    t.add_column("measure")
    t.add_column("value", justify="right")
    t.add_column("target", justify="right")
    t.add_column("")

    def runs(key: tuple[int, bool]) -> str:
        return ", ".join(f"{x:.1f}" for x in walls[key]) + " s"

    t.add_row("2 workers, recording off: wall of each run", runs((2, False)), "", "")
    t.add_row("2 workers, recording on: wall of each run", runs((2, True)), "", "")
    t.add_row("1 worker, recording on: wall of each run", runs((1, True)), "", "")
    wall_overhead = on / off - 1
    t.add_row(
        "recording overhead, wall (median on / median off - 1)",
        f"{wall_overhead:+.1%}",
        "<= 10%",
        targets.mark("recording overhead, wall", wall_overhead <= 0.10),
    )
    cpu_overhead = statistics.mean(recording) / statistics.mean(variant_cpu)
    t.add_row(
        "recording overhead, CPU (parent's recording / variants' CPU)",
        f"{statistics.mean(recording):.1f} s / {statistics.mean(variant_cpu):.0f} s = "
        f"{cpu_overhead:.1%}",
        "<= 10%",
        targets.mark("recording overhead, CPU", cpu_overhead <= 0.10),
    )
    t.add_row(
        "2 workers / 1 worker, wall (medians)",
        f"{on / one:.2f}",
        "<= 0.65",
        targets.mark("2 workers / 1 worker", on / one <= 0.65),
    )
    return t
