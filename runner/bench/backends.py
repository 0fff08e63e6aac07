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

TARGET = 1.10  # dask / local, per variant


def backends(mark: Any, runs: int = 3) -> Table:
    """Per variant family of sweeps/paper.yaml: median seconds under loky and under a local
    dask cluster (2 workers, 1 thread each), and their ratio; `mark(name, met)` records the
    target."""
    from runner.execute import local_dask_cluster, run_sweep
    from runner.sweep import expand, load_sweep

    variants = expand(load_sweep(ROOT / "sweeps" / "paper.yaml"))
    quiet = Console(file=io.StringIO())
    seconds: dict[tuple[str, str], list[float]] = {}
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
                    seconds.setdefault((variant_family(o.variant), backend), []).append(o.seconds)
    t = Table(
        title=f"sweeps/paper.yaml under loky and dask (2 workers, recording on, {runs} runs "
        f"each, alternating): median and range of each variant's seconds, and the ratios of "
        f"the medians and of the fastest runs (the least disturbed); target: dask <= "
        f"{TARGET:.2f}x loky over all variants (the geometric mean of the medians' ratios: one "
        "variant's moves by 10-30% from run to run on this machine)",
        title_justify="left",
    )
    for col in ("variant", "loky", "dask", "dask / loky", "fastest", ""):
        t.add_column(col, justify="left" if col == "variant" else "right")
    ratios = []
    for family in dict.fromkeys(f for f, _ in seconds):
        local, dask = seconds[family, "loky"], seconds[family, "dask"]
        ratio = statistics.median(dask) / statistics.median(local)
        ratios.append(ratio)
        fastest = min(dask) / min(local)
        t.add_row(family, _spread(local), _spread(dask), f"{ratio:.2f}x", f"{fastest:.2f}x", "")
    overall = statistics.geometric_mean(ratios)
    t.add_row(
        "all", "", "", f"{overall:.2f}x", "", mark("dask / loky (all variants)", overall <= TARGET)
    )
    return t


def _spread(seconds: list[float]) -> str:
    return f"{statistics.median(seconds):.2f} s ({min(seconds):.2f}-{max(seconds):.2f})"
