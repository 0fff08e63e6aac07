"""MCAP recording (runner/record/): schemas, round trip, crashes and recovery, foreign files.

The messages come from a real small search on the hospital mission. Crashes are simulated by
cutting the bytes of a recording: the writer only appends, so every state a killed process can
leave on disk is a prefix of the finished file (checked against snapshots of the live partial).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from branches import reached
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from runner import record
from runner.commands.recover import recover_command
from runner.record import (
    RECORDING,
    TOPICS,
    MessageError,
    Recorder,
    RecordError,
    is_complete,
    partial_path,
    read_run,
    recover,
    resume_info,
    salvage,
    topics,
    validate_run,
)
from runner.record.topics import fast_valid

ROOT = Path(__file__).resolve().parent.parent
HOSPITAL = ROOT / "sweeps" / "problems" / "hospital.mydsl"

Messages = tuple[tuple[str, dict[str, Any]], ...]


def run_message(variant: str = "hospital-s1") -> dict[str, Any]:
    return {
        "sweep": "test",
        "variant": variant,
        "params": {"problem": "hospital", "population": 8, "generations": 2, "seed": 1},
        "seed": 1,
        "versions": {"kanoa": "0.1.0", "mcap": "1.6.0"},
        "git_commit": None,
        "git_dirty": False,
        "code_version": "abc123",
        "host": "testhost",
        "started": "2026-01-01T00:00:00+00:00",
    }


@functools.cache
def real_messages() -> Messages:
    """One message stream as the sweep executor would write it, from a real small search."""
    from kanoa.language import parse_file
    from kanoa.mdp import evaluate
    from kanoa.model import distances, expand_mission, needed_pairs
    from kanoa.schedule import cluster_robots, semantics_named
    from kanoa.search import Settings, search

    problem = parse_file(HOSPITAL)
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    sem = semantics_named("kanoa")
    events: list[tuple[str, Any]] = []
    result = search(
        problem,
        mission,
        table,
        sem,
        Settings(population=8, generations=2, stall=0, jobs=1),
        on_candidate=lambda c: events.append(("c", c)),
        on_generation=lambda g: events.append(("g", g)),
    )
    out: list[tuple[str, dict[str, Any]]] = [
        ("/run", run_message()),
        ("/problem", record.problem_message(problem, HOSPITAL.read_bytes())),
        ("/distances", record.distances_message(table)),
    ]
    robot_order = tuple(r.name for r in problem.robots)
    allocations: dict[Any, int] = {}
    models: set[str] = set()
    for kind, item in events:
        if kind == "g":
            out.append(("/generation", record.generation_message(item)))
            continue
        if item.allocation not in allocations:
            allocations[item.allocation] = len(allocations)
            clusters = cluster_robots(mission, item.allocation, robot_order)
            out.append(
                (
                    "/allocation",
                    record.allocation_message(len(allocations) - 1, item.allocation, clusters),
                )
            )
        for cl in item.evaluation.clusters if item.evaluation else ():
            if cl.model_hash not in models:  # once per distinct model
                models.add(cl.model_hash)
                out.append(("/model", record.model_message(cl)))
        out.append(("/evaluation", record.evaluation_message(item)))
    plans = [
        evaluate(problem, mission, table, c.allocation, c.orders, sem, plan=True).plan
        for c in result.front
    ]
    front = record.front_message(
        result.front,
        plans,
        result.hypervolume,
        result.reference_point,
        evaluations=len(result.archive),
        interrupted=result.interrupted,
    )
    out += [
        ("/front", front),
        ("/timing", {"stage": "search", "seconds": result.seconds}),
        ("/usage", {"cpu_seconds": 1.5, "peak_memory_mb": 120.0}),
        ("/error", {"stage": "plots", "message": "example: no display", "kind": "RuntimeError"}),
    ]
    return tuple(out)


def synthetic_evaluations(n: int, seed: int = 0) -> Messages:
    """Schema-valid /evaluation messages, to fill many chunks."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        feasible = rng.random() < 0.7
        out.append(
            (
                "/evaluation",
                {
                    "index": 1000 + i,
                    "generation": 3 + i // 40,
                    "genes": [rng.random() for _ in range(24)],
                    "feasible": feasible,
                    "objectives": {
                        "failure_probability": rng.random(),
                        "idle": float(rng.randrange(10)),
                        "travel": float(rng.randrange(40, 90)),
                    }
                    if feasible
                    else None,
                    "reason": None if feasible else "time available 60 is too short",
                    "cache_hits": rng.randrange(4),
                    "clusters": 3,
                    "seconds": rng.random() / 100,
                    "models": [f"{rng.getrandbits(64):016x}" for _ in range(3)],
                },
            )
        )
    return tuple(out)


def one_line(e: BaseException, path: Path) -> str:
    text = str(e)
    assert "\n" not in text and text.startswith(str(path)), text
    return text


