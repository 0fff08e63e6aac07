"""`kanoa report RESULTS...`: one efficiency row per recorded variant (an MCAP file of a sweep),
written as ``efficiency.csv``, ``efficiency.md`` and a self-contained ``report.html`` with plots.

The figures follow the KANOA paper's efficiency evaluation: time per feasible solution per
variant, scaling of wall time and model size with instances and robots, and the Pareto fronts.
``runner/nightly.py`` reads the CSV's columns (``COLUMNS``): keep their names stable.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator
from rich.console import Console
from rich.table import Table
from rich.text import Text

from runner.arguments import EXIT_BAD_INPUT
from runner.compare import (
    COMPARED,
    FIGURES,
    axis_family,
    axis_values,
    comparison,
    configuration_labels,
    fmt,
    problem_key,
    search_text,
    spread,
    summary,
    variant_family,
)
from runner.files import OutputFolder, OutputKind, check_output
from runner.record import RecordError, Run, read_recording
from runner.report_html import comparison_html, page, runs_html, summary_html
from runner.sweep_folder import REPORT, SUPERSEDED

DEFAULT_OUT = Path("results") / "report"
FILES = ("efficiency.csv", "efficiency.md", "report.html")
MARKER = "report.json"  # what was read and skipped; marks the folder as a report's own
REPORT_OUTPUT = OutputKind(
    command="kanoa report",
    marker=MARKER,
    entries="|".join(re.escape(n) for n in (*FILES, MARKER)),
    signature="report",
)
FRONT_CAP = 12  # variants drawn in the Pareto plot: more markers than this are unreadable

COLUMNS = (
    "sweep",
    "variant",
    "seed",
    "status",
    "instances",
    "robots",
    "clusters",
    "allocations",
    "candidates",
    "feasible",
    "pareto_size",
    "hypervolume",
    "first_feasible_s",
    "per_feasible_s",
    "wall_s",
    "cpu_s",
    "peak_memory_mb",
    "states_mean",
    "states_max",
    "build_s",
    "check_s",
    "cache_hit_rate",
    # against the variant's reference front (spec §9), when it names one
    "hv_ratio",
    "igd_plus",
    "epsilon",
    "exact_points",
    "reference_points",
    "file",
    # what compares (runner/compare.py): the results argument the file was found under, the
    # problem solved (a hash), the search settings, and the configuration's label
    "source",
    "problem",
    "search",
    "config",
)
# Counts that may be unknown (a run stopped before its problem or allocations were recorded).
_NULLABLE_INTS = ("seed", "instances", "robots", "states_max", "exact_points", "reference_points")
_COUNTS = ("allocations", "candidates", "feasible", "pareto_size")

# An aborted run's /error message when a variant hit its time or memory limit (runner/execute).
_LIMIT_MESSAGE = re.compile(r"\b(time|memory) limit\b|\bout of memory\b", re.IGNORECASE)
_SUFFIXES = (".partial", ".mcap", ".failed", ".recovered")
NAN = float("nan")


@dataclass(frozen=True, eq=False)  # eq would compare DataFrames, which has no truth value
class Efficiency:
    table: pd.DataFrame  # one row per variant file, columns COLUMNS
    skipped: tuple[tuple[str, str], ...]  # (path, one-line reason)
    runs: tuple[Run, ...]  # the runs read, in the order of the rows


# ---- reading


def status_label(recording_status: str | None, errors: Sequence[str]) -> str:
    """The report's status of a file: ok, limit, failed or interrupted."""
    if recording_status == "finished":
        return "ok"
    if recording_status == "recovered":
        return "interrupted"
    if recording_status == "aborted":
        return "limit" if any(_LIMIT_MESSAGE.search(m) for m in errors) else "failed"
    raise ValueError(f"unknown recording status {recording_status!r}")


def _no_plan(status: str, feasible: int) -> str:
    """A run that finished without one feasible candidate found no plan: not a plain ok."""
    return "no plan" if status == "ok" and feasible == 0 else status


