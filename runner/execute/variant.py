"""One variant in a process of its own: the pipeline, its messages, its memory and time
limits, and how it ended."""

from __future__ import annotations

import gc
import multiprocessing
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from runner.record import (
    allocation_message,
    distances_message,
    evaluation_message,
    front_message,
    generation_message,
    model_message,
    relaxation_message,
)
from runner.sweep import Variant, process_address_space_mb

Emit = Callable[[str, dict[str, Any]], None]  # a message of the variant: topic, body


def pipeline(variant: Variant, emit: Emit) -> None:
    """The variant's solve (kanoa.solve, as `kanoa solve` runs it), every step reported
    through `emit`."""
    from kanoa.pipeline import Hooks, solve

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

    def on_generation(stats: Any, judged: Any) -> None:
        emit("/generation", generation_message(stats, None if judged is None else judged.to_json()))

    start = time.perf_counter()
    hooks = Hooks(
        distances=lambda table: emit("/distances", distances_message(table)),
        candidate=on_candidate,
        generation=on_generation,
        relaxation=lambda relaxation: emit("/relaxation", relaxation_message(relaxation)),
        stage=lambda stage, seconds: emit("/timing", {"stage": stage, "seconds": seconds}),
    )
    solution = solve(variant.problem, variant.solve_settings, hooks, _given_reference(variant))
    if solution.no_allocation is not None:
        raise solution.no_allocation
    result = solution.result
    plans = [ev.plan for ev in solution.evaluations]
    judged = (
        None
        if solution.quality is None
        else {**solution.quality.to_json(), "reference": solution.reference}
    )
    gaps = solution.gaps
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
            **({"gaps": {k: g.to_json() for k, g in gaps.items()}} if gaps is not None else {}),
            **(
                {"certificate": {k: v for k, v in result.certificate.items() if v is not None}}
                if result.certificate
                else {}
            ),
        ),
    )
    if "events" in variant.params:  # the plan of one front point meets events: replanned
        from runner.execute.replanning import replan_message

        t = time.perf_counter()
        emit(
            "/replan",
            replan_message(
                variant.params["events"],
                solution.problem,
                solution.mission,
                solution.distances,
                plans,
                variant.solve_settings.search,
                variant.solve_settings.relax,
            ),
        )
        emit("/timing", {"stage": "replan", "seconds": time.perf_counter() - t})
    emit("/timing", {"stage": "total", "seconds": time.perf_counter() - start})


def _given_reference(variant: Variant) -> Any:
    """The reference points the runner reads: the best known of earlier runs (for
    `best-known`, and `exact-or-best-known` where the enumeration does not apply), or a
    front file's."""
    if variant.reference in ("best-known", "exact-or-best-known"):
        from runner.files.best_known import read_best_known

        known = read_best_known(Path(variant.best_known or ""))
        return known[0] if known else None
    if variant.reference not in (None, "exact", "certified"):
        from runner.files.fronts import read_front

        return read_front(variant.reference)
    return None


def variant_process(variant: Variant, conn: Any, reader: Any) -> None:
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
        from kanoa.mdp import stop_model_checker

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
        conn.send(("failed", f"{type(e).__name__}: {e}".splitlines()[0]))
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
    proc = ctx.Process(target=variant_process, args=(variant, child, parent), daemon=True)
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
    deadline = None if variant.process_seconds is None else start + variant.process_seconds
    try:
        while True:
            wait = None if deadline is None else max(deadline - time.perf_counter(), 0)
            if not parent.poll(wait):
                reason = f"time limit of {variant.process_seconds:g} s reached"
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