@dataclass
class Written:
    """A finished recording, with what was written and what the file's index says."""

    path: Path
    data: bytes
    messages: list[tuple[str, dict[str, Any], int]]  # topic, message, log time
    chunk_ends: list[tuple[int, int]]  # (byte just after the chunk record, its last log time)
    attachment_ends: list[int]
    metadata_ends: list[tuple[int, str]]
    snapshots: list[tuple[bytes, int]]  # live partial bytes, messages surely flushed by then

    def expected(self, cut: int) -> list[tuple[str, dict[str, Any], int]]:
        """The messages of the chunks complete in the first `cut` bytes."""
        done = [t for end, t in self.chunk_ends if end <= cut]
        last = max(done, default=-1)
        return [m for m in self.messages if m[2] <= last]


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Written:
    folder = tmp_path_factory.mktemp("written")
    path = folder / "hospital-s1.mcap"
    stream = real_messages() + synthetic_evaluations(150)
    rec = Recorder.create(path, chunk_size=4096, flush_interval=None)
    assert partial_path(path).exists() and not path.exists()
    rec.attach("hospital.mydsl", HOSPITAL.read_bytes(), "text/plain")
    rec.metadata("sweep", {"name": "test", "variant": "hospital-s1"})
    messages, snapshots = [], []
    flushed = 0
    for k, (topic, msg) in enumerate(stream):
        # Kept as a reader decodes it (tuples as lists), to compare with what is read back.
        messages.append((topic, json.loads(json.dumps(msg)), rec.write(topic, msg)))
        if topic in record.FLUSH_TOPICS:
            flushed = len(messages)
        if k % 23 == 22:
            rec.flush()
            flushed = len(messages)
        if k in (40, 150):  # a crash now: what the OS has of the partial, open chunk not in it
            snapshots.append((partial_path(path).read_bytes(), flushed))
        if k == 120:
            rec.attach("notes.txt", b"an attachment between chunks\n", "text/plain")
    assert rec.finish() == path
    data = path.read_bytes()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return Written(
        path,
        data,
        messages,
        [
            (c.chunk_start_offset + c.chunk_length, c.message_end_time)
            for c in summary.chunk_indexes
        ],
        [a.offset + a.length for a in summary.attachment_indexes],
        [(m.offset + m.length, m.name) for m in summary.metadata_indexes],
        snapshots,
    )


# ---- schemas and conversion


def test_schemas_are_valid_json_schemas() -> None:
    from kanoa.model import MISSION_FORMS, SOURCES

    assert set(TOPICS) == {
        "/run",
        "/problem",
        "/distances",
        "/allocation",
        "/model",
        "/evaluation",
        "/generation",
        "/relaxation",
        "/front",
        "/replan",
        "/timing",
        "/usage",
        "/error",
    }
    for topic, schema in TOPICS.items():
        Draft202012Validator.check_schema(schema)
        assert schema["type"] == "object" and schema["additionalProperties"] is False, topic
        assert set(schema["required"]) <= set(schema["properties"]), topic
    assert topics.DISTANCE_SOURCES == SOURCES
    assert topics.MISSION_FORMS == MISSION_FORMS


SMALL = """\
ProblemSpecification {
WorldModel:
    a : (x 0.0 y 0.0 description "start area")
    b : (x 3.0 y 4.0)
    a to b, distance 5.0
    obstacle wall : rectangle (x 1.0 y 5.0) to (x -1.0 y 6.0)
TasksModel:
    lift : 2 robots needed at location b with criticality : true (description: "lift it")
    wipe : 1 robots needed
    dry  : 1 robots needed
    wash : subtasks [wipe, dry] at a consecutive: true
RobotsModel:
    robots:
    r1: at initial location a has velocity 1.5
        can do (lift - time required: 2.0, success probability: 0.9,
                wipe - time required: 1.0, success probability: 0.95,
                dry - time required: 1.0, success probability: 0.99)
    r2: at initial location b has velocity 2
        can do (lift - time required: 3.5, success probability: 0.8)
Mission:
    m1: lift
    m2: compound task wash at b
    time available: 60
    all robots work between x [-1.0, 10.0]
    all robots work in y greater than -5.0
}
"""


def test_problem_to_json_is_plain_json_without_positions() -> None:
    from kanoa.language import parse, parse_file

    small = parse(SMALL, "small.mydsl")
    for problem in (small, parse_file(HOSPITAL)):
        doc = record.problem_to_json(problem)
        text = json.dumps(doc, allow_nan=False)  # infinities became null
        assert '"pos"' not in text
        Draft202012Validator(TOPICS["/problem"]["properties"]["problem"]).validate(doc)
        assert [r["name"] for r in doc["robots"]] == [r.name for r in problem.robots]
    doc = record.problem_to_json(small)
    y = doc["constraints"]["areas"][1]
    assert (y["axis"], y["low"], y["high"], y["low_strict"]) == ("y", -5.0, None, True)  # +inf
    tasks = {t["name"]: t for t in doc["tasks"]}
    assert tasks["wash"]["kind"] == "compound" and tasks["wash"]["subtasks"] == ["wipe", "dry"]
    assert tasks["lift"] == {
        "kind": "atomic",
        "name": "lift",
        "robots_needed": 2,
        "location": "b",
        "critical": True,
        "description": "lift it",
    }
    assert doc["mission"][1] == {
        "name": "m2",
        "task": "wash",
        "form": "compound_at",
        "location": "b",
        "locations": None,
        "criticality": None,
        "description": None,
    }
    assert doc["obstacles"] == [{"name": "wall", "x0": -1.0, "y0": 5.0, "x1": 1.0, "y1": 6.0}]


