"""The parent of a sweep: variants scheduled on joblib's workers (loky, or dask), their
messages recorded as they come, finished variants skipped on resume."""

from __future__ import annotations

import multiprocessing
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from runner.execute.provenance import code_version, run_message
from runner.execute.variant import Outcome, run_isolated
from runner.files.sweep_folder import check_sweep_folder, open_sweep_folder, supersede
from runner.record import (
    MessageError,
    Recorder,
    problem_message,
    resume_info,
    salvage,
)
from runner.sweep import Variant

BEST_KNOWN = Path("results") / "best-known"  # runner/files/best_known.py


class _NullRecorder:
    """Stands in for a Recorder when recording is off."""

    def write(self, topic: str, message: dict[str, Any]) -> None:
        pass

    def flush(self) -> None:
        pass

    def finish(self) -> None:
        return None

    def abort(self, reason: str, **kwargs: Any) -> None:
        return None


@dataclass
class _Open:
    recorder: Recorder
    evaluations: int = 0
    feasible: int = 0
    best: tuple[float, float, float] | None = None
    front: list[tuple[float, float, float]] | None = None  # once /front came


class SweepRecorder:
    """Owns one MCAP recorder per running variant (only the parent process writes)."""

    def __init__(
        self,
        folder: Path,
        sweep: str,
        version: str,
        on_progress: Callable[[str, _Open], None] | None = None,
        record: bool = True,
    ) -> None:
        self.record = record  # False: run everything, write nothing (to measure the overhead)
        self.folder = folder
        self.sweep = sweep
        self.version = version
        self.open: dict[str, _Open] = {}
        self.lock = threading.Lock()
        self.on_progress = on_progress
        self.cpu_seconds = 0.0  # what recording costs this process (start, write, finish)

    def path(self, variant: Variant) -> Path:
        return self.folder / f"{variant.name}.mcap"

    def done_before(self, variant: Variant) -> bool:
        if not self.record:
            return False
        info = resume_info(self.path(variant))
        return (
            info is not None
            and info.get("params") == dict(variant.params)
            and info.get("code_version") == self.version
        )

    def start(self, variant: Variant) -> None:
        t = time.thread_time()
        try:
            self._start(variant)
        finally:
            with self.lock:
                self.cpu_seconds += time.thread_time() - t

    def _start(self, variant: Variant) -> None:
        if not self.record:
            with self.lock:
                self.open[variant.name] = _Open(_NullRecorder())  # type: ignore[arg-type]
            return
        path = self.path(variant)
        salvage(path)  # an interrupted earlier run: keep what it recorded, clear the way
        # A finished recording of other parameters or code stays until this run ends (finish).
        rec = Recorder.create(path, allow_existing=True)
        rec.write("/run", run_message(self.sweep, variant, self.version))
        text = Path(variant.problem_file).read_bytes()
        rec.attach(Path(variant.problem_file).name, text, "text/plain")
        rec.write("/problem", problem_message(variant.problem, text))
        with self.lock:
            self.open[variant.name] = _Open(rec)

    def write(self, name: str, messages: Iterable[tuple[str, dict[str, Any]]]) -> None:
        t = time.thread_time()
        with self.lock:
            state = self.open[name]
            for topic, message in messages:
                state.recorder.write(topic, message)
                if topic == "/evaluation":
                    state.evaluations += 1
                    if message["feasible"]:
                        state.feasible += 1
                        o = message["objectives"]
                        v = (o["failure_probability"], o["idle"], o["travel"])
                        state.best = v if state.best is None else min(state.best, v)
                elif topic == "/front":
                    state.front = [
                        tuple(p["objectives"][k] for k in ("failure_probability", "idle", "travel"))
                        for p in message["points"]
                    ]
            self.cpu_seconds += time.thread_time() - t
        if self.on_progress:
            self.on_progress(name, state)

    def finish(self, outcome: Outcome) -> Path:
        t = time.thread_time()
        with self.lock:
            state = self.open.pop(outcome.variant)
        try:
            ok = outcome.status == "ok"
            if self.record:  # earlier attempts move aside now: a failed one keeps the finished
                supersede(self.folder, outcome.variant, keep_finished=not ok)
            if ok:
                return state.recorder.finish()
            return state.recorder.abort(
                outcome.reason or "failed", stage="run", kind="variant failed"
            )
        finally:
            with self.lock:
                self.cpu_seconds += time.thread_time() - t


@dataclass(frozen=True)
class SweepSummary:
    folder: Path
    outcomes: tuple[Outcome, ...]
    skipped: tuple[str, ...]
    seconds: float
    recording_seconds: float = 0.0  # CPU time this process spent writing the recordings