def _variant_from_name(path: Path) -> str:
    name = path.name
    for suffix in _SUFFIXES:
        name = name.removesuffix(suffix)
    return name


def _mean(values: pd.Series) -> float:
    return float(values.mean()) if len(values) else NAN


def efficiency_row(run: Run) -> dict[str, Any]:
    """The figures of one run (RecordError when the file is not a kanoa recording)."""
    if run.status is None:
        raise RecordError(run.path, "not a kanoa recording (no kanoa.recording metadata)")
    head = run["/run"][-1] if run["/run"] else {}
    problem = run["/problem"][-1]["problem"] if run["/problem"] else None
    allocations = run["/allocation"]
    instance_ids = {i for a in allocations for i in a["allocation"]}  # each covers every one
    evaluations = pd.DataFrame(run["/evaluation"], columns=["index", "feasible", "seconds"])
    evaluations = evaluations.sort_values("index", kind="stable")
    feasible = evaluations["feasible"].astype(bool)
    models = pd.DataFrame(run["/model"], columns=["states", "build_time", "check_time"])
    generations = run["/generation"]
    last_generation = generations[-1] if generations else None
    front = run["/front"][-1] if run["/front"] else None
    timing = {m["stage"]: float(m["seconds"]) for m in run["/timing"]}  # the last per stage
    usage = run["/usage"][-1] if run["/usage"] else {}

    # Time to the first feasible candidate: the evaluation times of every candidate before it.
    elapsed = evaluations["seconds"].astype(float).cumsum()[feasible]
    search_s = timing.get("search", last_generation["seconds"] if last_generation else NAN)
    n_feasible = int(feasible.sum())
    if front is not None:
        hypervolume = float(front["hypervolume"])
    else:
        hypervolume = float(last_generation["hypervolume"]) if last_generation else NAN
    lookups = last_generation["cache_lookups"] if last_generation else 0
    return {
        "sweep": head.get("sweep"),
        "variant": head.get("variant") or _variant_from_name(run.path),
        "seed": head.get("seed"),
        "status": _no_plan(
            status_label(run.status, [m["message"] for m in run["/error"]]), n_feasible
        ),
        "instances": len(instance_ids) if allocations else None,
        "robots": len(problem["robots"]) if problem is not None else None,
        "clusters": _mean(pd.Series([len(a["clusters"]) for a in allocations], dtype=float)),
        "allocations": len(allocations),
        "candidates": len(evaluations),
        "feasible": n_feasible,
        "pareto_size": len(front["points"]) if front is not None else 0,
        "hypervolume": hypervolume,
        "first_feasible_s": float(elapsed.iloc[0]) if len(elapsed) else NAN,
        "per_feasible_s": float(search_s) / n_feasible if n_feasible else NAN,
        # the pipeline without enumerating an exact reference front first (its own stage)
        "wall_s": timing.get("total", NAN) - timing.get("reference", 0.0),
        "cpu_s": float(usage.get("cpu_seconds", NAN)),
        "peak_memory_mb": float(usage.get("peak_memory_mb", NAN)),
        "states_mean": _mean(models["states"]),
        "states_max": int(models["states"].max()) if len(models) else None,
        "build_s": _mean(models["build_time"]),
        "check_s": _mean(models["check_time"]),
        "cache_hit_rate": last_generation["cache_hits"] / lookups if lookups else NAN,
        **_quality(front),
        "file": str(run.path),
        "problem": problem_key(head.get("params"), str(head.get("variant") or run.path.stem)),
        "search": search_text(head.get("params")),
    }


def _quality(front: dict[str, Any] | None) -> dict[str, Any]:
    q = (front or {}).get("quality") or {}

    def number(key: str) -> float:
        value = q.get(key)
        return NAN if value is None else float(value)

    return {
        "hv_ratio": number("hypervolume_ratio"),
        "igd_plus": number("igd_plus"),
        "epsilon": number("epsilon"),
        "exact_points": q.get("exact_points"),
        "reference_points": q.get("reference_points"),
    }


