"""`make bench`: measured figures of the pipeline stages, printed as tables.

Long measurements live here, not in the tests. Each figure is the median of a few runs. A figure
with a target (from the issues) is marked met or MISSED, and `make bench` exits 1 if any is missed.
The tables: `models` (cluster models), `search` (the hospital and its copies), `sweeps` and
`backends` (the runner on sweeps/paper.yaml), `scale` (growing missions); `run` prints them.
"""

from __future__ import annotations

# `main` (runner.bench.run) is not imported here: it loads every stage, and a test process that
# only wants a synthetic model would pay for all of them.
from runner.bench.models import synthetic_cluster
from runner.bench.targets import Targets

__all__ = [
    "Targets",
    "synthetic_cluster",
]
