"""`make bench`: the same variants through joblib's local backend (loky) and through dask, per
variant. Runs alternate between the two so that drifts in the machine's speed hit both; each
variant's figure is the median of its seeds' and runs' times (the variant's own process, from
its start to its last message), so cluster start-up is not counted. loky keeps its worker
processes from one run to the next; the dask runs share one local cluster likewise, so that
neither backend's workers are fresh where the other's have run variants before."""

from __future__ import annotations

import io
import statistics
import tempfile
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from runner.bench.targets import ROOT
from runner.report.compare import variant_family

TARGET = 1.10  # dask / loky, per variant (issue 15)


def backends(mark: Any, runs: int = 4) -> Table:
    """Per variant family of sweeps/paper.yaml: median seconds under loky and under a local
    dask cluster (2 workers, 1 thread each), and their ratio; `mark(name, met)` records the
    target of each variant."""
    from runner.execute import local_dask_cluster, run_sweep
    from runner.sweep import expand, load_sweep

    variants = expand(load_sweep(ROOT / "sweeps" / "paper.yaml"))
    quiet = Console(file=io.StringIO())
    seconds: dict[tuple[str, str], list[float]] = {}
    cpu: dict[tuple[str, str], list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp, local_dask_cluster(2) as cluster:
        for k in range(runs):
            for backend in ("loky", "dask"):
                summary = run_sweep(
                    variants,
                    "paper",
                    Path(tmp) / f"{backend}-{k}",
                    jobs=2,
                    force=True,
                    backend=backend,
                    scheduler=cluster.scheduler_address if backend == "dask" else None,
                    console=quiet,
                )
                failed = [o.variant for o in summary.outcomes if o.status != "ok"]
                assert not failed, f"paper.yaml variants failed under {backend}: {failed}"
                for o in summary.outcomes:
                    key = variant_family(o.variant), backend
                    seconds.setdefault(key, []).append(o.seconds)
                    cpu.setdefault(key, []).append(o.cpu_seconds or 0.0)
    t = Table(
        title=f"sweeps/paper.yaml under loky and dask (2 workers, recording on, {runs} runs "
        f"each, alternating): median and range of each variant's seconds (its process, from "
        f"start to last message), the ratios of the medians, of the fastest runs and of the "
        f"median CPU seconds of the variant's process; target: dask <= {TARGET:.2f}x loky for "
        "every variant (the ratio of the medians)",
        title_justify="left",
    )
    for col in ("variant", "loky", "dask", "dask / loky", "fastest", "cpu", ""):
        t.add_column(col, justify="left" if col == "variant" else "right")
    ratios = []
    for family in dict.fromkeys(f for f, _ in seconds):
        local, dask = seconds[family, "loky"], seconds[family, "dask"]
        ratio = statistics.median(dask) / statistics.median(local)
        ratios.append(ratio)
        fastest = min(dask) / min(local)
        on_cpu = statistics.median(cpu[family, "dask"]) / statistics.median(cpu[family, "loky"])
        t.add_row(
            family,
            _spread(local),
            _spread(dask),
            f"{ratio:.2f}x",
            f"{fastest:.2f}x",
            f"{on_cpu:.2f}x",
            mark(f"dask / loky ({family})", ratio <= TARGET),
        )
    t.add_row("all (geometric mean)", "", "", f"{statistics.geometric_mean(ratios):.2f}x")
    return t


def _spread(seconds: list[float]) -> str:
    return f"{statistics.median(seconds):.2f} s ({min(seconds):.2f}-{max(seconds):.2f})"