def run_sweep(
    variants: list[Variant],
    sweep_name: str,
    folder: Path,
    *,
    jobs: int = 2,
    force: bool = False,
    backend: str = "loky",
    scheduler: str | None = None,
    console: Any = None,
    record: bool = True,
    sweep_file: str | None = None,
    best_known: Path = BEST_KNOWN,
) -> SweepSummary:
    """Run every variant not already done; record each into FOLDER/<variant>.mcap. FOLDER must
    be absent, empty or an earlier output of this sweep (ProblemError otherwise)."""
    from joblib import Parallel, delayed, parallel_config

    from runner.execute.progress import SweepProgress

    start = time.perf_counter()
    if (
        record
    ):  # a folder of the sweep's own (see runner.files.sweep_folder), checked before any work
        folder = check_sweep_folder(folder, sweep_name)
    variants = [_with_best_known(v, best_known) for v in variants]
    # Reach the cluster before anything is written: a wrong address leaves nothing behind.
    dask_client = connect_dask(scheduler, jobs) if backend == "dask" else None
    if record:
        open_sweep_folder(folder, sweep_name, sweep_file)
    version = code_version()
    progress = SweepProgress(console, total=len(variants))
    recorder = SweepRecorder(
        folder, sweep_name, version, on_progress=progress.variant_update, record=record
    )
    by_name = {v.name: v for v in variants}
    todo = [v for v in variants if force or not recorder.done_before(v)]
    skipped = tuple(v.name for v in variants if v not in todo)
    progress.skipped(skipped)
    outcomes: list[Outcome] = []
    streamed = backend == "loky"
    manager = multiprocessing.Manager() if streamed else None
    sink = manager.Queue() if manager is not None else None
    finished: dict[str, threading.Event] = {v.name: threading.Event() for v in todo}
    stop = threading.Event()
    # a message the recorder refused (a bug of the pipeline: it broke its schema): the
    # variant fails saying so, and its later messages are dropped; the sweep goes on
    refused: dict[str, str] = {}

    def write(name: str, messages: Iterable[tuple[str, dict[str, Any]]]) -> None:
        if name in refused:
            return
        try:
            recorder.write(name, messages)
        except MessageError as e:
            refused[name] = f"the recording refused a message: {e}"

    def consume() -> None:
        while not stop.is_set():
            try:
                name, messages = sink.get(timeout=0.1)  # type: ignore[union-attr]
            except queue.Empty:
                continue
            except (EOFError, OSError, BrokenPipeError):
                return
            if name not in recorder.open:
                recorder.start(by_name[name])
                progress.variant_started(name)
            if messages is None:
                finished[name].set()
            else:
                write(name, messages)

    thread = threading.Thread(target=consume, daemon=True) if streamed else None
    client = None
    try:
        if thread:
            thread.start()
        config: dict[str, Any] = {"backend": backend}
        if backend == "dask":
            client = dask_client
        else:  # no more workers than variants: each worker process loads the whole pipeline
            config["n_jobs"] = min(jobs, max(len(todo), 1))
        with parallel_config(**config):
            run = Parallel(return_as="generator_unordered")(
                delayed(_run_one)(v, sink) for v in todo
            )
            for outcome in run:
                if streamed:
                    finished[outcome.variant].wait(timeout=60)
                if outcome.variant not in recorder.open:
                    recorder.start(by_name[outcome.variant])
                    progress.variant_started(outcome.variant)
                if outcome.messages:
                    write(outcome.variant, outcome.messages)
                if outcome.variant in refused and outcome.status == "ok":
                    outcome = replace(outcome, status="failed", reason=refused[outcome.variant])
                front = recorder.open[outcome.variant].front
                recorder.finish(outcome)
                if front is not None:
                    outcome = replace(outcome, front_points=len(front))
                if outcome.status == "ok" and front is not None:
                    _merge_best_known(by_name[outcome.variant], front)
                outcomes.append(outcome)
                progress.variant_done(outcome)
    finally:
        stop.set()
        if thread:
            thread.join(timeout=5)
        for name in list(recorder.open):  # interrupted: leave partial files to be salvaged
            recorder.open.pop(name).recorder.flush()
        if manager is not None:
            manager.shutdown()
        if client is not None:
            client.close()
        progress.close()
    return SweepSummary(
        folder, tuple(outcomes), skipped, time.perf_counter() - start, recorder.cpu_seconds
    )


def _with_best_known(variant: Variant, folder: Path) -> Variant:
    """A `reference: best-known` variant with its front file under `folder`, checked now: a
    file there that is not a best-known front is bad input, before any work."""
    if variant.reference not in ("best-known", "exact-or-best-known"):
        return variant
    from runner.files.best_known import front_path, read_best_known

    path = front_path(variant.problem, variant.semantics, folder)
    read_best_known(path)
    return replace(variant, best_known=str(path))


def _merge_best_known(variant: Variant, front: list[tuple[float, float, float]]) -> None:
    if variant.best_known and front:
        from runner.files.best_known import merge_front

        merge_front(Path(variant.best_known), front, variant.problem.name, variant.semantics)


def local_dask_cluster(jobs: int) -> Any:
    """A dask cluster on this machine: `jobs` worker processes of one thread each."""
    from dask.distributed import LocalCluster

    with _local_workers_environment():
        return LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True)


def _local_workers_environment() -> Any:
    import dask

    # dask's nanny gives its workers MALLOC_TRIM_THRESHOLD_, which also stops glibc adapting
    # its mmap threshold; the variants' processes are forks of the workers, and they should
    # run with the allocator they have under loky. They free their memory by exiting.
    return dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None})


def connect_dask(scheduler: str | None, jobs: int) -> Any:
    """A client of the scheduler at `scheduler`, or of a local cluster of `jobs` processes
    (closed with the client)."""
    from dask.distributed import Client

    from kanoa.model import ProblemError

    if not scheduler:
        with _local_workers_environment():
            return Client(processes=True, n_workers=jobs, threads_per_worker=1)
    try:
        return Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ProblemError(
            f"cannot reach the dask scheduler {scheduler}: {reason}", "--scheduler"
        ) from None


def _run_one(variant: Variant, sink: Any) -> Outcome:
    outcome = run_isolated(variant, sink)
    if sink is not None:
        sink.put((variant.name, None))  # all of this variant's messages are in the queue
    return outcome
