"""Running a sweep: every variant's full pipeline on worker processes, recorded into MCAP.

Each variant runs in a child process of its worker (so a crash, a Storm limit, a timeout or
running out of memory fails that variant only). The child streams its messages (problem,
distances, allocations, models, evaluations, generations, front, timings) through a queue to
the parent process, which writes one MCAP file per variant as they arrive; a file is complete
only once finished and renamed into place. A rerun into the same folder skips variants whose
finished file has the same parameters and code version, salvages interrupted files, and moves
every earlier recording it replaces into superseded/ (runner.files.sweep_folder): nothing recorded
is lost.
"""

from __future__ import annotations

from runner.execute.provenance import code_version
from runner.execute.schedule import (
    SweepRecorder,
    SweepSummary,
    connect_dask,
    local_dask_cluster,
    run_sweep,
)
from runner.execute.variant import Outcome, pipeline, run_isolated, usage_message

__all__ = [
    "Outcome",
    "SweepRecorder",
    "SweepSummary",
    "code_version",
    "connect_dask",
    "local_dask_cluster",
    "pipeline",
    "run_isolated",
    "run_sweep",
    "usage_message",
]
