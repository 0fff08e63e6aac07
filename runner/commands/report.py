"""`kanoa report`: the tables on the terminal, the files written to the output folder."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from rich.console import Console
from rich.table import Table
from rich.text import Text

from runner.arguments import EXIT_BAD_INPUT
from runner.files import check_output
from runner.files.sweep_folder import REPORT
from runner.report.compare import (
    COMPARED,
    FIGURES,
    comparison,
    fmt,
    spread,
    summary,
)
from runner.report.figures import row_labels
from runner.report.table import DEFAULT_OUT, REPORT_OUTPUT, Efficiency, efficiency
from runner.report.write import OPTIONAL_COLUMNS, SHOWN_COLUMNS, write_report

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


def _any(table: pd.DataFrame, column: str) -> bool:
    """Some run has a value (a gap of 0 says something; no point beyond the reference not)."""
    if column not in table:
        return False
    values = table[column]
    return bool(
        (values.fillna(0) > 0).any() if column == "beyond_reference" else values.notna().any()
    )


def efficiency_table(eff: Efficiency) -> Table:
    """The readable subset of the efficiency columns, as a rich table."""
    t = _plain_table("Efficiency")
    shown = SHOWN_COLUMNS + tuple(c for c in OPTIONAL_COLUMNS if _any(eff.table, c[0]))
    for column, heading, _ in shown:
        if column == "variant":
            t.add_column(heading, overflow="fold", min_width=10)
        else:
            left = column == "status"
            t.add_column(heading, justify="left" if left else "right", no_wrap=True)
    labels = row_labels(eff.table)
    for label, (_, row) in zip(labels, eff.table.iterrows(), strict=True):
        cells = [Text(label)]
        cells.append(Text(row["status"], style=_STATUS_STYLES.get(row["status"], "")))
        cells += [_cell(row[column], kind) for column, _, kind in shown[2:]]
        t.add_row(*cells)
    return t


def summary_table(summarised: pd.DataFrame) -> Table:
    """Per variant and configuration, the median of its seeds and their range."""
    t = _plain_table("Summary per variant (median \\[min-max] over seeds)")
    gaps = "travel_gap_max" in summarised and summarised["travel_gap_max"].notna().any()
    names = ("pareto_size", "hv_ratio", *(("travel_gap",) if gaps else ()), "wall_s", "feasible")
    shown = [f for f in FIGURES if f[0] in names]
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
