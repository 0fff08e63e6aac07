"""One variant in a process of its own: the pipeline, its messages, its memory and time
limits, and how it ended."""

from __future__ import annotations

import gc
import multiprocessing
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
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

CERTIFIED_SECONDS = 300.0  # `reference: certified` without a search time limit
Emit = Callable[[str, dict[str, Any]], None]  # a message of the variant: topic, body
Emitter = Callable[[Any], None]  # what the search reports (a candidate, a generation) goes to


def pipeline(variant: Variant, emit: Emit) -> None:
    """Distances, search, plans of the front; every step reported through `emit`."""
    from kanoa.candidacy import unmeetable
    from kanoa.evaluate import evaluate
    from kanoa.instances import expand_mission
    from kanoa.quality import Point, quality
    from kanoa.search import search
    from kanoa.semantics import check_supported, semantics_named
    from kanoa.world import distances, needed_pairs

    problem = variant.problem
    semantics = semantics_named(variant.semantics)
    check_supported(problem, semantics)
    start = time.perf_counter()
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    missed = unmeetable(problem, mission, table, windows_only=True)
    if missed is not None:
        raise missed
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
    if variant.reference == "certified":  # the exact strategy's front first
        from kanoa.search import exact_search

        t = time.perf_counter()
        limit = variant.settings.time_limit or CERTIFIED_SECONDS
        exact = exact_search(
            problem, mission, table, semantics, replace(variant.settings, time_limit=limit)
        )
        reference = [c.vector for c in exact.front if c.vector is not None]
        complete = bool(exact.certificate and exact.certificate["complete"])
        used = "certified" if complete else "certified (incomplete)"
        emit("/timing", {"stage": "reference", "seconds": time.perf_counter() - t})
    if used == "best-known":  # what earlier runs found, if any
        from runner.best_known import read_best_known

        known = read_best_known(Path(variant.best_known or ""))
        reference = known[0] if known else None
    elif variant.reference not in (None, "exact", "exact-or-best-known", "certified"):
        from runner.front_file import read_front

        reference = read_front(variant.reference)
    t = time.perf_counter()
    settings = replace(variant.settings, jobs=1)  # the sweep's workers are the parallelism

    def searched(problem: Any, mission: Any, candidate: Emitter, generation: Emitter) -> Any:
        return search(
            problem,
            mission,
            table,
            semantics,
            settings,
            on_candidate=candidate,
            on_generation=generation,
        )

    result = searched(problem, mission, on_candidate, on_generation)
    emit("/timing", {"stage": "search", "seconds": time.perf_counter() - t})
    relax = variant.params["search"].get("relax")
    if relax and not result.front and not result.interrupted:
        # No plan met the constraints: the least relaxation (kanoa/relax.py), recorded, then
        # the relaxed problem searched; its candidates and generations follow the first ones'.
        from kanoa.exhaustive import DEFAULT_MAX_CANDIDATES
        from kanoa.relax import relax as relax_problem
        from kanoa.search import front_finder

        t = time.perf_counter()
        finder = front_finder(table, semantics, settings, DEFAULT_MAX_CANDIDATES)
        relaxation = relax_problem(problem, finder, drop_critical=relax == "drop-critical")
        problem, mission = relaxation.problem, expand_mission(relaxation.problem)
        emit("/relaxation", relaxation_message(relaxation))
        emit("/timing", {"stage": "relaxation", "seconds": time.perf_counter() - t})
        reference, used = None, None  # the original problem's reference fits it no longer
        shift = (len(result.archive), len(result.generations))

        def shifted(c: Any) -> None:
            on_candidate(replace(c, index=c.index + shift[0], generation=c.generation + shift[1]))

        def shifted_generation(stats: Any) -> None:
            on_generation(
                replace(
                    stats,
                    generation=stats.generation + shift[1],
                    evaluations=stats.evaluations + shift[0],
                )
            )

        t = time.perf_counter()
        result = searched(problem, mission, shifted, shifted_generation)
        emit("/timing", {"stage": "relaxed search", "seconds": time.perf_counter() - t})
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
    gaps = None
    if variant.params["search"].get("bound") and found:  # kanoa solve --bound: proven gaps
        from kanoa.bounds import front_gaps

        proof_start = time.perf_counter()
        proven = front_gaps(
            problem, mission, table, semantics, result.front, variant.params["search"]["bound"]
        )
        gaps = None if proven is None else {k: g.to_json() for k, g in proven.items()}
        emit("/timing", {"stage": "bound", "seconds": time.perf_counter() - proof_start})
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
            **({"gaps": gaps} if gaps is not None else {}),
            **(
                {"certificate": {k: v for k, v in result.certificate.items() if v is not None}}
                if result.certificate
                else {}
            ),
        ),
    )
    emit("/timing", {"stage": "plans", "seconds": time.perf_counter() - t})
    if "events" in variant.params:  # the plan of one front point meets events: replanned
        from runner.execute.replanning import replan_message

        t = time.perf_counter()
        emit(
            "/replan",
            replan_message(
                variant.params["events"], problem, mission, table, plans, settings, relax
            ),
        )
        emit("/timing", {"stage": "replan", "seconds": time.perf_counter() - t})
    emit("/timing", {"stage": "total", "seconds": time.perf_counter() - start})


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
