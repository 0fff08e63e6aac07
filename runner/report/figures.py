"""The report's figures as PNG bytes: time per feasible solution, scaling, fronts, and the
quality of fronts over search time."""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from runner.record import Run
from runner.report.compare import (
    axis_family,
    axis_values,
    variant_family,
)
from runner.report.table import FRONT_CAP, variant_from_name

# ---- figures


def row_labels(table: pd.DataFrame) -> list[str]:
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


def png_bytes(fig: Figure) -> bytes:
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
    ax.set_xticks(x, row_labels(table), rotation=45, ha="right", fontsize=8)
    present = [s for s in _STATUS_COLOURS if s in set(table["status"])]
    if present != ["ok"] and n:
        handles = [Patch(color=_STATUS_COLOURS[s], label=s) for s in present]
        ax.legend(handles=handles, fontsize=8, loc="best")
    ax.set_ylabel("search time per feasible solution (s)")
    ax.set_title("Time per feasible solution")
    ax.grid(axis="y", alpha=0.3)
    if n == 0:
        _no_data(ax, "runs")
    return png_bytes(fig)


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
    return png_bytes(fig)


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
    return png_bytes(fig)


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
            name = str(head.get("variant") or variant_from_name(run.path))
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
    return png_bytes(fig)
