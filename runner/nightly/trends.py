"""The nightly trend plots: one per figure, each replaced whole (runner/nightly)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, no screen

import matplotlib.pyplot as plt
import pandas as pd

from runner.files import replacing
from runner.nightly.verdicts import FIGURES, Finding, by_date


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
    data = by_date(history[history["sweep"].isin(list(sweeps))])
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