# ---- round trip


def test_round_trip_every_message_validates_against_the_schema_in_the_file(
    written: Written,
) -> None:
    path = written.path
    assert not partial_path(path).exists()
    want: dict[str, list[dict[str, Any]]] = {}
    for topic, msg, _ in written.messages:
        want.setdefault(topic, []).append(msg)
    got: dict[str, list[dict[str, Any]]] = {}
    times: list[int] = []
    sequences: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        validators = {
            cid: Draft202012Validator(json.loads(summary.schemas[ch.schema_id].data))
            for cid, ch in summary.channels.items()
        }
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            decoded = json.loads(message.data)
            validators[channel.id].validate(decoded)
            got.setdefault(channel.topic, []).append(decoded)
            times.append(message.log_time)
            sequences.setdefault(channel.topic, []).append(message.sequence)
        attachments = {a.name: a for a in reader.iter_attachments()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert got == want
    assert {t: len(m) for t, m in got.items()} == {t: len(m) for t, m in want.items()}
    # the real run used every topic but /relaxation (a sweep with search.relax: test_relax.py)
    # and /replan (a sweep with events: test_replan_sweep.py)
    assert set(got) == set(TOPICS) - {"/relaxation", "/replan"}
    assert summary.statistics.message_count == len(written.messages)
    assert times == sorted(times) and len(set(times)) == len(times)
    assert all(seq == list(range(len(seq))) for seq in sequences.values())
    assert attachments["hospital.mydsl"].data == HOSPITAL.read_bytes()
    assert attachments["hospital.mydsl"].media_type == "text/plain"
    assert metadata["sweep"] == {"name": "test", "variant": "hospital-s1"}
    assert metadata[RECORDING]["status"] == "finished"

    run = read_run(path)
    assert run.messages == want and run.status == "finished"
    assert run.attachments["hospital.mydsl"].data == HOSPITAL.read_bytes()
    assert run["/run"] == [run_message()] and run["/nothing"] == []
    assert validate_run(path) == []
    assert is_complete(path)
    assert resume_info(path) == run_message()


def test_real_messages_carry_the_search() -> None:
    msgs = real_messages()
    evals = [m for t, m in msgs if t == "/evaluation"]
    models = {m["hash"] for t, m in msgs if t == "/model"}
    assert evals and all(set(e["models"]) <= models for e in evals)
    (front,) = [m for t, m in msgs if t == "/front"]
    assert front["points"] and front["points"][0]["plan"]["format"] == "kanoa-plan/1"
    assert math.isclose(
        front["points"][0]["objectives"]["failure_probability"], 0.418442886, abs_tol=1e-9
    )


def test_write_refuses_messages_that_break_their_schema(tmp_path: Path) -> None:
    path = tmp_path / "v.mcap"
    rec = Recorder.create(path)
    good = dict(synthetic_evaluations(1)[0][1])
    bad: list[tuple[str, Any]] = [
        ("/evaluation", {k: v for k, v in good.items() if k != "genes"}),  # missing
        ("/evaluation", {**good, "genes": ["a"]}),  # wrong item type
        ("/evaluation", {**good, "surprise": 1}),  # unknown field
        ("/evaluation", {**good, "index": -1}),
        ("/evaluation", {**good, "feasible": 1}),  # not a boolean
        (
            "/evaluation",
            {**good, "objectives": {"failure_probability": math.nan, "idle": 0, "travel": 0}},
        ),
        ("/evaluation", {**good, "genes": [object()]}),  # not JSON at all
        ("/model", {"hash": "xyz"}),
        ("/nope", {}),
    ]
    for topic, msg in bad:
        with pytest.raises(MessageError) as e:
            rec.write(topic, msg)
        assert "\n" not in str(e.value) and len(str(e.value)) <= 300
    with pytest.raises(MessageError, match="genes"):
        rec.write("/evaluation", {**good, "genes": ["a"]})
    with pytest.raises(MessageError):
        rec.metadata("m", {"k": 1})  # type: ignore[dict-item]
    with pytest.raises(MessageError):
        rec.metadata(RECORDING, {"status": "finished"})
    rec.write("/evaluation", good)
    rec.write("/evaluation", {**good, "genes": (0.5, 0.25)})  # a tuple is stored as an array
    rec.finish()
    assert read_run(path).counts() == {"/evaluation": 2}
    assert validate_run(path) == []
    with pytest.raises(RecordError, match="closed"):
        rec.write("/evaluation", good)


def test_log_times_increase_even_when_given_out_of_order(tmp_path: Path) -> None:
    path = tmp_path / "v.mcap"
    with Recorder.create(path) as rec:
        times = [
            rec.write("/timing", {"stage": s, "seconds": 1.0}, log_time_ns=t)
            for s, t in (("a", 5_000), ("b", 4_000), ("c", 9_000))
        ]
    assert times == [5_000, 5_001, 9_000]
    with open(path, "rb") as f:
        published = [m.publish_time for _, _, m in make_reader(f).iter_messages()]
    assert published == [5_000, 4_000, 9_000]


# ---- crashes and recovery


def check_recovered(
    written: Written, cut: int, src: Path, dst: Path, *, validate: bool = True
) -> None:
    report = recover(src, dst)
    want = written.expected(cut)
    run = read_run(dst)
    got = [(t, m) for t, ms in run.messages.items() for m in ms]
    assert report.total == len(want) == sum(len(m) for m in run.messages.values())
    by_topic: dict[str, list[dict[str, Any]]] = {}
    for topic, msg, _ in want:
        by_topic.setdefault(topic, []).append(msg)
    assert {t: m for t, m in run.messages.items() if m} == by_topic, (cut, len(got))
    assert sorted(t for ts in run.log_times.values() for t in ts) == [m[2] for m in want]
    assert report.attachments == sum(end <= cut for end in written.attachment_ends)
    assert report.metadata == sum(end <= cut and n != RECORDING for end, n in written.metadata_ends)
    assert run.status == "recovered"
    if validate:  # jsonschema is slow: the exhaustive cut test checks a sample
        assert validate_run(dst) == []
    assert resume_info(dst) is None  # a recovered run never counts as done


def test_a_killed_writer_leaves_an_incomplete_file_that_recovers(
    written: Written, tmp_path: Path
) -> None:
    assert len(written.snapshots) == 2
    for k, (data, flushed) in enumerate(written.snapshots):
        assert written.data.startswith(data)  # the writer only appends
        src = tmp_path / f"snap{k}.mcap.partial"
        src.write_bytes(data)
        assert not is_complete(src) and resume_info(src) is None
        for read in (read_run, validate_run):
            with pytest.raises(RecordError) as e:
                read(src)
            assert "truncated" in one_line(e.value, src)
        dst = tmp_path / f"snap{k}.recovered.mcap"
        report = recover(src, dst)
        # Everything flushed before the crash is kept; the open chunk is lost, and only it
        # (chunks that filled up were written out too).
        assert flushed <= report.total == len(written.expected(len(data)))
        assert report.stopped_at is not None and report.stopped_at <= len(data)
        assert src.read_bytes() == data  # the source is never modified
        assert is_complete(dst) and validate_run(dst) == []
        assert str(report).count("\n") == 0


def test_every_complete_chunk_survives_every_cut(written: Written, tmp_path: Path) -> None:
    size = len(written.data)
    cuts = {0, 7, 8, 9, size - 1, size - 8, size - 9}
    for end, _ in written.chunk_ends[:3] + written.chunk_ends[3::5] + written.chunk_ends[-3:]:
        cuts |= {end - 1, end, end + 1}  # around chunk ends: the exact boundary matters
    cuts |= {end - 1 for end in written.attachment_ends} | set(written.attachment_ends)
    cuts |= set(range(0, size, max(1, size // 25)))
    assert len(written.chunk_ends) >= 20
    for k, cut in enumerate(sorted(c for c in cuts if 0 <= c < size)):
        src = tmp_path / "cut.mcap"
        src.write_bytes(written.data[:cut])
        assert not is_complete(src)
        with pytest.raises(RecordError) as e:
            read_run(src)
        one_line(e.value, src)
        dst = tmp_path / f"cut-{cut}.recovered.mcap"
        if cut < 8:  # not even the magic: nothing to recover
            with pytest.raises(RecordError) as e:
                recover(src, dst)
            one_line(e.value, src)
            assert not dst.exists()
            continue
        check_recovered(written, cut, src, dst, validate=k % 10 == 0)
        dst.unlink()


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_recovered_count_equals_messages_in_complete_chunks(
    written: Written, data: st.DataObject
) -> None:
    # mostly a cut among the chunks, where the complete ones must be kept and the torn one
    # dropped (a cut before the first chunk's end or past the last one's leaves nothing to
    # tell apart); else anywhere after the magic, as a fraction of the file (an integer up to
    # its size would be a small one mostly)
    first, last = written.chunk_ends[0][0], written.chunk_ends[-1][0]
    among = st.integers(first, last - 1)
    anywhere = st.floats(0.0, 1.0).map(lambda fraction: max(8, int(fraction * len(written.data))))
    # (sampled_from, not one_of: one_of counts a strategy repeated once)
    cut = data.draw(st.sampled_from([among, among, among, anywhere]).flatmap(lambda cuts: cuts))
    reached(0 < len(written.expected(cut)) < len(written.messages), "a cut between chunks")
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "v.mcap.partial", Path(tmp) / "v.recovered.mcap"
        src.write_bytes(written.data[:cut])
        check_recovered(written, cut, src, dst)


def test_recovering_a_complete_file_keeps_everything(written: Written, tmp_path: Path) -> None:
    dst = tmp_path / "copy.mcap"
    report = recover(written.path, dst)
    assert report.stopped_at is None and report.total == len(written.messages)
    assert read_run(dst).messages == read_run(written.path).messages
    assert read_run(dst).attachments == read_run(written.path).attachments


def test_a_damaged_chunk_stops_recovery_before_it(written: Written, tmp_path: Path) -> None:
    with open(written.path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    victim = chunks[5]
    data = bytearray(written.data)
    data[victim.chunk_start_offset + victim.chunk_length - 20] ^= 0xFF  # inside its data
    src = tmp_path / "damaged.mcap"
    src.write_bytes(bytes(data))
    with pytest.raises(RecordError) as e:
        read_run(src)
    assert "corrupt" in one_line(e.value, src)
    report = recover(src, tmp_path / "damaged.recovered.mcap")
    assert report.stopped_at == victim.chunk_start_offset
    assert report.chunks == 5
    assert report.total == len(written.expected(victim.chunk_start_offset))
    summary = bytearray(written.data)
    summary[-60] ^= 0xFF  # inside the summary section
    src.write_bytes(bytes(summary))
    assert not is_complete(src)
    with pytest.raises(RecordError) as e:
        read_run(src)
    assert "corrupt" in one_line(e.value, src)


def test_flushing_every_write_loses_nothing(tmp_path: Path) -> None:
    path = tmp_path / "v.mcap"
    rec = Recorder.create(path, flush_interval=0.0)
    stream = synthetic_evaluations(30)
    for topic, msg in stream:
        rec.write(topic, msg)
    crashed = tmp_path / "crashed.mcap.partial"
    shutil.copy(partial_path(path), crashed)
    assert recover(crashed, tmp_path / "r.mcap").total == 30
    rec.finish()


CHILD = """
import sys
sys.path.insert(0, sys.argv[2])
from test_record import synthetic_evaluations
from runner.record import Recorder
rec = Recorder.create(sys.argv[1], chunk_size=8192, flush_interval=None)
for k, (topic, msg) in enumerate(synthetic_evaluations(100000)):
    rec.write(topic, msg)
    if k % 50 == 49:
        rec.flush()
        print(k + 1, flush=True)
"""


def test_a_process_killed_with_sigkill_keeps_everything_it_flushed(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), str(ROOT / "tests")],
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        assert child.stdout is not None
        flushed = 0
        while flushed < 400:
            line = child.stdout.readline()
            assert line, "the child died"
            flushed = int(line)
    finally:
        child.kill()  # SIGKILL: no finally blocks, no finish()
        child.wait()
    assert not path.exists() and partial_path(path).exists()
    assert not is_complete(partial_path(path))
    report = recover(partial_path(path), tmp_path / "killed.recovered.mcap")
    assert report.total >= flushed
    assert read_run(tmp_path / "killed.recovered.mcap").counts()["/evaluation"] == report.total


# ---- foreign and missing files


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"hello, this is a text file\nwith two lines\n",
        bytes(random.Random(3).getrandbits(8) for _ in range(5000)),
        b"\x89MCA",  # a cut magic
        b"PK\x03\x04" + bytes(100),  # a zip file
    ],
    ids=["empty", "text", "random", "cut-magic", "zip"],
)
def test_foreign_files_give_one_line_errors(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "foreign.mcap"
    path.write_bytes(content)
    for call in (read_run, validate_run, lambda p: recover(p, tmp_path / "out.mcap")):
        with pytest.raises(RecordError) as e:
            call(path)
        one_line(e.value, path)
    assert not is_complete(path) and resume_info(path) is None
    assert not (tmp_path / "out.mcap").exists()
    assert recover_command(str(path), print_line=lambda line: None) == 2


def test_missing_file_and_directory(tmp_path: Path) -> None:
    for path, word in ((tmp_path / "absent.mcap", "no such file"), (tmp_path, "directory")):
        for call in (read_run, validate_run, lambda p: recover(p, tmp_path / "out.mcap")):
            with pytest.raises(RecordError, match=word) as e:
                call(path)
            one_line(e.value, path)
        assert not is_complete(path)


def test_magic_followed_by_garbage_recovers_to_an_empty_file(tmp_path: Path) -> None:
    src = tmp_path / "garbage.mcap"
    src.write_bytes(topics.MAGIC + bytes(random.Random(5).getrandbits(8) for _ in range(999)))
    with pytest.raises(RecordError):
        read_run(src)
    report = recover(src, tmp_path / "g.recovered.mcap")
    assert report.total == 0 and report.stopped_at == 8
    assert read_run(tmp_path / "g.recovered.mcap").messages == {}


def test_a_cut_in_a_record_header_stops_recovery_at_that_record(
    written: Written, tmp_path: Path
) -> None:
    """A file cut within the 9 bytes that open a record (the header record's, or the one after
    a chunk): recovery stops at that record's first byte and says why."""
    end = written.chunk_ends[2][0]
    for cut, at in ((len(topics.MAGIC) + 4, len(topics.MAGIC)), (end + 4, end)):
        src = tmp_path / f"cut-{cut}.mcap"
        src.write_bytes(written.data[:cut])
        report = recover(src, tmp_path / f"cut-{cut}.recovered.mcap")
        assert (report.stopped_at, report.reason) == (at, "truncated in a record header")
        assert str(report).endswith(f"; stopped at byte {at}: truncated in a record header")


def test_a_recovered_file_keeps_its_sources_profile_and_library(
    written: Written, tmp_path: Path
) -> None:
    src, dst = tmp_path / "v.mcap.partial", tmp_path / "v.recovered.mcap"
    src.write_bytes(written.snapshots[0][0])
    recover(src, dst)
    headers = []
    for path in (written.path, dst):
        with open(path, "rb") as f:
            header = make_reader(f).get_header()
        headers.append((header.profile, header.library))
    assert headers == [(topics.PROFILE, topics.LIBRARY)] * 2


def test_a_recovery_writes_a_hidden_temporary_file_until_it_is_done(
    written: Written, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """While the records are copied the destination's folder has only a hidden
    .NAME.*.tmp (what a crash then leaves is plainly a temporary, never a NAME.mcap)."""
    import importlib

    recover_module = importlib.import_module("runner.record.recover")
    src = tmp_path / "in" / "v.mcap.partial"
    src.parent.mkdir()
    src.write_bytes(written.snapshots[0][0])
    dst = tmp_path / "v.recovered.mcap"
    copy_records = recover_module._copy_records
    seen: list[list[str]] = []

    def spying(*args: Any) -> Any:
        seen.append(sorted(p.name for p in tmp_path.iterdir() if p.is_file()))
        return copy_records(*args)

    monkeypatch.setattr(recover_module, "_copy_records", spying)
    recover(src, dst)
    ((name,),) = seen
    assert re.fullmatch(r"\.v\.recovered\.mcap\.[^.]+\.tmp", name), name
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == [dst.name]


# ---- life cycle


def test_finish_renames_into_place_and_nothing_is_overwritten(tmp_path: Path) -> None:
    path = tmp_path / "sweep" / "ts" / "v.mcap"
    rec = Recorder.create(path)
    assert partial_path(path).exists() and not path.exists()
    with pytest.raises(RecordError, match="interrupted recording") as e:
        Recorder.create(path)  # a second writer of the same variant
    one_line(e.value, partial_path(path))
    rec.write("/run", run_message())
    assert rec.finish() == path and rec.finish() == path  # idempotent
    assert path.exists() and not partial_path(path).exists()
    assert sorted(p.name for p in path.parent.iterdir()) == ["v.mcap"]
    with pytest.raises(RecordError, match="already recorded"):
        Recorder.create(path)
    with pytest.raises(RecordError, match="exists"):
        recover(path, path)


def test_abort_finishes_a_readable_failed_file(tmp_path: Path) -> None:
    path = tmp_path / "v.mcap"
    rec = Recorder.create(path)
    rec.write("/run", run_message())
    failed = rec.abort("storm crashed\nwith a long story", stage="search", kind="StormError")
    assert failed == tmp_path / "v.failed.mcap"
    assert not path.exists() and not partial_path(path).exists()
    run = read_run(failed)
    assert run.status == "aborted" and validate_run(failed) == []
    assert run["/error"] == [
        {"stage": "search", "message": "storm crashed with a long story", "kind": "StormError"}
    ]
    assert is_complete(failed) and resume_info(failed) is None and not is_complete(path)
    # A second failure of the same variant does not replace the first one.
    with pytest.raises(ZeroDivisionError), Recorder.create(path) as rec2:
        rec2.write("/run", run_message())
        _ = 1 / 0
    assert read_run(tmp_path / "v-2.failed.mcap")["/error"][0]["kind"] == "ZeroDivisionError"
    assert read_run(failed)["/error"][0]["kind"] == "StormError"
    with Recorder.create(path) as rec3:
        rec3.write("/run", run_message())
    assert resume_info(path) == run_message()


def test_salvage_clears_the_way_for_a_rerun(written: Written, tmp_path: Path) -> None:
    path = tmp_path / "hospital-s1.mcap"
    assert salvage(path) is None
    data, flushed = written.snapshots[1]
    partial_path(path).write_bytes(data)
    report = salvage(path)
    assert report is not None and flushed <= report.total == len(written.expected(len(data)))
    assert report.dst == tmp_path / "hospital-s1.recovered.mcap"
    kept = tmp_path / "hospital-s1.mcap.partial.interrupted"
    assert kept.read_bytes() == data and not partial_path(path).exists()
    with Recorder.create(path) as rec:
        rec.write("/run", run_message())
    assert resume_info(path) == run_message()
    assert resume_info(report.dst) is None
    # A crash before anything reached the disk: an empty partial is only moved aside.
    other = tmp_path / "other.mcap"
    partial_path(other).write_bytes(b"")
    empty = salvage(other)
    assert empty is not None and empty.dst is None and empty.total == 0
    assert (tmp_path / "other.mcap.partial.interrupted").exists()


def test_recover_command_prints_one_line(written: Written, tmp_path: Path) -> None:
    src = tmp_path / "v.mcap.partial"
    src.write_bytes(written.snapshots[0][0])
    lines: list[str] = []
    assert recover_command(str(src), print_line=lines.append) == 0
    assert len(lines) == 1 and "kept" in lines[0] and "stopped at byte" in lines[0]
    assert (tmp_path / "v.recovered.mcap").exists()
    # as readable as any file written under the umask (mkstemp's 0600 would hide it)
    mask = os.umask(0o022)
    os.umask(mask)
    assert (tmp_path / "v.recovered.mcap").stat().st_mode & 0o777 == 0o666 & ~mask
    assert recover_command(str(src), print_line=lines.append) == 0  # never clobbers the first
    assert (tmp_path / "v-2.recovered.mcap").exists()
    dst = str(tmp_path / "v.recovered.mcap")
    assert recover_command(str(src), dst, print_line=lines.append) == 2  # DST exists
    assert lines[-1].startswith("error: ") and len(lines) == 3


def snapshot(folder: Path) -> dict[str, str]:
    """Every path under `folder`: the sha256 of a file's bytes, "folder" for a folder."""
    return {
        str(p.relative_to(folder)): "folder"
        if p.is_dir()
        else hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
    }


def recover_cli(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    from runner.cli import main

    code = main(["recover", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


RECOVER_DESTINATIONS: dict[str, tuple[str, str]] = {
    # case: (DST, relative to the test's folder unless absolute; what the error says)
    "under a file": ("notes.txt/v.mcap", "notes.txt is a file"),
    "deep under a file": ("notes.txt/a/b/v.mcap", "notes.txt is a file"),
    "an existing folder": ("old", "is a folder"),
    "an existing folder named .mcap": ("old.mcap", "is a folder"),
    "a missing folder of /proc": ("/proc/kanoa-recover-test/v.mcap", "cannot"),
    "in /proc": ("/proc/kanoa-recover-test.mcap", "cannot write"),
}


@pytest.mark.parametrize("case", RECOVER_DESTINATIONS)
def test_recover_refuses_a_destination_it_cannot_write(
    written: Written,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    case: str,
) -> None:
    src = tmp_path / "v.mcap.partial"
    src.write_bytes(written.snapshots[0][0])
    (tmp_path / "notes.txt").write_text("my notes\n")
    (tmp_path / "old").mkdir()
    (tmp_path / "old.mcap").mkdir()
    (tmp_path / "old" / "kept.mcap").write_bytes(written.data)
    monkeypatch.chdir(tmp_path)
    dst, message = RECOVER_DESTINATIONS[case]
    before = snapshot(tmp_path)
    code, out, err = recover_cli(capsys, src, dst)
    assert code == 2 and out == "", out + err
    assert len(err.splitlines()) == 1 and err.startswith(f"error: {dst}: "), err
    assert message in err and "Traceback" not in err, err
    assert snapshot(tmp_path) == before
    assert not Path("/proc/kanoa-recover-test").exists()


def test_recover_refuses_a_default_destination_it_cannot_write(
    written: Written, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SRC named through /proc/self/fd: its folder is one nobody (not even root) writes in."""
    src = tmp_path / "v.mcap.partial"
    src.write_bytes(written.snapshots[0][0])
    before = snapshot(tmp_path)
    fd = os.open(src, os.O_RDONLY)
    try:
        code, out, err = recover_cli(capsys, f"/proc/self/fd/{fd}")
    finally:
        os.close(fd)
    assert code == 2 and out == "", out + err
    assert len(err.splitlines()) == 1 and err.startswith("error: /proc/self/fd/"), err
    assert err == (
        f"error: /proc/self/fd/{fd}.recovered.mcap: cannot write in /proc/self/fd: "
        "No such file or directory\n"
    ), err
    assert snapshot(tmp_path) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes whatever the permission bits say")
def test_recover_refuses_a_locked_folder(
    written: Written, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    src = locked / "v.mcap.partial"
    src.write_bytes(written.snapshots[0][0])
    locked.chmod(0o555)
    try:
        before = snapshot(tmp_path)
        for dst in ((), (locked / "v.mcap",), (locked / "new" / "v.mcap",)):
            code, out, err = recover_cli(capsys, src, *dst)
            assert code == 2 and out == "" and len(err.splitlines()) == 1, err
            assert err.startswith("error: ") and "Traceback" not in err
            assert snapshot(tmp_path) == before
    finally:
        locked.chmod(0o755)


def test_recover_makes_the_missing_folders_of_its_destination(
    written: Written, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "v.mcap.partial"
    src.write_bytes(written.snapshots[0][0])
    dst = tmp_path / "a" / "b" / "v.recovered.mcap"
    code, _, err = recover_cli(capsys, src, dst)
    assert (code, err) == (0, ""), err
    assert read_run(dst).status == "recovered"
    assert sorted(p.name for p in dst.parent.iterdir()) == [dst.name]  # no temporary left


# ---- the fast validator agrees with jsonschema

_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 3) | st.floats(-2, 2) | st.text(max_size=3),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3)
    ),
    max_leaves=6,
)


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value[:3]):
            out += _paths(v, (*prefix, i))
    return out


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_fast_validator_agrees_with_jsonschema(data: st.DataObject) -> None:
    msgs = real_messages()
    topic, msg = msgs[data.draw(st.integers(0, len(msgs) - 1))]
    msg = copy.deepcopy(json.loads(json.dumps(msg)))
    for _ in range(data.draw(st.integers(0, 2))):
        where = data.draw(st.sampled_from(_paths(msg)))
        if not where:
            continue
        *head, last = where
        parent = msg
        for step in head:
            parent = parent[step]
        action = data.draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[last] = data.draw(_JSON)
        elif action == "delete":
            del parent[last]
        elif isinstance(parent, dict):
            parent[data.draw(st.text(max_size=4))] = data.draw(_JSON)
    valid = Draft202012Validator(TOPICS[topic]).is_valid(msg)
    # a fast validator that accepts everything passes on valid messages
    reached(not valid, "a message the schema refuses")
    assert fast_valid(topic, msg) == valid, (topic, msg)


def test_many_messages_are_written_compressed(tmp_path: Path) -> None:
    # what recording costs is measured by `make bench` (overhead on sweeps/paper.yaml)
    stream = synthetic_evaluations(2000)
    rec = Recorder.create(tmp_path / "speed.mcap")
    for topic, msg in stream:
        rec.write(topic, msg)
    rec.finish()
    assert os.path.getsize(tmp_path / "speed.mcap") < 2000 * 800  # zstd chunks
    assert read_run(tmp_path / "speed.mcap").counts() == {"/evaluation": 2000}


def _copy_planting(src: Path, dst: Path) -> None:
    """`src` copied record by record with the mcap library's own writer (the recorder refuses
    what is planted here): the first /evaluation with a string for its index, the second
    /evaluation's sequence number skipped ahead, the first /generation logged at the time of
    the message before it, and one channel's encoding renamed."""
    from mcap.writer import Writer

    with open(src, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        stream = list(reader.iter_messages(log_time_order=True))
        f.seek(0)
        metadata = [(m.name, m.metadata) for m in make_reader(f).iter_metadata()]
    with open(dst, "wb") as out:
        w = Writer(out)
        w.start()
        schemas = {
            sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()
        }
        channels = {
            cid: w.register_channel(
                c.topic, "cbor" if c.topic == "/usage" else c.message_encoding, schemas[c.schema_id]
            )
            for cid, c in summary.channels.items()
        }
        evaluations = generations = 0
        last = 0
        for _, channel, message in stream:
            data, sequence, log_time = message.data, message.sequence, message.log_time
            if channel.topic == "/evaluation":
                evaluations += 1
                if evaluations == 1:
                    decoded = json.loads(data)
                    decoded["index"] = "first"
                    data = json.dumps(decoded).encode()
                elif evaluations == 2:
                    sequence += 5
            if channel.topic == "/generation":
                generations += 1
                if generations == 1:
                    log_time = last
            w.add_message(channels[channel.id], log_time, data, log_time, sequence)
            last = log_time
        for name, values in metadata:
            w.add_metadata(name, values)
        w.finish()


def test_validate_run_reports_each_planted_defect_and_nothing_else(
    smoke_results: Path, tmp_path: Path
) -> None:
    """Every other test expects [] of validate_run; here it must find what was planted in a
    real recording, each once, and name where."""
    planted = tmp_path / "planted.mcap"
    _copy_planting(smoke_results / "movers-s1.mcap", planted)
    problems = validate_run(planted)
    assert len(problems) == 4, problems
    joined = "\n".join(problems)
    assert "/usage: message encoding 'cbor'" in joined
    assert "/evaluation #0: at index: 'first' is not of type 'integer'" in joined, joined
    assert "/evaluation #1: sequence 6, expected 1" in joined, joined
    assert re.search(r"/generation #0: log time (\d+) not after \1", joined), joined


def _planted(path: Path, plant: str) -> None:
    """A sound MCAP file of two channels, with one problem planted."""
    schema = {"type": "object", "properties": {"t": {"type": "number"}}, "required": ["t"]}
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="planted")
        sid = w.register_schema(
            name="Step",
            encoding="text" if plant == "schema encoding" else "jsonschema",
            data=b'{"type": 7}' if plant == "invalid schema" else json.dumps(schema).encode(),
        )
        good = w.register_channel(
            topic="/steps",
            message_encoding="cbor" if plant == "message encoding" else "json",
            schema_id=0 if plant == "no schema" else sid,
        )
        other = w.register_channel(topic="/other", message_encoding="json", schema_id=sid)
        times = [1_000, 2_000, 3_000]
        if plant == "log time":
            times = [1_000, 3_000, 3_000]
        sequences = [0, 2, 3] if plant == "sequence" else [0, 1, 2]
        bodies = [{"t": 0.0}, {"t": 1.0}, {"t": "late"} if plant == "message" else {"t": 2.0}]
        for t, seq, body in zip(times, sequences, bodies, strict=True):
            w.add_message(
                good, log_time=t, publish_time=t, data=json.dumps(body).encode(), sequence=seq
            )
        w.add_message(other, log_time=4_000, publish_time=4_000, data=b'{"t": 3.0}', sequence=0)
        w.finish()


@pytest.mark.parametrize(
    ("plant", "problems"),
    [
        ("none", []),
        ("message", ["/steps #2: at t: 'late' is not of type 'number'"]),
        ("message encoding", ["/steps: message encoding 'cbor'"]),
        ("no schema", ["/steps: no schema"]),
        ("schema encoding", ["/steps: schema encoding 'text'", "/other: schema encoding 'text'"]),
        ("sequence", ["/steps #1: sequence 2, expected 1", "/steps #2: sequence 3, expected 2"]),
        ("log time", ["/steps #2: log time 3000 not after 3000"]),
    ],
)
def test_validate_run_reports_each_planted_problem(tmp_path: Path, plant: str, problems) -> None:
    path = tmp_path / "planted.mcap"
    _planted(path, plant)
    assert validate_run(path) == problems


def test_validate_run_reports_an_invalid_schema(tmp_path: Path) -> None:
    path = tmp_path / "planted.mcap"
    _planted(path, "invalid schema")
    found = validate_run(path)
    assert [p.split(":")[0] for p in found] == ["/steps", "/other"]
    assert all("invalid schema: 7 is not valid under any of the given schemas" in p for p in found)
