"""Running a sweep: every variant's full pipeline on worker processes, recorded into MCAP.

Each variant runs in a child process of its worker (so a crash, a Storm limit, a timeout or
running out of memory fails that variant only). The child streams its messages (problem,
distances, allocations, models, evaluations, generations, front, timings) through a queue to
the parent process, which writes one MCAP file per variant as they arrive; a file is complete
only once finished and renamed into place. A rerun into the same folder skips variants whose
finished file has the same parameters and code version, salvages interrupted files, and moves
every earlier recording it replaces into superseded/ (runner.sweep_folder): nothing recorded
is lost.
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import multiprocessing
import platform
import queue
import resource
import socket
import subprocess
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Any

from runner.record import (
    Recorder,
    allocation_message,
    distances_message,
    evaluation_message,
    front_message,
    generation_message,
    model_message,
    problem_message,
    resume_info,
    salvage,
)
from runner.sweep import Variant, process_address_space_mb
from runner.sweep_folder import check_sweep_folder, open_sweep_folder, supersede

ROOT = Path(__file__).resolve().parent.parent
BEST_KNOWN = Path("results") / "best-known"  # runner/best_known.py
PACKAGES = ("kanoa", "stormpy", "ompl", "pymoo", "mcap", "joblib", "numpy", "lark")

Emit = Callable[[str, dict[str, Any]], None]


# What makes a recording: the pipeline, and the runner code that expands, runs and writes it.
# Readers of recordings (report, replay, nightly) and the command line are left out, so that
# changing them does not make a resumed sweep redo every variant.
_RECORDING_SOURCES = (
    "kanoa/*.py",
    "kanoa/*.lark",
    "runner/execute.py",
    "runner/record/*.py",
    "runner/sweep/*.py",
)


def code_version() -> str:
    """A hash of the source that makes recordings: a rerun redoes variants once it changed."""
    h = hashlib.sha256()
    for pattern in _RECORDING_SOURCES:
        for path in sorted(ROOT.glob(pattern)):
            h.update(path.relative_to(ROOT).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[name] = metadata.version(name)
    return out


def run_message(sweep: str, variant: Variant, version: str) -> dict[str, Any]:
    return {
        "sweep": sweep,
        "variant": variant.name,
        "params": dict(variant.params),
        "seed": variant.seed,
        "versions": versions(),
        "git_commit": git_commit(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "code_version": version,
    }


# ---- the pipeline of one variant (in the child process)


def pipeline(variant: Variant, emit: Emit) -> None:
    """Distances, search, plans of the front; every step reported through `emit`."""
    from kanoa.evaluate import evaluate
    from kanoa.instances import expand_mission
    from kanoa.quality import Point, quality
    from kanoa.search import search
    from kanoa.semantics import semantics_named
    from kanoa.world import distances, needed_pairs

    problem = variant.problem
    semantics = semantics_named(variant.semantics)
    start = time.perf_counter()
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    emit("/distances", distances_message(table))
    emit("/timing", {"stage": "distances", "seconds": time.perf_counter() - start})
    models: set[str] = set()
    allocations: dict[Any, int] = {}

    def on_candidate(c: Any) -> None:
        if c.allocation not in allocations:
            allocations[c.allocation] = len(allocations)
            clusters = [cl.cluster for cl in c.evaluation.clusters] if c.evaluation else []
            emit(
                "/allocation", allocation_message(allocations[c.allocation], c.allocation, clusters)
            )
        if c.evaluation is not None:
            for cl in c.evaluation.clusters:
                if cl.model_hash not in models:
                    models.add(cl.model_hash)
                    emit("/model", model_message(cl))
        emit("/evaluation", evaluation_message(c))

    def on_generation(stats: Any) -> None:
        judged = quality(list(stats.front), reference).to_json() if reference else None
        emit("/generation", generation_message(stats, judged))

    reference: list[Point] | None = None
    used = variant.reference  # the kind of reference the result is scored against
    if variant.reference in ("exact", "exact-or-best-known"):  # enumerated before the search
        from kanoa.exhaustive import TooManyCandidates, exact_front

        t = time.perf_counter()
        try:
            exact = exact_front(
                problem, mission, table, semantics, builder=variant.settings.builder
            )
            reference, used = [p.vector for p in exact.points], "exact"
        except TooManyCandidates:
            if variant.reference == "exact":
                raise
            used = "best-known"
        emit("/timing", {"stage": "reference", "seconds": time.perf_counter() - t})
    if used == "best-known":  # what earlier runs found, if any
        from runner.best_known import read_best_known

        known = read_best_known(Path(variant.best_known or ""))
        reference = known[0] if known else None
    elif variant.reference not in (None, "exact", "exact-or-best-known"):
        from runner.front_file import read_front

        reference = read_front(variant.reference)
    t = time.perf_counter()
    settings = replace(variant.settings, jobs=1)  # the sweep's workers are the parallelism
    result = search(
        problem,
        mission,
        table,
        semantics,
        settings,
        on_candidate=on_candidate,
        on_generation=on_generation,
    )
    emit("/timing", {"stage": "search", "seconds": time.perf_counter() - t})
    t = time.perf_counter()
    plans = [
        evaluate(
            problem,
            mission,
            table,
            c.allocation,
            c.orders,
            semantics,
            plan=True,
            builder=settings.builder,
        ).plan
        for c in result.front
    ]
    judged = None
    found = [c.vector for c in result.front if c.vector is not None]
    if used == "best-known":  # this run's front counts as known too
        reference = [*(reference or []), *found]
    if reference:
        judged = {**quality(found, reference).to_json(), "reference": used}
    emit(
        "/front",
        front_message(
            result.front,
            plans,
            result.hypervolume,
            result.reference_point,
            evaluations=len(result.archive),
            interrupted=result.interrupted,
            quality=judged,
            parts=[{"robots": r, "instances": i} for r, i in result.parts],
            recombined=result.recombined,
        ),
    )
    emit("/timing", {"stage": "plans", "seconds": time.perf_counter() - t})
    emit("/timing", {"stage": "total", "seconds": time.perf_counter() - start})


def _child(variant: Variant, conn: Any, reader: Any) -> None:
    # The pipe's reading end came along with the fork: closed, so that a worker that dies
    # leaves this process a broken pipe (it stops at its next message) rather than a pipe it
    # can fill and then wait on forever, holding the sweep's stdout open.
    reader.close()
    # Everything the worker had is the worker's: moved out of the collector's reach, so that
    # collections here never walk (and copy on write) the worker's heap. A dask worker's is
    # half as large again as loky's and grows with each task it has run.
    gc.freeze()
    if variant.memory_limit_mb:
        # load_sweep refused limits below the parent's address space; a worker may have grown
        # since, and a limit already exceeded would only fail in some allocation later.
        used = process_address_space_mb()
        if used >= variant.memory_limit_mb:
            conn.send(
                (
                    "failed",
                    f"memory limit of {variant.memory_limit_mb} MiB cannot be applied: the "
                    f"variant's process already has {used} MiB of address space",
                )
            )
            conn.close()
            return
        limit = variant.memory_limit_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    batch: list[tuple[str, dict[str, Any]]] = []
    last = time.monotonic()

    def emit(topic: str, message: dict[str, Any]) -> None:
        nonlocal last
        batch.append((topic, message))
        if len(batch) >= 200 or time.monotonic() - last > 0.5 or topic == "/front":
            conn.send(("messages", list(batch)))
            batch.clear()
            last = time.monotonic()

    try:
        pipeline(variant, emit)
        from kanoa.check import stop_model_checker

        stop_model_checker()  # reaped, so its CPU time and memory count in the usage
        usage = usage_message()
        emit("/usage", usage)
        conn.send(("messages", batch))
        conn.send(("done", usage["cpu_seconds"]))
    except (BrokenPipeError, EOFError):  # the sweep is gone (stopped): nobody to tell
        raise SystemExit(1) from None
    except MemoryError:
        conn.send(("messages", batch))
        conn.send(("failed", "out of memory (memory limit reached)"))
    except BaseException as e:  # report any crash of the pipeline as this variant's failure
        conn.send(("messages", batch))
        detail = traceback.format_exc(limit=3).strip().splitlines()[-1]
        conn.send(("failed", f"{type(e).__name__}: {e}".splitlines()[0] or detail))
    finally:
        conn.close()


def usage_message() -> dict[str, float]:
    """CPU time and peak memory of this (forked, so freshly counted) process and the model
    checkers it ran. The peak is the larger of the two: they do not run at the same time."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {
        "cpu_seconds": own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime,
        "peak_memory_mb": max(own.ru_maxrss, children.ru_maxrss) / 1024,  # ru_maxrss is in KiB
    }


