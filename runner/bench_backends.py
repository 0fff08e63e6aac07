"""`make bench`: the same variants through joblib's local backend (loky) and through dask, per
variant. Runs alternate between the two so that drifts in the machine's speed hit both; each
variant's figure is the median of its seeds' and runs' times (the variant's own process, from
its start to its last message), so cluster start-up is not counted."""

from __future__ import annotations

import io
import statistics
import tempfile
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from runner.compare import variant_family

ROOT = Path(__file__).resolve().parent.parent
TARGET = 1.10  # dask / local, per variant


def backends(mark: Any, runs: int = 2) -> Table:
    """Per variant family of sweeps/paper.yaml: median seconds under loky and under a local
    dask cluster (2 workers, 1 thread each), and their ratio; `mark(name, met)` records the
    target."""
    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    variants = expand(load_sweep(ROOT / "sweeps" / "paper.yaml"))
    quiet = Console(file=io.StringIO())
    seconds: dict[tuple[str, str], list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs):
            for backend in ("loky", "dask"):
                summary = run_sweep(
                    variants,
                    "paper",
                    Path(tmp) / f"{backend}-{k}",
                    jobs=2,
                    force=True,
                    backend=backend,
                    console=quiet,
                )
                failed = [o.variant for o in summary.outcomes if o.status != "ok"]
                assert not failed, f"paper.yaml variants failed under {backend}: {failed}"
                for o in summary.outcomes:
                    seconds.setdefault((variant_family(o.variant), backend), []).append(o.seconds)
    t = Table(
        title=f"sweeps/paper.yaml under loky and dask (2 workers, recording on, {runs} runs "
        f"each, alternating); target: dask <= {TARGET:.2f}x loky per variant",
        title_justify="left",
    )
    for col in ("variant", "loky", "dask", "dask / loky", ""):
        t.add_column(col, justify="left" if col == "variant" else "right")
    for family in dict.fromkeys(f for f, _ in seconds):
        local = statistics.median(seconds[family, "loky"])
        dask = statistics.median(seconds[family, "dask"])
        ratio = dask / local
        t.add_row(
            family,
            f"{local:.2f} s",
            f"{dask:.2f} s",
            f"{ratio:.2f}x",
            mark(f"dask / loky ({family})", ratio <= TARGET),
        )
    return t