def _mcap_files(paths: Iterable[Path | str]) -> Iterator[tuple[int, Path, str | None]]:
    """Each file to read with None, or a path that gives none with the reason; each with the
    index of the path given it came from. Folders are searched recursively for *.mcap
    (finished, failed and recovered; never *.mcap.partial), except in the superseded/ folders
    below them: a folder given is read whole."""
    seen: set[Path] = set()
    for source, given in enumerate(map(Path, paths)):
        if given.is_dir():
            found = sorted(
                p
                for p in given.rglob("*.mcap")
                if p.is_file() and SUPERSEDED not in p.relative_to(given).parts[:-1]
            )
            if not found:
                yield source, given, "no .mcap files in this folder"
        elif given.exists():
            found = [given]
        else:
            yield source, given, "no such file or folder"
            continue
        for path in found:
            key = path.resolve()
            if key not in seen:
                seen.add(key)
                yield source, path, None


def efficiency(paths: Iterable[Path | str]) -> Efficiency:
    """Read every recording under `paths`; unreadable files are skipped with their reason."""
    rows: list[dict[str, Any]] = []
    runs: list[Run] = []
    skipped: list[tuple[str, str]] = []
    paths = [Path(p) for p in paths]
    for source, path, unusable in _mcap_files(paths):
        if unusable is not None:
            skipped.append((str(path), unusable))
            continue
        try:
            run = read_recording(path)
            row = efficiency_row(run)
        except RecordError as e:
            skipped.append((str(path), e.message))
            continue
        except (KeyError, TypeError, ValueError, IndexError) as e:  # a valid MCAP, odd content
            skipped.append((str(path), f"unexpected content ({type(e).__name__}: {e})"))
            continue
        rows.append(row | {"source": source})
        runs.append(run)
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    table = table.astype({c: "Int64" for c in _NULLABLE_INTS} | {c: "int64" for c in _COUNTS})
    table["config"] = configuration_labels(table, paths)
    return Efficiency(table, tuple(skipped), tuple(runs))


# ---- figures


def _labels(table: pd.DataFrame) -> list[str]:
    """A distinct label per row: the variant, with its sweep when several sweeps are mixed,
    and its configuration when several run the same variant."""
    names = table["variant"].astype(str)
    if table["sweep"].nunique(dropna=False) > 1:
        names = table["sweep"].fillna("?").astype(str) + "/" + names
    if names.duplicated(keep=False).any() and table["config"].nunique() > 1:
        names = names + " [" + table["config"].astype(str) + "]"
    repeated = names.duplicated(keep=False)
    numbers = pd.Series(range(1, len(names) + 1), index=names.index).astype(str)
    return list(names.where(~repeated, names + " #" + numbers))


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _no_data(ax: Any, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what}", ha="center", va="center", transform=ax.transAxes, color="0.4")


_STATUS_COLOURS = {
    "ok": "tab:blue",
    "no plan": "tab:purple",
    "limit": "tab:orange",
    "failed": "tab:red",
    "interrupted": "tab:gray",
}


def time_per_feasible_figure(table: pd.DataFrame) -> bytes:
    """Bars of search time per feasible solution, one per variant (the paper's efficiency
    figure); bars coloured by status, variants without a feasible candidate marked."""
    n = len(table)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * n + 2), 4.5), constrained_layout=True)
    values = table["per_feasible_s"].astype(float)
    x = np.arange(n)
    colours = [_STATUS_COLOURS[s] for s in table["status"]]
    ax.bar(x, values.fillna(0).to_numpy(), color=colours)
    positive = values[values > 0]
    if len(positive) and positive.max() / positive.min() > 100:
        ax.set_yscale("log")  # variants that differ by orders of magnitude
    for k in np.flatnonzero(values.isna().to_numpy()):
        ax.text(k, 0, " no feasible", rotation=90, ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, _labels(table), rotation=45, ha="right", fontsize=8)
    present = [s for s in _STATUS_COLOURS if s in set(table["status"])]
    if present != ["ok"] and n:
        handles = [Patch(color=_STATUS_COLOURS[s], label=s) for s in present]
        ax.legend(handles=handles, fontsize=8, loc="best")
    ax.set_ylabel("search time per feasible solution (s)")
    ax.set_title("Time per feasible solution")
    ax.grid(axis="y", alpha=0.3)
    if n == 0:
        _no_data(ax, "runs")
    return _png(fig)


