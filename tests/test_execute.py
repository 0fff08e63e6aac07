"""Running sweeps: MCAP files, resume, crashes, determinism, the dask backend."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import psutil
import pytest
from conftest import sweep

from runner.record import read_run, validate_run

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "sweeps" / "smoke.yaml"


def vectors(folder: Path) -> dict[str, tuple]:
    """Per variant: every objective vector in order, and the model hashes."""
    out = {}
    for path in sorted(folder.glob("*.mcap")):
        if path.name.endswith((".failed.mcap", ".recovered.mcap")):
            continue
        run = read_run(path)
        evals = tuple(
            None if e["objectives"] is None else tuple(e["objectives"].values())
            for e in run["/evaluation"]
        )
        hashes = tuple(sorted(m["hash"] for m in run["/model"]))
        out[path.stem] = (evals, hashes)
    return out


def test_smoke_sweep_records_valid_files_and_resumes(tmp_path) -> None:
    done = sweep(str(SMOKE), "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    files = sorted(tmp_path.glob("*.mcap"))
    assert len(files) == 4
    for path in files:
        assert validate_run(path) == [], path
        run = read_run(path)
        assert run.status == "finished"
        counts = run.counts()
        for topic in ("/run", "/problem", "/distances", "/front", "/usage"):
            assert counts.get(topic) == 1, (path.name, topic)
        # no reference front in the smoke sweep: four stages, then the total
        assert [m["stage"] for m in run["/timing"]] == ["distances", "search", "plans", "total"]
        last = run["/generation"][-1]
        assert counts["/generation"] == last["generation"]  # one per generation, numbered
        assert counts["/evaluation"] == last["evaluations"]  # one per candidate evaluated
        # one /model per distinct cluster model the evaluations used (the cache answers the
        # others): no model missing, none recorded twice
        used = {h for e in run["/evaluation"] for h in e["models"]}
        assert sorted(m["hash"] for m in run["/model"]) == sorted(used)
        assert run.attachments  # the problem file
    assert not list(tmp_path.glob("*.partial"))
    again = sweep(str(SMOKE), "--out", str(tmp_path))
    assert again.returncode == 0 and "0 run, 4 skipped" in again.stdout


@pytest.mark.slow
def test_same_seeds_same_vectors_and_models(tmp_path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert sweep(str(SMOKE), "--out", str(a)).returncode == 0
    assert sweep(str(SMOKE), "--out", str(b), "--jobs", "1").returncode == 0
    assert vectors(a) == vectors(b)


@pytest.mark.slow
def test_dask_backend_gives_the_same_vectors(tmp_path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    a, b, c = tmp_path / "loky", tmp_path / "dask", tmp_path / "cluster"
    assert sweep(str(SMOKE), "--out", str(a)).returncode == 0
    done = sweep(str(SMOKE), "--out", str(b), "--backend", "dask")
    assert done.returncode == 0, done.stderr
    assert vectors(a) == vectors(b)
    # a cluster started on its own, reached by its scheduler's address as a user would
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        done = sweep(
            str(SMOKE),
            "--out",
            str(c),
            "--backend",
            "dask",
            "--scheduler",
            cluster.scheduler_address,
        )
    assert done.returncode == 0, done.stderr
    assert vectors(a) == vectors(c)


def _variant_children(proc: psutil.Process) -> list[psutil.Process]:
    """The variant processes: children of the sweep's worker processes."""
    out = []
    for child in proc.children(recursive=True):
        try:
            if (
                child.parent() is not None
                and child.parent().pid != proc.pid
                and child.parent().parent() is not None
                and child.parent().parent().pid == proc.pid
            ):
                out.append(child)
        except psutil.NoSuchProcess:
            continue
    return out


def _start(folder: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "runner.cli", "sweep", str(SMOKE), "--out", str(folder), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )


