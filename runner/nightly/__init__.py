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

The parts: `verdicts` (the comparison, pure), `history` (the CSV file), `trends` (the plots)
and `command` (`python -m runner.nightly`)."""

from runner.nightly.command import build_parser, main, nightly
from runner.nightly.history import append_history, empty_history, read_history
from runner.nightly.trends import trend_plots
from runner.nightly.verdicts import (
    FIGURE_BY_NAME,
    FIGURES,
    HISTORY_COLUMNS,
    Figure,
    Finding,
    NightlyError,
    compare,
    history_rows,
    judge,
    one_per_variant,
    verdict,
)

__all__ = [
    "FIGURES",
    "FIGURE_BY_NAME",
    "HISTORY_COLUMNS",
    "Figure",
    "Finding",
    "NightlyError",
    "append_history",
    "build_parser",
    "compare",
    "empty_history",
    "history_rows",
    "judge",
    "main",
    "nightly",
    "one_per_variant",
    "read_history",
    "trend_plots",
    "verdict",
]