@dataclass(frozen=True)
class Outcome:
    variant: str
    status: str  # "ok", "failed" or "skipped"
    reason: str | None = None
    seconds: float = 0.0
    cpu_seconds: float | None = None  # of the variant's process, when it finished
    messages: tuple[tuple[str, dict[str, Any]], ...] = ()  # when not streamed
    front_points: int | None = None  # the front's size, once recorded


def run_isolated(variant: Variant, sink: Any = None) -> Outcome:
    """Run one variant in a child process with its memory and time limits. Messages go to
    `sink` (a queue shared with the parent) as they come, or back in the outcome."""
    start = time.perf_counter()
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(variant, child, parent), daemon=True)
    # dask's worker processes are daemonic, and multiprocessing refuses children of daemons;
    # the variant's process is killed and reaped below, so lift that guard for the start.
    current = multiprocessing.current_process()
    was_daemon = current._config.get("daemon")  # type: ignore[attr-defined]
    current._config["daemon"] = False  # type: ignore[attr-defined]
    try:
        proc.start()
    finally:
        current._config["daemon"] = was_daemon  # type: ignore[attr-defined]
    child.close()
    kept: list[tuple[str, dict[str, Any]]] = []
    status, reason, cpu = "failed", None, None
    deadline = None if variant.time_limit is None else start + variant.time_limit
    try:
        while True:
            wait = None if deadline is None else max(deadline - time.perf_counter(), 0)
            if not parent.poll(wait):
                reason = f"time limit of {variant.time_limit:g} s reached"
                break
            try:
                kind, payload = parent.recv()
            except EOFError:
                reason = f"the variant's process died (exit {proc.exitcode})"
                proc.join(timeout=1)
                if proc.exitcode is not None and proc.exitcode < 0:
                    reason = f"the variant's process was killed (signal {-proc.exitcode})"
                break
            if kind == "messages":
                if sink is not None:
                    sink.put((variant.name, payload))
                else:
                    kept.extend(payload)
            elif kind == "done":
                status, cpu = "ok", payload
                break
            else:
                reason = payload
                break
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
    return Outcome(variant.name, status, reason, time.perf_counter() - start, cpu, tuple(kept))


# ---- the parent: recording, resume, scheduling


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

    from runner.progress import SweepProgress

    start = time.perf_counter()
    if record:  # a folder of the sweep's own (see runner.sweep_folder), checked before any work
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
                recorder.write(name, messages)

    thread = threading.Thread(target=consume, daemon=True) if streamed else None
    client = None
    try:
        if thread:
            thread.start()
        config: dict[str, Any] = {"backend": backend}
        if backend == "dask":
            client = dask_client
        else:
            config["n_jobs"] = jobs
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
                    recorder.write(outcome.variant, outcome.messages)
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
    from runner.best_known import front_path, read_best_known

    path = front_path(variant.problem, variant.semantics, folder)
    read_best_known(path)
    return replace(variant, best_known=str(path))


def _merge_best_known(variant: Variant, front: list[tuple[float, float, float]]) -> None:
    if variant.best_known and front:
        from runner.best_known import merge_front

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

    from kanoa.problem import ProblemError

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
