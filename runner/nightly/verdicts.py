"""The nightly comparison, pure: the figures and their direction, the verdict on one figure
of one variant against its earlier runs, and the history rows of a night (runner/nightly)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import numpy as np
import pandas as pd
from scipy.stats import median_abs_deviation

from runner.files import OutputKind

EXIT_REGRESSION = 1
ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SWEEP = ROOT / "sweeps" / "nightly.yaml"
DEFAULT_HISTORY = Path("results") / "history.csv"
NIGHTLY = Path("results") / "nightly"  # <timestamp>/ per run, trends/ for the plots
TRENDS_MARKER = "trends.json"
TRENDS_OUTPUT = OutputKind(  # the plots' folder is replaced whole each night, so it is ours
    command="nightly trends",
    marker=TRENDS_MARKER,
    entries=r"trends\.json|[a-z_]+\.png",
    signature="nightly trends",
)
JOBS = 2

HISTORY_COLUMNS = ("date", "commit", "host", "sweep", "variant", "figure", "value")
MIN_RUNS = 3  # earlier runs needed for a verdict
RELATIVE = 0.15  # a change below 15% of the baseline is never a verdict
SPREADS = 3.0  # ... nor one within 3 robust standard deviations of the runs
WINDOW = 5

Better = Literal["lower", "higher"]
Kind = Literal["regression", "improvement", "steady", "building baseline"]


@dataclass(frozen=True)
class Figure:
    name: str  # a column of runner.report's efficiency table
    better: Better
    label: str  # the y axis of its trend plot


FIGURES: tuple[Figure, ...] = (
    Figure("wall_s", "lower", "wall time (s)"),
    Figure("cpu_s", "lower", "CPU time (s)"),
    Figure("per_feasible_s", "lower", "search time per feasible solution (s)"),
    Figure("first_feasible_s", "lower", "time to the first feasible solution (s)"),
    Figure("peak_memory_mb", "lower", "peak memory (MB)"),
    Figure("states_mean", "lower", "mean states per model"),
    Figure("check_s", "lower", "mean check time per model (s)"),
    Figure("hypervolume", "higher", "hypervolume"),
    Figure("feasible", "higher", "feasible candidates"),
    # against the variant's reference front (variants that name one): the front's quality
    Figure("hv_ratio", "higher", "hypervolume ratio to the reference front"),
    Figure("igd_plus", "lower", "IGD+ to the reference front"),
    # proven gaps of the front's best values to the objectives' bounds (search.bound)
    Figure("travel_gap", "lower", "proven travel gap to optimal (relative)"),
    Figure("idle_gap", "lower", "proven idle gap to optimal"),
)
FIGURE_BY_NAME = {f.name: f for f in FIGURES}
STATUS = "status"  # the pseudo-figure of a variant that did not finish


@dataclass(frozen=True)
class Finding:
    """The verdict on one figure of one variant of the current run."""

    variant: str
    figure: str
    value: float
    baseline: float  # NaN while building the baseline
    threshold: float
    kind: Kind
    runs: int = 0  # earlier runs the baseline was taken from
    since: str = ""  # the date of the oldest of them
    note: str = ""  # why a variant that did not finish failed

    @property
    def change(self) -> float:
        """Relative change from the baseline (NaN without one)."""
        if not self.baseline or math.isnan(self.baseline):
            return math.nan
        return (self.value - self.baseline) / abs(self.baseline)


class NightlyError(Exception):
    """Bad input: one line naming the file (and line)."""


# ---- the comparison (pure)


def verdict(figure: Figure, variant: str, value: float, earlier: Sequence[float]) -> Finding:
    """Judge `value` against the earlier runs (oldest first, already cut to the window)."""
    runs = np.asarray(earlier, dtype=float)
    if len(runs) < MIN_RUNS:
        return Finding(
            variant, figure.name, value, math.nan, math.nan, "building baseline", len(runs)
        )
    baseline = float(np.median(runs))
    spread = float(median_abs_deviation(runs, scale="normal"))  # MAD x 1.4826
    threshold = max(RELATIVE * abs(baseline), SPREADS * spread)
    worse = value - baseline if figure.better == "lower" else baseline - value
    kind: Kind = "steady"
    if worse > threshold:
        kind = "regression"
    elif -worse > threshold:
        kind = "improvement"
    return Finding(variant, figure.name, value, baseline, threshold, kind, len(runs))


def sweep_name(value: Any) -> str:
    return value if isinstance(value, str) else ""


def by_date(history: pd.DataFrame) -> pd.DataFrame:
    """The history oldest first (rows of the same date keep their file order)."""
    when = pd.to_datetime(history["date"], utc=True, format="ISO8601")
    return history.assign(_when=when).sort_values("_when", kind="stable")


def judge(
    history: pd.DataFrame, current: pd.DataFrame, window: int = WINDOW, *, host: str | None = None
) -> list[Finding]:
    """A Finding for every figure of every variant of `current` (an efficiency table: sweep,
    variant, status and the FIGURES columns; optionally `error`, the reason a run failed),
    judged against `history` (HISTORY_COLUMNS). With `host`, baselines come from that host's
    runs when it has any."""
    past = {
        key: frame
        for key, frame in by_date(history).groupby(["sweep", "variant", "figure"], sort=False)
    }
    findings: list[Finding] = []
    for row in current.to_dict("records"):
        variant = str(row["variant"])
        if row["status"] != "ok":
            note = str(row["status"])
            error = row.get("error")
            if isinstance(error, str) and error:
                note += f": {error}"
            findings.append(
                Finding(variant, STATUS, math.nan, math.nan, math.nan, "regression", note=note)
            )
            continue
        for figure in FIGURES:
            value = row.get(figure.name)
            if value is None or value is pd.NA or not math.isfinite(float(value)):
                continue  # not measured (no feasible candidate, no /usage)
            runs = past.get((sweep_name(row.get("sweep")), variant, figure.name))
            if runs is not None and host is not None and (runs["host"] == host).any():
                runs = runs[runs["host"] == host]
            window_runs = runs.tail(window) if runs is not None else None
            earlier = [] if window_runs is None else window_runs["value"].astype(float).tolist()
            since = "" if window_runs is None or window_runs.empty else window_runs["date"].iloc[0]
            found = verdict(figure, variant, float(value), earlier)
            findings.append(replace(found, since=str(since)))
    return findings


def compare(
    history: pd.DataFrame, current: pd.DataFrame, window: int = WINDOW, *, host: str | None = None
) -> list[Finding]:
    """The regressions and improvements of `current` against `history` (see `judge`)."""
    return [
        f
        for f in judge(history, current, window, host=host)
        if f.kind in ("regression", "improvement")
    ]


def history_rows(current: pd.DataFrame, *, date: str, commit: str, host: str) -> pd.DataFrame:
    """The history rows of a run: one per figure measured of every variant that finished."""
    ok = current[current["status"] == "ok"]
    tidy = ok.assign(sweep=ok["sweep"].map(sweep_name)).melt(
        id_vars=["sweep", "variant"],
        value_vars=[f.name for f in FIGURES],
        var_name="figure",
        value_name="value",
    )
    tidy["value"] = pd.to_numeric(tidy["value"], errors="coerce").astype(float)
    tidy = tidy[np.isfinite(tidy["value"])]
    tidy = tidy.assign(date=date, commit=commit, host=host)
    tidy = tidy.sort_values("variant", kind="stable")  # melt keeps FIGURES' order per variant
    return tidy[list(HISTORY_COLUMNS)].reset_index(drop=True)


def one_per_variant(table: pd.DataFrame) -> pd.DataFrame:
    """One row per (sweep, variant): a folder resumed after an interruption holds both the
    salvaged file and the finished one; the finished one counts."""
    ranked = table.assign(_not_ok=table["status"] != "ok", _sweep=table["sweep"].map(sweep_name))
    ranked = ranked.sort_values("_not_ok", kind="stable")
    kept = ranked.drop_duplicates(["_sweep", "variant"], keep="first").sort_index()
    return kept.drop(columns=["_not_ok", "_sweep"])
