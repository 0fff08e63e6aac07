"""`kanoa report RESULTS...`: one efficiency row per recorded variant (an MCAP file of a sweep),
written as ``efficiency.csv``, ``efficiency.md`` and a self-contained ``report.html`` with plots.

The figures follow the KANOA paper's efficiency evaluation: time per feasible solution per
variant, scaling of wall time and model size with instances and robots, and the Pareto fronts.
``runner/nightly/`` reads the CSV's columns (``COLUMNS``): keep their names stable.

The parts: `table` (rows from recordings), `compare` (summaries per variant and comparisons
of configurations), `figures`, `html` (the page's tables, sortable and filterable), `write`
(the files); `kanoa report` itself, with the terminal's tables, is runner/commands/report.py.
"""

from __future__ import annotations

from runner.report.table import COLUMNS, Efficiency, efficiency, efficiency_row, status_label
from runner.report.write import write_report

__all__ = [
    "COLUMNS",
    "Efficiency",
    "efficiency",
    "efficiency_row",
    "status_label",
    "write_report",
]
