"""Nightly performance tracking (`make nightly`): run a fixed sweep, compare its figures with
the history of earlier nights, report regressions and improvements, draw trend plots.

``python -m runner.nightly [--sweep FILE] [--history CSV] [--results DIR] [--window N]
[--no-run] [--trends DIR]`` runs ``sweeps/nightly.yaml`` on 2 workers into
``results/nightly/<timestamp>/`` (``--no-run`` reuses the recordings of ``--results DIR``, by
default the latest such folder), computes each variant's figures with
``runner.report.efficiency``, compares them with the history, appends this run to the history
(``results/history.csv``), prints the regressions and improvements and draws one trend plot per
figure into ``results/nightly/trends/``. Exit code 1 on any regression, 0 otherwise, 2 on bad
input (one line on stderr, nothing written).

History: a tidy CSV, one row per (run, variant, figure): ``date, commit, host, sweep, variant,
figure, value``. Each night appends its rows (the header only when the file is new); earlier rows
are never rewritten. Only variants that finished are recorded: a failed run's figures say
nothing about the code's speed.

Figures and their direction (``FIGURES``): lower is better for wall_s, cpu_s, per_feasible_s,
first_feasible_s, peak_memory_mb, states_mean, check_s and igd_plus; higher is better for
hypervolume, feasible and hv_ratio (hv_ratio and igd_plus only for variants that name a
reference front).

The rule, per variant and figure:

- baseline: the median of the last N runs (``--window``, default 5) of that variant and figure in
  the history, taken from the runs on this host (from every host when it has none here);
- spread: the median absolute deviation of those runs scaled by 1.4826 (a robust standard
  deviation, not thrown by one odd night);
- threshold: the larger of 15% of the baseline and 3 times the spread;
- regression: a change from the baseline in the worse direction larger than the threshold;
  improvement: likewise in the better direction; anything else is steady;
- fewer than 3 earlier runs: no verdict ("building baseline");
- a variant that did not finish (status not ok: failed, limit, interrupted) is a regression.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from rich.console import Console
from rich.table import Table
from rich.text import Text
from scipy.stats import median_abs_deviation

from kanoa.model import ProblemError
from runner.arguments import EXIT_BAD_INPUT, OneLineArgumentParser
from runner.files import OutputFolder, OutputKind, check_output, replacing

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


def _sweep_name(value: Any) -> str:
    return value if isinstance(value, str) else ""


def _by_date(history: pd.DataFrame) -> pd.DataFrame:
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
        for key, frame in _by_date(history).groupby(["sweep", "variant", "figure"], sort=False)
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
            runs = past.get((_sweep_name(row.get("sweep")), variant, figure.name))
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
    tidy = ok.assign(sweep=ok["sweep"].map(_sweep_name)).melt(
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
    ranked = table.assign(_not_ok=table["status"] != "ok", _sweep=table["sweep"].map(_sweep_name))
    ranked = ranked.sort_values("_not_ok", kind="stable")
    kept = ranked.drop_duplicates(["_sweep", "variant"], keep="first").sort_index()
    return kept.drop(columns=["_not_ok", "_sweep"])


# ---- the history file


def empty_history() -> pd.DataFrame:
    frame = pd.DataFrame({c: pd.Series(dtype=str) for c in HISTORY_COLUMNS})
    return frame.astype({"value": float})


def read_history(path: Path) -> pd.DataFrame:
    """The history file as a DataFrame (empty when the file does not exist yet); NightlyError
    naming the file and line for anything malformed."""
    if not path.exists():
        return empty_history()
    rows: list[list[str]] = []
    lines: list[int] = []
    reader = None
    try:
        with open(path, encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                return empty_history()
            if header != list(HISTORY_COLUMNS):
                raise NightlyError(
                    f"{path}:1: not a history file: expected the header "
                    f"{','.join(HISTORY_COLUMNS)}, found {','.join(header)[:80]!r}"
                )
            for fields in reader:
                if not fields:
                    continue  # a blank line
                if len(fields) != len(HISTORY_COLUMNS):
                    raise NightlyError(
                        f"{path}:{reader.line_num}: expected {len(HISTORY_COLUMNS)} fields, "
                        f"found {len(fields)}"
                    )
                rows.append(fields)
                lines.append(reader.line_num)
    except IsADirectoryError:
        raise NightlyError(f"{path}: is a folder, not a history file") from None
    except OSError as e:
        raise NightlyError(f"{path}: cannot read the history ({e.strerror or e})") from None
    except UnicodeDecodeError:
        line = f":{reader.line_num + 1}" if reader is not None else ""
        raise NightlyError(f"{path}{line}: not a text file (not UTF-8)") from None
    except csv.Error as e:
        line = f":{reader.line_num}" if reader is not None else ""
        raise NightlyError(f"{path}{line}: malformed CSV ({e})") from None
    frame = pd.DataFrame(rows, columns=list(HISTORY_COLUMNS))
    value = pd.to_numeric(frame["value"], errors="coerce")
    when = pd.to_datetime(frame["date"], utc=True, format="ISO8601", errors="coerce")
    problems = (
        ("date", when.isna(), "not an ISO 8601 date"),
        ("variant", frame["variant"] == "", "empty"),
        ("figure", frame["figure"] == "", "empty"),
        ("value", ~np.isfinite(value.fillna(np.inf)), "not a finite number"),
    )
    for column, bad, what in problems:
        if bad.any():
            k = int(np.flatnonzero(bad.to_numpy())[0])
            raise NightlyError(f"{path}:{lines[k]}: {column} {frame[column].iloc[k]!r}: {what}")
    return frame.assign(value=value.astype(float))


def append_history(path: Path, rows: pd.DataFrame) -> None:
    """Append `rows` to the history in one write (the header only when the file is new)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.exists() or path.stat().st_size == 0
    text = rows.to_csv(index=False, header=new, lineterminator="\n")
    if not new:
        with open(path, "rb") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":  # a file edited by hand: never glue onto its last row
                text = "\n" + text
    with open(path, "a", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


# ---- trend plots


def _save_png(fig: Any, target: Path) -> None:
    """Write beside the target, then rename: a plot is replaced whole or not at all."""
    try:
        with replacing(target) as tmp:
            fig.savefig(tmp, format="png", dpi=100)
    finally:
        plt.close(fig)


def trend_plots(
    history: pd.DataFrame,
    findings: Sequence[Finding],
    folder: Path,
    sweeps: Sequence[str],
    date: str,
) -> list[Path]:
    """One PNG per figure: a line per variant of `sweeps` over the runs by date, with the band
    (baseline +- threshold) the run of `date` was judged against shaded from its oldest
    baseline run on, and that run marked red where it regressed, green where it improved."""
    folder.mkdir(parents=True, exist_ok=True)
    data = _by_date(history[history["sweep"].isin(list(sweeps))])
    judged = {(f.variant, f.figure): f for f in findings}
    when = pd.to_datetime(date, utc=True, format="ISO8601")
    tab20 = plt.get_cmap("tab20").colors  # pairs of a dark and a light shade: darks first
    colours = tab20[0::2] + tab20[1::2]
    written = []
    for figure in FIGURES:
        rows = data[data["figure"] == figure.name]
        fig, ax = plt.subplots(figsize=(11, 5.5), constrained_layout=True)
        for k, (variant, runs) in enumerate(rows.groupby("variant", sort=True)):
            colour = colours[k % len(colours)]
            style = ("-", "--", ":")[k // len(colours) % 3]
            ax.plot(
                runs["_when"], runs["value"], style, marker="o", ms=3, color=colour, label=variant
            )
            f = judged.get((str(variant), figure.name))
            if f is None or math.isnan(f.baseline):
                continue
            since = pd.to_datetime(f.since, utc=True, format="ISO8601")
            low, high = f.baseline - f.threshold, f.baseline + f.threshold
            span = sorted([since, when])  # a reprocessed old run may predate its baseline
            ax.fill_between(span, low, high, color=colour, alpha=0.15, linewidth=0)
            if f.kind in ("regression", "improvement"):
                mark = "red" if f.kind == "regression" else "green"
                ax.plot([when], [f.value], "X", ms=10, color=mark)
        positive = rows["value"][rows["value"] > 0]
        if len(positive) == len(rows) and len(rows) and positive.max() / positive.min() > 20:
            ax.set_yscale("log")  # variants that differ by orders of magnitude
        if len(rows):
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        else:
            ax.text(0.5, 0.5, "no runs", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(f"{figure.name}: {figure.label}, {figure.better} is better")
        ax.set_ylabel(figure.label)
        ax.set_xlabel("date of the run")
        ax.grid(alpha=0.3)
        fig.autofmt_xdate()
        target = folder / f"{figure.name}.png"
        _save_png(fig, target)
        written.append(target)
    return written


# ---- the command


def _findings_table(findings: Sequence[Finding]) -> Table:
    t = Table(title="Nightly: regressions and improvements", title_justify="left")
    for column in ("variant", "figure", "verdict"):
        t.add_column(column, overflow="fold")  # names are never cut short
    for column in ("value", "baseline", "change", "threshold"):
        t.add_column(column, justify="right")
    order = {"regression": 0, "improvement": 1}
    for f in sorted(findings, key=lambda f: (order[f.kind], f.variant, f.figure)):
        style = "red" if f.kind == "regression" else "green"
        if f.figure == STATUS:
            t.add_row(f.variant, f.figure, Text(f.kind, style=style), f.note, "ok", "", "")
            continue
        t.add_row(
            f.variant,
            f.figure,
            Text(f.kind, style=style),
            f"{f.value:.4g}",
            f"{f.baseline:.4g}",
            "-" if math.isnan(f.change) else f"{f.change:+.0%}",  # from a baseline of 0
            f"{f.threshold:.3g}",
        )
    return t


def _check_new_file(path: Path, option: str) -> None:
    """A file may be made at `path`: it is no folder, and the nearest existing folder above
    it is a folder (not a file)."""
    if path.is_dir():
        raise NightlyError(f"{path}: is a folder, not a file ({option})")
    above = Path(os.path.abspath(path)).parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise NightlyError(f"{path}: {above} is a file, so no file can be made under it ({option})")


def _latest_run(base: Path) -> Path:
    runs = sorted(p for p in base.glob("*") if p.is_dir() and re.fullmatch(r"\d{8}-\d{6}", p.name))
    if not runs:
        raise NightlyError(f"{base}: no recorded nightly run to reuse (--no-run without --results)")
    return runs[-1]


def _run_sweep(sweep_file: Path, folder: Path | None, console: Console) -> Path:
    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    sweep = load_sweep(sweep_file)  # every error of the file before any work starts
    variants = expand(sweep)
    folder = folder or NIGHTLY / time.strftime("%Y%m%d-%H%M%S")
    summary = run_sweep(
        variants, sweep.name, folder, jobs=JOBS, console=console, sweep_file=str(sweep_file)
    )
    console.print(
        f"nightly sweep: {len(summary.outcomes)} run, {len(summary.skipped)} skipped "
        f"in {summary.seconds:.1f} s; recordings in {summary.folder}",
        markup=False,
        highlight=False,
    )
    return folder


def _most_common(values: Sequence[Any], default: str) -> str:
    present = [v for v in values if isinstance(v, str) and v]
    return max(set(present), key=present.count) if present else default


def _run_info(runs: Sequence[Any]) -> tuple[str, str, str]:
    """date (the earliest start of the run's variants, UTC), commit and host of a run."""
    heads = [r["/run"][-1] for r in runs if r["/run"]]
    started = pd.to_datetime(
        pd.Series([h.get("started") for h in heads], dtype=object),
        utc=True,
        format="ISO8601",
        errors="coerce",
    ).dropna()
    when = started.min() if len(started) else pd.Timestamp(datetime.now(UTC))
    date = when.isoformat(timespec="seconds")
    commit = _most_common([h.get("git_commit") for h in heads], "")
    host = _most_common([h.get("host") for h in heads], socket.gethostname())
    return date, commit, host


def _window(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < MIN_RUNS:
        raise argparse.ArgumentTypeError(f"expected at least {MIN_RUNS} runs, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = OneLineArgumentParser(
        prog="python -m runner.nightly",
        description="Run the nightly sweep, compare its figures with the history, append it, "
        "print regressions and improvements, draw trend plots. Exit 1 on any regression.",
    )
    p.add_argument("--sweep", type=Path, default=DEFAULT_SWEEP, help="sweep file (nightly.yaml)")
    p.add_argument("--history", type=Path, default=DEFAULT_HISTORY, help="history CSV")
    p.add_argument(
        "--results",
        type=Path,
        metavar="DIR",
        help="recordings folder: run into it, or with --no-run reuse it "
        "(default results/nightly/<timestamp>; with --no-run the latest one)",
    )
    p.add_argument(
        "--window", type=_window, default=WINDOW, help=f"earlier runs per baseline ({WINDOW})"
    )
    p.add_argument("--no-run", action="store_true", help="reuse recorded files, run nothing")
    p.add_argument(
        "--trends", type=Path, default=NIGHTLY / "trends", help="folder of the trend plots"
    )
    return p


def nightly(args: argparse.Namespace, console: Console) -> int:
    from runner.report import efficiency

    history = read_history(args.history)  # a malformed history fails before the long run
    # Where it writes, checked before the long run: the history is appended to only when it is
    # a history file (read_history) or new, the plots' folder is replaced only when it is ours.
    _check_new_file(args.history, "--history")
    check_output(args.trends, TRENDS_OUTPUT, option="--trends")
    if args.no_run:
        folder = args.results or _latest_run(NIGHTLY)
        if not folder.is_dir():
            raise NightlyError(f"{folder}: no such folder (--results)")
    else:
        folder = _run_sweep(args.sweep, args.results, console)
    eff = efficiency([folder])
    if eff.skipped:
        path, reason = eff.skipped[0]
        raise NightlyError(f"{path}: {reason}")
    errors = [r["/error"][-1]["message"] if r["/error"] else "" for r in eff.runs]
    current = one_per_variant(eff.table.assign(error=errors))
    date, commit, host = _run_info(eff.runs)
    # A run judged again (--no-run on a folder already in the history) is compared with the
    # runs before it, not with itself, and is not appended a second time.
    if len(history):
        same = (history["date"].astype(str) == date) & (history["host"].astype(str) == host)
    else:
        same = pd.Series(False, index=history.index)
    earlier = history[~same]
    judged = judge(earlier, current, args.window, host=host)
    rows = history_rows(current, date=date, commit=commit, host=host)
    if same.any():
        rows = rows.iloc[0:0]
        note = f"this run is in {args.history} already: not appended again"
    else:
        append_history(args.history, rows)
        note = f"{len(rows)} rows appended to {args.history}"
    findings = [f for f in judged if f.kind in ("regression", "improvement")]
    if findings:
        console.print(_findings_table(findings))
    counts = {k: sum(f.kind == k for f in judged) for k in ("regression", "improvement")}
    steady = sum(f.kind == "steady" for f in judged)
    building = sum(f.kind == "building baseline" for f in judged)
    waiting = f" (fewer than {MIN_RUNS} earlier runs)" if building else ""
    console.print(
        f"{len(current)} variants: {counts['regression']} regressions, "
        f"{counts['improvement']} improvements, {steady} steady, {building} building "
        f"baseline{waiting}; {note}",
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    sweeps = sorted(set(current["sweep"].map(_sweep_name)))
    if same.any() or not len(rows):
        everything = history
    else:
        everything = pd.concat([history, rows], ignore_index=True) if len(history) else rows
    with OutputFolder(args.trends, TRENDS_OUTPUT, option="--trends") as tmp:
        plots = trend_plots(everything, judged, tmp, sweeps, date)
        marker = {"kanoa": TRENDS_OUTPUT.signature, "date": date, "history": str(args.history)}
        (tmp / TRENDS_MARKER).write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")
    console.print(f"trend plots: {len(plots)} in {args.trends}", markup=False, highlight=False)
    return EXIT_REGRESSION if counts["regression"] else 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    console = Console()
    errors = Console(stderr=True, highlight=False, soft_wrap=True)
    try:
        return nightly(args, console)
    except (NightlyError, ProblemError) as e:
        errors.print(f"error: {e}", markup=False)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("nightly: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