def scaling_figure(table: pd.DataFrame) -> bytes:
    """Wall time and mean model states against instances and robots (log y): one line per
    variant family (the variant's name before its axis tags, per sweep and configuration,
    and per value of the constraint axes: `wings t40`) through the means of its seeds, each
    point labelled with its size axes (`tasks4 robots4`); the runs themselves as dots."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    names = table["variant"].astype(str)
    tags = names.map(axis_values)
    named = table.assign(
        values=tags.map(lambda t: t[0]),
        line=names.map(axis_family) + tags.map(lambda t: f" {t[1]}" if t[1] else ""),
    )
    if named["sweep"].nunique(dropna=False) > 1:
        named["line"] = named["sweep"].fillna("?").astype(str) + "/" + named["line"]
    if named["config"].nunique() > 1:
        named["line"] = named["line"] + " [" + named["config"].astype(str) + "]"
    for row, (y, y_label) in enumerate((("wall_s", "wall time (s)"), ("states_mean", "states"))):
        for col, x in enumerate(("instances", "robots")):
            ax = axes[row][col]
            data = named[["line", "values", x, y]].dropna(subset=[x, y])
            data = data.assign(**{x: data[x].astype(float), y: data[y].astype(float)})
            data = data[data[y] > 0]  # a log axis has no room for zero
            for line, runs in data.groupby("line", sort=True):
                points = runs.groupby([x, "values"], sort=True)[y].mean().reset_index()
                points = points.sort_values([x, "values"])
                (drawn,) = ax.plot(points[x], points[y], marker="o", label=line)
                ax.scatter(runs[x], runs[y], s=10, alpha=0.3, color=drawn.get_color())
                for _, p in points.iterrows():
                    if p["values"]:
                        ax.annotate(
                            p["values"],
                            (p[x], p[y]),
                            textcoords="offset points",
                            xytext=(4, 3),
                            fontsize=6,
                            color=drawn.get_color(),
                        )
            if len(data):
                ax.set_yscale("log")
                ax.legend(fontsize=7, loc="best")
            else:
                _no_data(ax, "data")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # counts of things
            ax.set_xlabel(x)
            ax.set_ylabel(y_label)
            ax.grid(alpha=0.3)
    fig.suptitle("Scaling (one line per variant family)")
    return _png(fig)


_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">", "h", "p")


def pareto_figure(labels: Sequence[str], runs: Sequence[Run], cap: int = FRONT_CAP) -> bytes:
    """Failure probability against idle and against travel: one marker series per variant
    with a recorded front (the first `cap` of them)."""
    fronts = [
        (label, run["/front"][-1]["points"])
        for label, run in zip(labels, runs, strict=True)
        if run["/front"] and run["/front"][-1]["points"]
    ]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
    for ax, other in zip(axes, ("idle", "travel"), strict=True):
        for k, (label, points) in enumerate(fronts[:cap]):
            ax.scatter(
                [p["objectives"]["failure_probability"] for p in points],
                [p["objectives"][other] for p in points],
                marker=_MARKERS[k % len(_MARKERS)],
                s=36,
                alpha=0.8,
                label=label,
            )
        ax.set_xlabel("failure probability")
        ax.set_ylabel(other)
        ax.grid(alpha=0.3)
        if not fronts:
            _no_data(ax, "Pareto front recorded")
    if fronts:
        axes[1].legend(fontsize=8, loc="center left", bbox_to_anchor=(1.02, 0.5))
    shown = f" (the first {cap} of {len(fronts)} variants)" if len(fronts) > cap else ""
    fig.suptitle(f"Pareto fronts{shown}")
    return _png(fig)


def quality_figure(runs: Sequence[Run], cap: int = FRONT_CAP) -> bytes:
    """Anytime curves: the hypervolume ratio to the reference front against search time, per
    variant (seeds merged: each seed a thin line, the median over seeds by generation bold),
    for the runs whose generations were scored against a reference."""
    curves: dict[str, list[list[tuple[float, float]]]] = {}
    for run in runs:
        points = [
            (float(g["seconds"]), float(g["quality"]["hypervolume_ratio"]))
            for g in run["/generation"]
            if g.get("quality")
        ]
        if points:
            head = run["/run"][-1] if run["/run"] else {}
            name = str(head.get("variant") or _variant_from_name(run.path))
            curves.setdefault(variant_family(name), []).append(points)
    fig, ax = plt.subplots(figsize=(11, 5), constrained_layout=True)
    for k, (variant, seeds) in enumerate(sorted(curves.items())[:cap]):
        colour = f"C{k % 10}"
        for points in seeds:
            ax.plot(*zip(*points, strict=True), color=colour, alpha=0.3, linewidth=0.8)
        longest = max(map(len, seeds))
        median = [
            (
                float(np.median([p[g][0] for p in seeds if len(p) > g])),
                float(np.median([p[g][1] for p in seeds if len(p) > g])),
            )
            for g in range(longest)
        ]
        ax.plot(*zip(*median, strict=True), color=colour, linewidth=2, label=variant)
    if curves:
        ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.02, 0.5))
    else:
        _no_data(ax, "run scored against a reference front")
    ax.set_xlabel("search time (s)")
    ax.set_ylabel("hypervolume ratio to the reference front")
    ax.grid(alpha=0.3)
    fig.suptitle("Front quality against search time (median over seeds)")
    return _png(fig)


# ---- writing


def _for_display(table: pd.DataFrame) -> pd.DataFrame:
    """Missing values as None, which tabulate prints as an empty cell."""
    return table.astype(object).where(table.notna(), None)


def _markdown(eff: Efficiency) -> str:
    summarised = summary(eff.table)
    compared = comparison(summarised)
    parts = [
        "# kanoa efficiency report",
        "",
        "## Summary per variant (median, min, max over seeds)",
    ]
    parts += ["", _for_display(summarised).to_markdown(index=False, floatfmt=".6g"), ""]
    if compared is not None:
        parts += ["## Configurations compared (medians, and ratios to the first)", ""]
        parts += [_for_display(compared).to_markdown(index=False, floatfmt=".6g"), ""]
    parts += [
        "## Runs",
        "",
        _for_display(eff.table).to_markdown(index=False, floatfmt=".6g", missingval=""),
        "",
    ]
    if eff.skipped:
        parts += ["## Skipped files", ""]
        parts += [f"- `{path}`: {reason}" for path, reason in eff.skipped]
        parts.append("")
    return "\n".join(parts)


# Short headings and formats of the efficiency columns the tables show ("ratio": 3 decimals).
_HEADINGS: dict[str, tuple[str, str]] = {
    "variant": ("variant", ""),
    "config": ("configuration", ""),
    "seed": ("seed", "count"),
    "status": ("status", ""),
    "instances": ("inst", ""),
    "robots": ("rob", ""),
    "candidates": ("cand", ""),
    "feasible": ("feas", ""),
    "pareto_size": ("front", ""),
    "hypervolume": ("hv", "ratio"),
    "hv_ratio": ("hv/ref", "ratio"),
    "igd_plus": ("IGD+", "ratio"),
    "epsilon": ("eps+", "ratio"),
    "exact_points": ("exact", ""),
    "reference_points": ("ref pts", ""),
    "first_feasible_s": ("1st feas s", ""),
    "per_feasible_s": ("s/feas", ""),
    "wall_s": ("wall s", ""),
    "cpu_s": ("cpu s", ""),
    "peak_memory_mb": ("MiB", ""),
    "states_max": ("states", ""),
    "cache_hit_rate": ("cache", "ratio"),
}


def _columns(*names: str) -> tuple[tuple[str, str, str], ...]:
    return tuple((n, *_HEADINGS[n]) for n in names)


# the runs' columns in the page (the CSV has them all), and in the terminal (kept narrow: the
# table should fit 80 columns)
_HTML_RUNS = _columns(*_HEADINGS)
_SHOWN = _columns(
    "variant",
    "status",
    "instances",
    "robots",
    "candidates",
    "feasible",
    "pareto_size",
    "hypervolume",
    "per_feasible_s",
    "wall_s",
    "states_max",
    "hv_ratio",
)


def _html(eff: Efficiency, figures: Sequence[tuple[str, bytes]]) -> str:
    summarised = summary(eff.table)
    compared = comparison(summarised)
    sections = [("Summary per variant (median [min-max] over seeds)", summary_html(summarised))]
    if compared is not None:
        configs = list(dict.fromkeys(summarised["config"]))
        sections.append(
            (
                f"Configurations compared (ratios to {configs[0]})",
                comparison_html(compared, configs),
            )
        )
    sections.append(("Runs", runs_html(eff.table, _HTML_RUNS)))
    return page(len(eff.table), eff.skipped, sections, figures)


def write_report(eff: Efficiency, out: Path) -> list[Path]:
    """Write FILES and the marker into the folder `out` (absent, empty or an earlier report:
    ProblemError otherwise); returns their paths. The report is written into a temporary folder
    beside `out` and swapped in whole, so a failure leaves no half-written report."""
    with OutputFolder(Path(out), REPORT_OUTPUT) as tmp:
        labels = _labels(eff.table)
        figures = [
            ("Time per feasible solution", time_per_feasible_figure(eff.table)),
            ("Scaling with instances and robots", scaling_figure(eff.table)),
            ("Pareto fronts", pareto_figure(labels, eff.runs)),
            ("Front quality against search time", quality_figure(eff.runs)),
        ]
        eff.table.to_csv(tmp / "efficiency.csv", index=False)
        (tmp / "efficiency.md").write_text(_markdown(eff), encoding="utf-8")
        (tmp / "report.html").write_text(_html(eff, figures), encoding="utf-8")
        marker = {
            "kanoa": REPORT_OUTPUT.signature,
            "runs": [str(r.path) for r in eff.runs],
            "skipped": [{"path": p, "reason": r} for p, r in eff.skipped],
        }
        (tmp / MARKER).write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")
    return [Path(out) / name for name in FILES]


# ---- the command


_STATUS_STYLES = {
    "ok": "green",
    "no plan": "yellow",
    "limit": "yellow",
    "failed": "red",
    "interrupted": "magenta",
}


def _cell(value: Any, kind: str = "") -> Text:
    if value is None or value is pd.NA or (isinstance(value, float) and np.isnan(value)):
        return Text("-", style="dim")
    if kind == "ratio":
        return Text(f"{value:.3f}")
    if isinstance(value, float):
        return Text(f"{value:.3g}")
    return Text(str(value))


def _plain_table(title: str) -> Table:
    """A terminal table without borders, headings underlined (narrow: 80 columns)."""
    return Table(
        title=title,
        title_justify="left",
        box=None,
        header_style="bold underline",
        padding=(0, 1, 0, 0),
    )


def efficiency_table(eff: Efficiency) -> Table:
    """The readable subset of the efficiency columns, as a rich table."""
    t = _plain_table("Efficiency")
    for column, heading, _ in _SHOWN:
        if column == "variant":
            t.add_column(heading, overflow="fold", min_width=10)
        else:
            left = column == "status"
            t.add_column(heading, justify="left" if left else "right", no_wrap=True)
    labels = _labels(eff.table)
    for label, (_, row) in zip(labels, eff.table.iterrows(), strict=True):
        cells = [Text(label)]
        cells.append(Text(row["status"], style=_STATUS_STYLES.get(row["status"], "")))
        cells += [_cell(row[column], kind) for column, _, kind in _SHOWN[2:]]
        t.add_row(*cells)
    return t


def summary_table(summarised: pd.DataFrame) -> Table:
    """Per variant and configuration, the median of its seeds and their range."""
    t = _plain_table("Summary per variant (median \\[min-max] over seeds)")
    shown = [f for f in FIGURES if f[0] in ("pareto_size", "hv_ratio", "wall_s", "feasible")]
    several = summarised["config"].nunique() > 1
    for heading in ("variant", *(("config",) if several else ()), "runs"):
        t.add_column(heading, overflow="fold")
    for _, heading, _, _ in shown:
        t.add_column(heading, justify="right")
    for _, r in summarised.iterrows():
        cells = [str(r["variant"]), *((str(r["config"]),) if several else ()), str(r["runs"])]
        for column, _, kind, _ in shown:
            low, high = float(r[f"{column}_min"]), float(r[f"{column}_max"])
            cells.append(spread(float(r[column]), low, high, kind) or "-")
        cells = [Text(c) for c in cells]  # values, not markup
        t.add_row(*cells)
    return t


def comparison_table(compared: pd.DataFrame, configs: Sequence[str]) -> Table:
    """The configurations one under another per variant: medians, and ratios to the first's."""
    t = _plain_table(f"Configurations compared (medians; ratios to {configs[0]})")
    kinds = {c: (h, kind) for c, h, kind, _ in FIGURES}
    t.add_column("variant", overflow="fold")
    t.add_column("config", overflow="fold")
    for column in COMPARED:
        t.add_column(kinds[column][0], justify="right")
    for _, r in compared.iterrows():
        for k, config in enumerate(configs):
            cells = [Text(str(r["variant"]) if k == 0 else ""), Text(config)]
            for column in COMPARED:
                text = fmt(float(r[f"{config}: {column}"]), kinds[column][1]) or "-"
                ratio = float(r[f"{config}: {column} ratio"]) if k else math.nan
                cells.append(Text(text if math.isnan(ratio) else f"{text} ({ratio:.2f}x)"))
            t.add_row(*cells, end_section=k == len(configs) - 1)
    return t