def _wait_for(predicate, timeout: float = 60) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
def test_a_killed_variant_is_marked_and_the_rest_complete(tmp_path) -> None:
    proc = _start(tmp_path)
    parent = psutil.Process(proc.pid)
    assert _wait_for(lambda: bool(_variant_children(parent)))
    victim = _variant_children(parent)[0]
    victim.send_signal(signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stderr  # a variant failed
    assert "failed" in stdout and "killed (signal 9)" in stdout
    failed = list(tmp_path.glob("*.failed.mcap"))
    assert len(failed) == 1
    assert read_run(failed[0])["/error"]
    finished = [p for p in tmp_path.glob("*.mcap") if not p.name.endswith(".failed.mcap")]
    assert len(finished) == 3 and all(validate_run(p) == [] for p in finished)
    failed_bytes = failed[0].read_bytes()
    rerun = sweep(str(SMOKE), "--out", str(tmp_path))
    assert rerun.returncode == 0 and "1 run, 3 skipped" in rerun.stdout
    # the failed attempt is kept, superseded by the finished one
    assert (tmp_path / "superseded" / failed[0].name).read_bytes() == failed_bytes
    assert len(list(tmp_path.glob("*.mcap"))) == 4 and not list(tmp_path.glob("*.failed.mcap"))


@pytest.mark.slow
def test_a_killed_sweep_resumes_with_only_what_is_missing(tmp_path) -> None:
    proc = _start(tmp_path, "--jobs", "1")
    # a small variant's messages may all arrive at once, so a partial file need not be seen
    assert _wait_for(lambda: any(tmp_path.glob("*.mcap")))
    parent = psutil.Process(proc.pid)
    for _ in range(3):  # a worker may fork its next variant while the first round kills
        for child in parent.children(recursive=True):
            with contextlib.suppress(psutil.NoSuchProcess):
                child.kill()
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    complete = {p.name for p in tmp_path.glob("*.mcap")}
    assert complete and len(complete) < 4
    rerun = sweep(str(SMOKE), "--out", str(tmp_path))
    assert rerun.returncode == 0, rerun.stderr
    assert f"{4 - len(complete)} run, {len(complete)} skipped" in rerun.stdout
    assert len([p for p in tmp_path.glob("*.mcap") if p.name.count(".") == 1]) == 4
    # what the killed run left is kept under superseded/, recovered where it could be
    assert not list(tmp_path.glob("*.partial*")) and not list(tmp_path.glob("*.recovered.mcap"))
    for recovered in (tmp_path / "superseded").glob("*.recovered.mcap"):
        assert validate_run(recovered) == []


@pytest.mark.slow
def test_only_runs_the_variants_it_names_and_dry_run_shows_them(tmp_path) -> None:
    """`--only` selects by glob on the variant's name, with its seed or without; the dry run
    lists what it selects, a real run records just those, and a pattern that matches nothing
    is one line naming it, before any work."""
    shown = sweep(str(SMOKE), "--dry-run", "--only", "wings-*", "--only", "cleaner-s1")
    assert shown.returncode == 0, shown.stderr
    assert "2 variants" in shown.stdout
    assert "wings-tasks2-robots2-s1" in shown.stdout and "cleaner-s1" in shown.stdout
    assert "movers-s1" not in shown.stdout and "warehouse-s1" not in shown.stdout
    done = sweep(str(SMOKE), "--only", "cleaner", "--out", str(tmp_path / "one"))
    assert done.returncode == 0, done.stderr
    assert [p.name.split("-")[0] for p in (tmp_path / "one").glob("*.mcap")] == ["cleaner"]
    assert "1 run, 0 skipped, 0 failed" in done.stdout
    assert f"report: kanoa report {(tmp_path / 'one').resolve()}" in done.stdout
    made = sweep(str(SMOKE), "--only", "cleaner", "--out", str(tmp_path / "one"), under_make=True)
    assert f"report: make report RESULTS={(tmp_path / 'one').resolve()}" in made.stdout
    dry = subprocess.run(
        ["make", "-n", "sweep", "SWEEP=smoke.yaml", "ONLY=cleaner wings-*"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert ".venv/bin/kanoa sweep sweeps/smoke.yaml --only 'cleaner' --only 'wings-*'" in (
        dry.stdout
    )
    bad = sweep(str(SMOKE), "--only", "cleanr", "--out", str(tmp_path / "none"))
    assert bad.returncode == 2
    lines = [x for x in bad.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "--only cleanr: matches no variant" in lines[0], lines
    assert "cleaner" in lines[0] and not (tmp_path / "none").exists()


def test_no_record_runs_the_variants_and_writes_nothing(tmp_path) -> None:
    done = sweep(str(SMOKE), "--only", "cleaner", "--no-record", "--out", str(tmp_path / "no"))
    assert done.returncode == 0, done.stderr
    assert "cleaner-s1" in done.stdout and "1 run, 0 skipped, 0 failed" in done.stdout
    assert "not recorded" in done.stdout and "report:" not in done.stdout
    assert not (tmp_path / "no").exists()


def test_bad_sweep_file_fails_before_any_work(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SMOKE.read_text().replace("population: 8", "populaton: 8"))
    done = sweep(str(bad), "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    lines = [x for x in done.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "populaton" in lines[0] and f"{bad}:" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_unreachable_dask_scheduler_is_one_line_and_writes_nothing(tmp_path) -> None:
    pytest.importorskip("dask.distributed")
    out = tmp_path / "out"
    done = sweep(
        str(SMOKE),
        "--out",
        str(out),
        "--backend",
        "dask",
        "--scheduler",
        "tcp://127.0.0.1:1",
        timeout=120,
    )
    assert done.returncode == 2
    lines = [x for x in done.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "cannot reach the dask scheduler" in lines[0], done.stderr
    assert not out.exists()


def test_recover_of_a_missing_file_is_one_line_on_stderr(tmp_path) -> None:
    missing = tmp_path / "gone.mcap"
    done = subprocess.run(
        [sys.executable, "-m", "runner.cli", "recover", str(missing)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [f"error: {missing}: no such file"]


MEMORY_PROBE = """
import json, sys
from dataclasses import replace
from pathlib import Path
import kanoa.mdp.check, kanoa.mdp.evaluation, kanoa.exact.exhaustive, kanoa.search.nsga
from runner.execute import run_isolated
from runner.sweep import expand, load_sweep, process_address_space_mb
paper = expand(load_sweep(Path(sys.argv[1])))
hospital = next(v for v in paper if v.name == "hospital-s1")
used = process_address_space_mb()
out = []
for extra in (40, 1000):
    o = run_isolated(replace(hospital, memory_limit_mb=used + extra))
    out.append([o.status, o.reason, [topic for topic, _ in o.messages]])
print(json.dumps(out))
"""


@pytest.mark.slow
def test_a_memory_limit_stops_a_variant_that_outgrows_it() -> None:
    """The hospital's run needs 60-100 MiB beyond its parent's address space (measured, with
    the pipeline's modules already loaded): under a limit 40 MiB above it the variant starts
    (its distances are recorded), runs out and fails saying why; with room it runs. The parent
    is a fresh interpreter: a long-lived one (a test worker) has freed memory to reuse, which
    needs no new address space."""
    done = subprocess.run(
        [sys.executable, "-c", MEMORY_PROBE, str(ROOT / "sweeps" / "paper.yaml")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    (status, reason, topics), (roomy, roomy_reason, roomy_topics) = json.loads(done.stdout)
    assert (status, reason) == ("failed", "out of memory (memory limit reached)")
    assert "/distances" in topics and "/front" not in topics, topics
    assert (roomy, roomy_reason) == ("ok", None)
    assert "/front" in roomy_topics


def test_a_memory_limit_the_process_already_exceeds_fails_the_variant_saying_so(
    tmp_path,
) -> None:
    from runner.execute import run_isolated
    from runner.sweep import expand, load_sweep

    small = tmp_path / "small.yaml"
    text = SMOKE.read_text().replace("memory: 2048", "memory: 1")
    small.write_text(text.replace("problems/", f"{SMOKE.parent / 'problems'}/"))
    variant = expand(load_sweep(small))[0]  # no floor given: the child must catch it
    outcome = run_isolated(variant)
    assert outcome.status == "failed"
    assert outcome.reason is not None and "memory limit of 1 MiB cannot be applied" in (
        outcome.reason
    )
    done = sweep(str(small), "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "limits.memory 1 MiB is not above" in done.stderr
    assert not (tmp_path / "out").exists()


EXACT_SWEEP = """name: exact
search: {{strategy: {strategy}, semantics: kanoa}}
seeds: [1]
reference: {reference}
variants:
  - name: hospital
    problem: {problem}
"""


@pytest.mark.slow
@pytest.mark.parametrize(
    ("strategy", "reference"), [("exact", "certified"), ("direct", "certified")]
)
def test_a_sweep_with_the_exact_strategy_or_a_certified_reference(
    tmp_path, strategy, reference
) -> None:
    """`strategy: exact` runs kanoa.search.nsga.exact_search as `kanoa solve --strategy exact`
    does, and records its certificate in /front; `reference: certified` scores a front
    against the exact strategy's (the hospital's two points, proven complete)."""
    problem = ROOT / "sweeps" / "problems" / "hospital.mydsl"
    file = tmp_path / "exact.yaml"
    file.write_text(EXACT_SWEEP.format(strategy=strategy, reference=reference, problem=problem))
    done = sweep(str(file), "--out", str(tmp_path / "out"), "--jobs", "1")
    assert done.returncode == 0, done.stderr
    (path,) = sorted((tmp_path / "out").glob("*.mcap"))
    assert validate_run(path) == []
    run = read_run(path)
    (front,) = run["/front"]
    points = sorted(tuple(p["objectives"].values()) for p in front["points"])
    assert [p[1:] for p in points] == [(1, 57), (2, 56)]
    assert front["quality"]["reference"] == "certified"
    assert front["quality"]["exact_points"] == 2
    stages = [t["stage"] for t in run["/timing"]]
    assert "reference" in stages
    if strategy == "exact":
        assert front["certificate"] == {"complete": True, "proven": 2, "points": 2, "solves": 10}
    else:
        assert "certificate" not in front


def test_a_message_the_recording_refuses_fails_its_variant_and_the_sweep_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A pipeline bug that breaks a message's schema (planted: /front gets a key it does not
    have) fails that variant, saying which message, in a failed recording; before, the
    consuming thread died on it, the variant waited for messages that never came and was
    then recorded as finished without its front."""
    import io

    from rich.console import Console

    import runner.execute.variant as variant_module
    from runner.execute import run_sweep
    from runner.record import read_run
    from runner.sweep import expand, load_sweep

    planted = variant_module.front_message

    def broken(*args, **kwargs):
        message = planted(*args, **kwargs)
        return {**message, "bogus": 1} if "movers" in str(message) else message

    monkeypatch.setattr(variant_module, "front_message", broken)
    sweep_file = tmp_path / "two.yaml"
    sweep_file.write_text(
        f"name: two\nproblem: {ROOT / 'sweeps' / 'problems' / 'hospital.mydsl'}\n"
        "search: {strategy: direct, population: 8, generations: 2, semantics: kanoa}\n"
        "variants:\n"
        "  - name: movers\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
        "  - name: cleaners\n    mission: [m3]\n    robots: [r3]\n"
    )
    folder = tmp_path / "run"
    summary = run_sweep(
        expand(load_sweep(sweep_file)), "two", folder, jobs=1, console=Console(file=io.StringIO())
    )
    outcomes = {o.variant: o for o in summary.outcomes}
    assert outcomes["cleaners-s1"].status == "ok"
    failed = outcomes["movers-s1"]
    assert failed.status == "failed" and "refused a message" in (failed.reason or "")
    assert "bogus" in (failed.reason or ""), failed.reason
    assert (folder / "cleaners-s1.mcap").exists() and not (folder / "movers-s1.mcap").exists()
    (recording,) = folder.glob("movers-s1*.mcap")
    assert read_run(recording).status != "finished"


def _child_sends(
    monkeypatch: pytest.MonkeyPatch,
    pipeline: Any,
    clock: list[float],
    memory_limit_mb: int | None = None,
) -> list[tuple[str, Any]]:
    """What a variant's process sends the sweep, `variant_process` called here (mutmut sees no test
    reach it in a forked process) with `pipeline` for the variant's work: its sends in order.
    The clock of the batching is `clock[0]`, which the pipeline moves."""
    import gc
    import multiprocessing

    from runner.execute import variant as variant_module
    from runner.sweep import expand, load_sweep

    monkeypatch.setattr(variant_module, "pipeline", pipeline)
    monkeypatch.setattr(variant_module, "time", SimpleNamespace(monotonic=lambda: clock[0]))
    variant = dataclasses.replace(expand(load_sweep(SMOKE))[0], memory_limit_mb=memory_limit_mb)
    reader, writer = multiprocessing.Pipe(duplex=False)
    spare, _ = multiprocessing.Pipe(duplex=False)  # stands for the reading end a fork inherits
    try:
        variant_module.variant_process(variant, writer, spare)
    finally:
        gc.unfreeze()
    sent = []
    with contextlib.suppress(EOFError):
        while True:
            sent.append(reader.recv())
    return sent


def test_a_variants_messages_are_batched_and_the_front_and_the_end_sent_at_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Messages wait for more than half a second, then go together; /front goes at once (a
    variant killed after it has its front recorded); then the rest, /usage and "done" with the
    process's CPU seconds."""
    clock = [10.0]

    def pipeline(variant: Any, emit: Any) -> None:
        clock[0] = 10.5  # half a second since the start: still waits
        emit("/distances", {"n": 1})
        clock[0] = 10.75  # over half a second: sent, with the one before
        emit("/evaluation", {"n": 2})
        emit("/generation", {"n": 3})
        emit("/front", {"n": 4})
        emit("/timing", {"n": 5})

    sent = _child_sends(monkeypatch, pipeline, clock)
    assert [kind for kind, _ in sent] == ["messages", "messages", "messages", "done"]
    assert sent[0][1] == [("/distances", {"n": 1}), ("/evaluation", {"n": 2})]
    assert sent[1][1] == [("/generation", {"n": 3}), ("/front", {"n": 4})]
    (timing, (topic, usage)) = sent[2][1]
    assert timing == ("/timing", {"n": 5}) and topic == "/usage"
    assert sent[3][1] == usage["cpu_seconds"] > 0


def test_a_variant_that_fails_sends_its_messages_and_a_one_line_reason(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def pipeline(variant: Any, emit: Any) -> None:
        emit("/distances", {"n": 1})
        raise ValueError("no plan for 'm9'\n(the rest of the story)")

    assert _child_sends(monkeypatch, pipeline, [10.0]) == [
        ("messages", [("/distances", {"n": 1})]),
        ("failed", "ValueError: no plan for 'm9'"),
    ]


def test_a_variants_pipeline_runs_under_its_memory_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    """limits.memory is the process's RLIMIT_AS, soft and hard, while the pipeline runs. Called
    here, so the limit is one this process never reaches (64 TiB, or the hard limit it already
    has), and the old one put back after (the hard limit only as root: harmless otherwise)."""
    import resource

    old = resource.getrlimit(resource.RLIMIT_AS)
    limit_mb = 1 << 26 if old[1] == resource.RLIM_INFINITY else old[1] >> 20

    def pipeline(variant: Any, emit: Any) -> None:
        emit("/limit", {"as": resource.getrlimit(resource.RLIMIT_AS)})

    try:
        sent = _child_sends(monkeypatch, pipeline, [10.0], memory_limit_mb=limit_mb)
    finally:
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_AS, old)
    assert sent[0][1][0] == ("/limit", {"as": (limit_mb << 20, limit_mb << 20)})
    assert sent[-1][0] == "done"


def test_a_variant_starts_from_a_daemonic_process_which_stays_daemonic(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A dask worker is a daemonic process, and multiprocessing refuses children of daemons:
    run_isolated lifts that guard for the start only, so the variant runs and the worker is
    still daemonic after."""
    import multiprocessing

    from runner.execute import run_isolated
    from runner.execute import variant as variant_module
    from runner.sweep import expand, load_sweep

    def pipeline(variant: Any, emit: Any) -> None:
        emit("/front", {"n": 1})

    monkeypatch.setattr(variant_module, "pipeline", pipeline)
    current = multiprocessing.current_process()
    monkeypatch.setitem(current._config, "daemon", True)  # type: ignore[attr-defined]
    variant = dataclasses.replace(expand(load_sweep(SMOKE))[0], memory_limit_mb=None)
    outcome = run_isolated(variant)
    assert (outcome.status, outcome.reason) == ("ok", None)
    assert outcome.messages[0] == ("/front", {"n": 1})
    assert current.daemon is True


def test_a_local_dask_cluster_runs_as_many_variants_at_once_as_jobs() -> None:
    """`--backend dask --jobs 1`: one worker of one thread, so one variant at a time (dask's
    default would give the worker a thread per core)."""
    dask = pytest.importorskip("dask")
    pytest.importorskip("dask.distributed")
    from runner.execute import connect_dask

    # the worker forked from here rather than spawned: a fresh interpreter costs seconds
    with (
        dask.config.set({"distributed.worker.multiprocessing-method": "fork"}),
        connect_dask(None, 1) as client,
    ):
        assert list(client.nthreads().values()) == [1]


def test_a_variants_messages_come_back_in_its_outcome_or_go_to_the_sink_as_they_come(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """run_isolated in this process (the child forked from it runs a planted pipeline): with
    no sink the outcome keeps every message in order, /usage last; with a sink (the sweep's
    queue) every batch goes there under the variant's name and the outcome keeps none."""
    import queue

    from runner.execute import run_isolated
    from runner.execute import variant as variant_module
    from runner.sweep import expand, load_sweep

    def pipeline(variant: Any, emit: Any) -> None:
        emit("/distances", {"n": 1})
        emit("/front", {"n": 2})  # sent at once: a batch of its own
        emit("/timing", {"n": 3})

    monkeypatch.setattr(variant_module, "pipeline", pipeline)
    variant = dataclasses.replace(expand(load_sweep(SMOKE))[0], memory_limit_mb=None)
    kept = run_isolated(variant)
    assert (kept.variant, kept.status, kept.reason) == (variant.name, "ok", None)
    assert list(kept.messages[:3]) == [
        ("/distances", {"n": 1}),
        ("/front", {"n": 2}),
        ("/timing", {"n": 3}),
    ]
    assert [topic for topic, _ in kept.messages[3:]] == ["/usage"]
    sink: queue.Queue[tuple[str, list[tuple[str, dict[str, Any]]]]] = queue.Queue()
    streamed = run_isolated(variant, sink)
    assert (streamed.status, streamed.messages) == ("ok", ())
    batches = [sink.get_nowait() for _ in range(sink.qsize())]
    assert {name for name, _ in batches} == {variant.name}
    streamed_messages = [m for _, batch in batches for m in batch]
    assert streamed_messages[:3] == list(kept.messages[:3])
    assert [topic for topic, _ in streamed_messages[3:]] == ["/usage"]
