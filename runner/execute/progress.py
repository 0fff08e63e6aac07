"""Sweep progress: rich bars on a terminal (one for the sweep, one per running variant), a
plain log otherwise."""

from __future__ import annotations

import threading
import time
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


class SweepProgress:
    def __init__(self, console: Console | None, total: int) -> None:
        self.console = console or Console()
        self.live = self.console.is_terminal
        self.lock = threading.Lock()
        self.bars: dict[str, Any] = {}
        self.start = time.perf_counter()
        self.total = total
        self.done = 0
        self.progress: Progress | None = None
        if self.live:
            self.progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[status]}"),
                TimeElapsedColumn(),
                console=self.console,
                transient=True,
            )
            self.progress.start()
            self.sweep = self.progress.add_task("[bold]sweep", total=total, status="")

    def log(self, text: str) -> None:
        elapsed = time.perf_counter() - self.start
        self.console.print(f"[{elapsed:7.1f} s] {text}", markup=False, highlight=False)

    def skipped(self, names: tuple[str, ...]) -> None:
        for name in names:
            self._advance()
            self.log(f"{name}: skipped (recorded before with the same parameters and code)")

    def variant_started(self, name: str) -> None:
        with self.lock:
            if self.progress is not None:
                self.bars[name] = self.progress.add_task(f"  {name}", total=None, status="")
            else:
                self.log(f"{name}: started")

    def variant_update(self, name: str, state: Any) -> None:
        best = (
            ""
            if state.best is None
            else (f" best {state.best[0]:.4f}/{state.best[1]:g}/{state.best[2]:g}")
        )
        status = f"{state.evaluations} evaluated, {state.feasible} feasible{best}"
        with self.lock:
            if self.progress is not None and name in self.bars:
                self.progress.update(self.bars[name], status=status)

    def variant_done(self, outcome: Any) -> None:
        with self.lock:
            if self.progress is not None and outcome.variant in self.bars:
                self.progress.remove_task(self.bars.pop(outcome.variant))
        self._advance()
        why = f" ({outcome.reason})" if outcome.reason else ""
        self.log(f"{outcome.variant}: {outcome.status}{why} in {outcome.seconds:.1f} s")

    def _advance(self) -> None:
        self.done += 1
        if self.progress is not None:
            self.progress.update(self.sweep, completed=self.done)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