def _default_out(results: Sequence[Path]) -> Path:
    """FOLDER/report for one folder (a sweep's output has room for it), else results/report."""
    return results[0] / REPORT if len(results) == 1 and results[0].is_dir() else DEFAULT_OUT


def report_command(args: argparse.Namespace, console: Console, errors: Console) -> int:
    """`kanoa report RESULTS... [--out DIR]`: exit 0 once a run was read; 2 (one line on stderr,
    nothing written) when no run could be read or the output folder may not be written (it
    must be absent, empty or an earlier report)."""
    results = [Path(p) for p in args.results]
    out = Path(args.out) if args.out else _default_out(results)
    check_output(out, REPORT_OUTPUT)  # before reading: a wrong --out costs nothing
    eff = efficiency(results)
    if not eff.runs:
        if len(eff.skipped) == 1:
            line = "{}: {}".format(*eff.skipped[0])
        else:
            line = "no readable run: " + "; ".join(f"{p}: {r}" for p, r in eff.skipped)
        errors.print(f"error: {line}", markup=False)
        return EXIT_BAD_INPUT
    console.print(efficiency_table(eff))
    summarised = summary(eff.table)
    console.print(summary_table(summarised))
    compared = comparison(summarised)
    if compared is not None:
        console.print(comparison_table(compared, list(dict.fromkeys(summarised["config"]))))
    for path, reason in eff.skipped:
        errors.print(f"skipped {path}: {reason}", markup=False)
    try:
        written = write_report(eff, out)
    except OSError as e:  # a full disk, say: the swap left nothing behind
        errors.print(f"error: {out}: cannot write the report ({e.strerror or e})", markup=False)
        return EXIT_BAD_INPUT
    console.print(
        f"{len(eff.runs)} {'run' if len(eff.runs) == 1 else 'runs'}, "
        f"{len(eff.skipped)} skipped; written to {out}: " + ", ".join(p.name for p in written),
        markup=False,
        highlight=False,
        soft_wrap=True,
    )
    return 0


__all__ = [
    "COLUMNS",
    "Efficiency",
    "efficiency",
    "efficiency_row",
    "efficiency_table",
    "pareto_figure",
    "quality_figure",
    "report_command",
    "scaling_figure",
    "status_label",
    "time_per_feasible_figure",
    "write_report",
]
