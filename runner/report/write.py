"""The report's files: efficiency.csv, efficiency.md and a self-contained report.html."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from runner.files import OutputFolder
from runner.report.compare import (
    comparison,
    summary,
)
from runner.report.figures import (
    pareto_figure,
    quality_figure,
    row_labels,
    scaling_figure,
    time_per_feasible_figure,
)
from runner.report.html import comparison_html, page, runs_html, summary_html
from runner.report.replanning import replan_html, replan_table
from runner.report.table import FILES, MARKER, REPORT_OUTPUT, Efficiency

# ---- writing


def _for_display(table: pd.DataFrame) -> pd.DataFrame:
    """Missing values as None, which tabulate prints as an empty cell."""
    return table.astype(object).where(table.notna(), None)


def _markdown(eff: Efficiency, replanned: pd.DataFrame) -> str:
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
    if len(replanned):
        parts += ["## Replanning after events (failure of what is still to come, idle, travel)"]
        parts += ["", _for_display(replanned).to_markdown(index=False, floatfmt=".4g"), ""]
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
    "beyond_reference": ("beyond ref", ""),
    "failure_gap": ("fail gap", "ratio"),
    "idle_gap": ("idle gap", ""),
    "travel_gap": ("trav gap", "ratio"),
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
SHOWN_COLUMNS = _columns(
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
# shown in the terminal too when some run has them: the proven travel gap (search.bound) and
# the points beyond a reference (one that is not the exact front)
OPTIONAL_COLUMNS = _columns("travel_gap", "beyond_reference")


def _html(eff: Efficiency, figures: Sequence[tuple[str, bytes]], replanned: pd.DataFrame) -> str:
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
    if len(replanned):
        sections.append(
            (
                "Replanning after events (failure of what is still to come, idle, travel)",
                replan_html(replanned),
            )
        )
    return page(len(eff.table), eff.skipped, sections, figures)


def write_report(eff: Efficiency, out: Path) -> list[Path]:
    """Write FILES and the marker into the folder `out` (absent, empty or an earlier report:
    ProblemError otherwise); returns their paths. The report is written into a temporary folder
    beside `out` and swapped in whole, so a failure leaves no half-written report."""
    with OutputFolder(Path(out), REPORT_OUTPUT) as tmp:
        labels = row_labels(eff.table)
        figures = [
            ("Time per feasible solution", time_per_feasible_figure(eff.table)),
            ("Scaling with instances and robots", scaling_figure(eff.table)),
            ("Pareto fronts", pareto_figure(labels, eff.runs)),
            ("Front quality against search time", quality_figure(eff.runs)),
        ]
        eff.table.to_csv(tmp / "efficiency.csv", index=False)
        replanned = replan_table(eff.runs, list(eff.table["variant"].astype(str)))
        (tmp / "efficiency.md").write_text(_markdown(eff, replanned), encoding="utf-8")
        (tmp / "report.html").write_text(_html(eff, figures, replanned), encoding="utf-8")
        marker = {
            "kanoa": REPORT_OUTPUT.signature,
            "runs": [str(r.path) for r in eff.runs],
            "skipped": [{"path": p, "reason": r} for p, r in eff.skipped],
        }
        (tmp / MARKER).write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")
    return [Path(out) / name for name in FILES]
