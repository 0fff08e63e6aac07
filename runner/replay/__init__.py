"""`kanoa replay FILE`: check a logged run against the code as it is now.

Two checks, each a list of `Difference`s (what, where, logged value, value now):

- re-check: every logged /model text is checked again with Storm under the search's limits and
  compared with the logged status, sizes and values; its hash is recomputed from the text.
- re-run: the variant is rebuilt from the file (problem from /problem, parameters and seed from
  /run) and its pipeline run again in this process; every /evaluation is compared by index,
  the set of /model hashes and the /front points too. A file that was not finished (aborted or
  recovered) holds a prefix of the run: the re-run stops once it has made the logged
  evaluations, and only that prefix is compared.

Other modes: `--list` (the run's events as tables), `--model HASH --extract DIR` (a model and
its properties as files for the Storm command line) and `--plan N` (a front point's plan as a
Gantt chart). Bad input (a missing, foreign or truncated file, an MCAP file that is not a
kanoa recording, a bad argument, an output it must not or cannot write) is one line on stderr
and exit 2, with nothing written; a difference exits 1. No mode overwrites a file it did not
write: --extract leaves files of the same content as they are and refuses others, --plan draws
over a chart only when an earlier --plan drew it (marked in the PNG's text metadata).
"""

from __future__ import annotations

from runner.replay.compare import (
    Difference,
    ReplayError,
    ReplayReport,
    Rerun,
    compare_fronts,
    compare_rerun,
    recheck_model,
    recheck_models,
    replay,
    replayable,
    rerun,
    variant_of,
)
from runner.replay.show import (
    PLAN_SOFTWARE,
    Extracted,
    check_plan_out,
    draw_plan,
    drawn_by_replay,
    event_tables,
    extract_model,
    find_model,
    front_plan,
    joint_instances,
    plan_table,
)

__all__ = [
    "PLAN_SOFTWARE",
    "Difference",
    "Extracted",
    "ReplayError",
    "ReplayReport",
    "Rerun",
    "check_plan_out",
    "compare_fronts",
    "compare_rerun",
    "draw_plan",
    "drawn_by_replay",
    "event_tables",
    "extract_model",
    "find_model",
    "front_plan",
    "joint_instances",
    "plan_table",
    "recheck_model",
    "recheck_models",
    "replay",
    "replayable",
    "rerun",
    "variant_of",
]
