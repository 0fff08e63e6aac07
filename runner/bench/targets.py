"""What every bench table shares: the project's folders, the targets a figure is checked
against, and the median of repeated runs."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the project
PROBLEMS = ROOT / "sweeps" / "problems"


class Targets:
    """The targets of one bench run: each figure is checked as it is added to a table."""

    def __init__(self) -> None:
        self.missed: list[str] = []

    def mark(self, name: str, met: bool) -> str:
        if not met:
            self.missed.append(name)
        return "met" if met else "MISSED"


def median_seconds(fn: Callable[[], object], runs: int = 5) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
