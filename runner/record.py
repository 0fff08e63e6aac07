"""Recording of sweep runs as MCAP files (one file per sweep variant), and their recovery.

A run is written by the parent process as JSON messages on the topics of ``TOPICS``, each
channel with its JSON schema (``jsonschema`` schema encoding, ``json`` message encoding), so
Foxglove can open and plot it. Every message is checked against its schema before it is written.

Life of a file ``NAME.mcap``:

- ``Recorder.create`` writes ``NAME.mcap.partial`` (never the final name), registers every
  schema and channel up front and puts the magic and header on disk at once.
- Chunks are flushed as the run goes (every ``flush_interval`` seconds of writing, at every
  message of ``FLUSH_TOPICS``, on ``flush()`` and whenever a chunk is full), so a killed process
  loses at most its open chunk.
- ``finish()`` writes the summary and footer, fsyncs and renames the file into place
  (``os.replace``): a file under its final name is always complete.
- ``abort(reason)`` records an ``/error`` message and finishes the file under
  ``NAME.failed.mcap`` (a complete, readable file, status ``aborted``): nothing recorded is lost,
  Foxglove opens it, and a resumed sweep does not mistake it for a finished variant.
- A partial left by a crash is turned into ``NAME.recovered.mcap`` by ``recover`` (or
  ``salvage``), keeping every complete chunk; the source is never modified.

Every finished file carries a ``kanoa.recording`` metadata record whose ``status`` is
``finished``, ``aborted`` or ``recovered``; ``resume_info`` uses it to tell a variant done.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import hashlib
import io
import json
import math
import os
import socket
import struct
import tempfile
import threading
import time
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any

import fastjsonschema
import mcap
from jsonschema import Draft202012Validator
from jsonschema.exceptions import SchemaError, best_match
from jsonschema.validators import validator_for
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

if TYPE_CHECKING:
    from kanoa.problem import Problem

FORMAT = "kanoa-record/1"
PROFILE = "kanoa"
LIBRARY = f"{FORMAT} (mcap-python {mcap.__version__})"
RECORDING = "kanoa.recording"  # metadata record with the file's status (written at finish)
MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc
DIALECT = "https://json-schema.org/draft/2020-12/schema"

# ---- schemas

_STR: dict[str, Any] = {"type": "string"}
_NUM: dict[str, Any] = {"type": "number"}
_INT: dict[str, Any] = {"type": "integer"}
_BOOL: dict[str, Any] = {"type": "boolean"}
_COUNT: dict[str, Any] = {"type": "integer", "minimum": 0}
_SECONDS: dict[str, Any] = {"type": "number", "minimum": 0}
_NAMES: dict[str, Any] = {"type": "array", "items": _STR}


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema or null, as a type list (kept flat: no anyOf, which viewers handle poorly)."""
    return {**schema, "type": [schema["type"], "null"]}


def _object(
    properties: dict[str, Any], optional: Sequence[str] = (), *, extra: bool = False
) -> dict[str, Any]:
    """An object whose properties are all required but `optional`; no others unless `extra`."""
    return {
        "type": "object",
        "properties": properties,
        "required": [k for k in properties if k not in optional],
        "additionalProperties": extra,
    }


def _map_of(values: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "additionalProperties": values}


# Kept literal (not imported) so that recording does not pull in OMPL or pymoo; a test checks
# they equal kanoa.world.SOURCES and kanoa.problem.MISSION_FORMS.
DISTANCE_SOURCES = ("given", "reverse", "roadmap", "euclidean", "same")
MISSION_FORMS = (
    "atomic",
    "atomic_at",
    "compound",
    "compound_at",
    "compound_at_list",
    "compound_at_but",
    "compound_as_specified_but",
)
CHECK_STATUSES = ("ok", "limit", "error")

OBJECTIVES = _object(
    {
        "failure_probability": {"type": "number", "minimum": 0, "maximum": 1},
        "idle": _NUM,
        "travel": _NUM,
    }
)
ALLOCATION = _map_of(_NAMES)  # instance -> its robots
ORDERS = _map_of(_NAMES)  # robot -> its instances in execution order
PLAN = _object(
    {
        "format": {"const": "kanoa-plan/1"},
        "problem": _STR,
        "semantics": _STR,
        "feasible": _BOOL,
        "objectives": OBJECTIVES,
        "robots": _map_of(
            {
                "type": "array",
                "items": _object(
                    {
                        "instance": _STR,
                        "type": _STR,
                        "location": _STR,
                        "depart": _NUM,
                        "arrive": _NUM,
                        "start": _NUM,
                        "end": _NUM,
                    }
                ),
            }
        ),
    }
)
_ATOMIC = _object(
    {
        "kind": {"const": "atomic"},
        "name": _STR,
        "robots_needed": _COUNT,
        "location": _nullable(_STR),
        "critical": _nullable(_BOOL),
        "description": _nullable(_STR),
    }
)
_COMPOUND = _object(
    {
        "kind": {"const": "compound"},
        "name": _STR,
        "subtasks": _NAMES,
        "location": _nullable(_STR),
        "critical": _nullable(_BOOL),
        "ordered": _BOOL,
        "consecutive": _BOOL,
        "description": _nullable(_STR),
    }
)
PROBLEM = _object(
    {
        "name": _STR,
        "locations": {
            "type": "array",
            "items": _object({"name": _STR, "x": _NUM, "y": _NUM, "description": _nullable(_STR)}),
        },
        "paths": {
            "type": "array",
            "items": _object({"source": _STR, "target": _STR, "distance": _NUM}),
        },
        "obstacles": {
            "type": "array",
            "items": _object({"name": _STR, "x0": _NUM, "y0": _NUM, "x1": _NUM, "y1": _NUM}),
        },
        "tasks": {"type": "array", "items": {"oneOf": [_ATOMIC, _COMPOUND]}},
        "robots": {
            "type": "array",
            "items": _object(
                {
                    "name": _STR,
                    "start": _STR,
                    "velocity": _NUM,
                    "capabilities": {
                        "type": "array",
                        "items": _object(
                            {
                                "task": _STR,
                                "time": _NUM,
                                "success": {"type": "number", "minimum": 0, "maximum": 1},
                            }
                        ),
                    },
                }
            ),
        },
        "mission": {
            "type": "array",
            "items": _object(
                {
                    "name": _STR,
                    "task": _STR,
                    "form": {"enum": list(MISSION_FORMS)},
                    "location": _nullable(_STR),
                    "locations": {
                        "type": ["array", "null"],
                        "items": {"type": ["string", "null"]},
                    },
                    "criticality": _nullable(_STR),
                    "description": _nullable(_STR),
                }
            ),
        },
        "constraints": _object(
            {
                "time_available": _nullable(_INT),
                "max_idle": _nullable(_INT),
                "all_deployed": _BOOL,
                "areas": {
                    "type": "array",
                    "items": _object(
                        {
                            "robot": _nullable(_STR),
                            "axis": {"enum": ["x", "y"]},
                            "low": _nullable(_NUM),  # null: unbounded (-inf)
                            "high": _nullable(_NUM),  # null: unbounded (+inf)
                            "low_strict": _BOOL,
                            "high_strict": _BOOL,
                        }
                    ),
                },
                "assignments": {
                    "type": "array",
                    "items": _object({"task": _STR, "robot": _STR}),
                },
                "task_limits": {
                    "type": "array",
                    "items": _object({"robot": _nullable(_STR), "limit": _COUNT}),
                },
                "min_success": _nullable(_NUM),
                "allocations": _nullable(_INT),
                "population": _nullable(_INT),
                "evaluations": _nullable(_INT),
            }
        ),
    }
)

# A front scored against the variant's reference front (spec §9, kanoa/quality.py).
QUALITY = _object(
    {
        "hypervolume_ratio": {"type": "number", "minimum": 0},
        "igd_plus": _nullable(_NUM),
        "epsilon": _nullable(_NUM),
        "exact_points": _COUNT,
        "reference_points": _COUNT,
        "reference": _STR,
    },
    optional=("reference",),
)

_TOPIC_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    "/run": (
        "kanoa.Run",
        _object(
            {
                "sweep": _STR,
                "variant": _STR,
                "params": {"type": "object"},  # the variant's parameters, any JSON values
                "seed": _INT,
                "versions": _map_of(_STR),  # package -> version
                "git_commit": _nullable(_STR),
                "git_dirty": _nullable(_BOOL),
                "code_version": _STR,  # a digest of commit and versions, for resume
                "host": _STR,
                "started": {"type": "string", "format": "date-time"},
            },
            optional=("git_dirty", "code_version"),
        ),
    ),
    "/problem": (
        "kanoa.Problem",
        _object(
            {
                "name": _STR,
                "file": _STR,
                "sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
                "problem": PROBLEM,
            },
            optional=("sha256",),
        ),
    ),
    "/distances": (
        "kanoa.Distances",
        _object(
            {
                "distances": {
                    "type": "array",
                    "items": _object(
                        {
                            "from": _STR,
                            "to": _STR,
                            "distance": {"type": "number", "minimum": 0},
                            "source": {"enum": list(DISTANCE_SOURCES)},
                        }
                    ),
                }
            }
        ),
    ),
    "/allocation": (
        "kanoa.Allocation",
        _object(
            {
                "index": _COUNT,
                "allocation": ALLOCATION,
                "clusters": {"type": "array", "items": _NAMES},  # robots of each cluster
            }
        ),
    ),
    "/model": (
        "kanoa.Model",
        _object(
            {
                "hash": {"type": "string", "pattern": "^[0-9a-f]{16,64}$"},
                "cluster": _NAMES,
                "instances": _NAMES,
                "text": _STR,
                "state_bound": _nullable(_COUNT),
                "states": _COUNT,
                "transitions": _COUNT,
                "choices": _COUNT,
                "build_time": _SECONDS,
                "check_time": _SECONDS,
                "status": {"enum": list(CHECK_STATUSES)},
                "message": _STR,
                "feasible": {"type": "number", "minimum": 0, "maximum": 1},
                "success": {"type": "number", "minimum": 0, "maximum": 1},
                "idle": _nullable(_NUM),
                "travel": _nullable(_NUM),
            },
            optional=("instances", "state_bound", "feasible", "success", "idle", "travel"),
        ),
    ),
    "/evaluation": (
        "kanoa.Evaluation",
        _object(
            {
                "index": _COUNT,
                "generation": _COUNT,
                "genes": {"type": "array", "items": _NUM},
                "feasible": _BOOL,
                "objectives": _nullable(OBJECTIVES),
                "reason": _nullable(_STR),
                "cache_hits": _COUNT,
                "clusters": _COUNT,
                "seconds": _SECONDS,
                "models": _NAMES,  # /model hashes of its clusters
                "orders": ORDERS,
            },
            optional=("orders",),
        ),
    ),
    "/generation": (
        "kanoa.Generation",
        _object(
            {
                "generation": _COUNT,
                "evaluations": _COUNT,
                "feasible": _COUNT,
                "front_size": _COUNT,
                "hypervolume": {"type": "number", "minimum": 0},
                "best": _nullable(OBJECTIVES),
                "cache_hits": _COUNT,
                "cache_lookups": _COUNT,
                "seconds": _SECONDS,
                "quality": QUALITY,  # of this generation's front, when a reference is known
            },
            optional=("quality",),
        ),
    ),
    "/front": (
        "kanoa.Front",
        _object(
            {
                "points": {
                    "type": "array",
                    "items": _object(
                        {
                            "objectives": OBJECTIVES,
                            "allocation": ALLOCATION,
                            "orders": ORDERS,
                            "plan": _nullable(PLAN),
                        }
                    ),
                },
                "hypervolume": {"type": "number", "minimum": 0},
                "reference_point": {
                    "type": "array",
                    "items": _NUM,
                    "minItems": 3,
                    "maxItems": 3,
                },
                "evaluations": _COUNT,
                "interrupted": _BOOL,
                "quality": _nullable(QUALITY),
                # the independent parts searched together (kanoa.parts), when several
                "parts": {
                    "type": "array",
                    "items": _object({"robots": _COUNT, "instances": _COUNT}),
                },
                "recombined": _COUNT,
            },
            optional=("evaluations", "interrupted", "quality", "parts", "recombined"),
        ),
    ),
    "/timing": ("kanoa.Timing", _object({"stage": _STR, "seconds": _SECONDS})),
    "/usage": (
        "kanoa.Usage",
        _object({"cpu_seconds": _SECONDS, "peak_memory_mb": {"type": "number", "minimum": 0}}),
    ),
    "/error": (
        "kanoa.Error",
        _object(
            {"stage": _STR, "message": _STR, "kind": _STR, "detail": _STR},
            optional=("detail",),
        ),
    ),
}

TOPICS: dict[str, dict[str, Any]] = {
    topic: {"$schema": DIALECT, "title": name, **schema}
    for topic, (name, schema) in _TOPIC_SCHEMAS.items()
}
SCHEMA_NAMES: dict[str, str] = {topic: name for topic, (name, _) in _TOPIC_SCHEMAS.items()}

# Rare messages that close a stage: flushed at once so a crash never loses them.
FLUSH_TOPICS = frozenset(
    {"/run", "/problem", "/distances", "/generation", "/front", "/usage", "/error"}
)


# ---- fast validation
#
# jsonschema takes ~0.4 ms for one /evaluation message, which would make recording the
# bottleneck of a fast search; fastjsonschema compiles the same schemas into Python code that
# takes ~0.01 ms. jsonschema stays the authority: it explains every refusal (and overrules the
# compiled code should they ever disagree), and validate_run uses it alone. `format` is an
# annotation in draft 2020-12 (jsonschema does not assert it by default), so the compiled
# validators do not assert it either.

_ANNOTATED_FORMATS = {"date-time": lambda value: True}
_VALIDATORS = {topic: Draft202012Validator(schema) for topic, schema in TOPICS.items()}
_FAST = {
    topic: fastjsonschema.compile(schema, formats=_ANNOTATED_FORMATS)
    for topic, schema in TOPICS.items()
}


def _valid(topic: str, message: Any) -> bool:
    """Whether the compiled validator of `topic` accepts `message`."""
    try:
        _FAST[topic](message)
    except fastjsonschema.JsonSchemaException:
        return False
    return True


# ---- errors and paths


class RecordError(Exception):
    """A file that cannot be read, written or recovered: one line naming the file."""

    def __init__(self, path: Path | str, message: str) -> None:
        self.path = Path(path)
        self.message = _one_line(message)
        super().__init__(f"{self.path}: {self.message}")


class MessageError(ValueError):
    """A message that its topic's schema refuses (or an unknown topic): a programming mistake."""


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _base(path: Path) -> str:
    name = path.name
    for suffix in (".partial", ".mcap"):
        name = name.removesuffix(suffix)
    return name


def partial_path(path: Path) -> Path:
    """Where a recording of `path` is written until it is finished."""
    return path.with_name(path.name + ".partial")


def failed_path(path: Path) -> Path:
    return path.with_name(_base(path) + ".failed.mcap")


def recovered_path(path: Path) -> Path:
    """The default destination of recovering `path` (NAME.mcap or NAME.mcap.partial)."""
    return path.with_name(_base(path) + ".recovered.mcap")


def unique_path(path: Path) -> Path:
    """`path`, or NAME-2.EXT, NAME-3.EXT, ... : the first that does not exist (never clobber)."""
    if not path.exists():
        return path
    head, dot, tail = path.name.partition(".")
    k = 2
    while True:
        candidate = path.with_name(f"{head}-{k}{dot}{tail}")
        if not candidate.exists():
            return candidate
        k += 1


_unique = unique_path


def rename_new(src: Path, dst: Path) -> None:
    """Rename `src` to `dst`, which must not exist: FileExistsError rather than replace it
    (a hard link fails on an existing name atomically; where links are refused, a check)."""
    try:
        os.link(src, dst)
    except FileExistsError:
        raise
    except OSError:
        if dst.exists() or dst.is_symlink():
            raise FileExistsError(errno.EEXIST, "exists", str(dst)) from None
        os.rename(src, dst)
        return
    os.unlink(src)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse to fsync directories; the rename is done anyway
    finally:
        os.close(fd)


# ---- writing


class _DirectFile:
    """The file the Writer writes to, passed through to the OS. mcap wraps a raw file in a
    BufferedWriter, which would hold finished chunks back from the disk until it fills."""

    def __init__(self, raw: io.FileIO) -> None:
        self._raw = raw
        self._pos = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data).cast("B")
        size = len(view)
        while view:
            n = self._raw.write(view)
            view = view[n or 0 :]
        self._pos += size
        return size

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass  # nothing is held back

    def fileno(self) -> int:
        return self._raw.fileno()

    def close(self) -> None:
        self._raw.close()


_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}


class Recorder:
    """Writes one run. Use `Recorder.create`; also a context manager (finish on success,
    abort on an exception, which then propagates)."""

    def __init__(
        self,
        path: Path,
        stream: _DirectFile,
        writer: Writer,
        channels: dict[str, int],
        *,
        flush_interval: float | None,
    ) -> None:
        self.path = path
        self.partial = partial_path(path)
        self.final_path: Path | None = None  # where the file went once closed
        self.counts: dict[str, int] = dict.fromkeys(channels, 0)
        self._stream = stream
        self._writer = writer
        self._channels = channels
        self._flush_interval = flush_interval
        self._last_flush = time.monotonic()
        self._last_time = 0
        self._lock = threading.RLock()  # the mcap Writer is not thread-safe
        self._started = time.time_ns()

    @classmethod
    def create(
        cls,
        path: Path | str,
        *,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        flush_interval: float | None = 1.0,
        allow_existing: bool = False,
    ) -> Recorder:
        """Start recording `path` (written as PATH.partial until `finish`). Refuses when its
        partial exists (an interrupted recording must be recovered first, `salvage`), and when
        `path` exists unless `allow_existing`: then the caller moves that file away before
        `finish`, which never replaces a file (a finished run is never overwritten)."""
        path = Path(path)
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}")
        partial = partial_path(path)
        if path.exists() and not allow_existing:
            raise RecordError(path, "already recorded; refusing to overwrite it")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            # Exclusive create: two recorders never share a file. Unbuffered, so every record
            # the Writer emits (a finished chunk, an attachment) reaches the OS at once and a
            # killed process loses only the chunk still being built in memory. It stays open as
            # long as the Recorder, so no context manager.
            stream = _DirectFile(open(partial, "xb", buffering=0))  # noqa: SIM115
        except FileExistsError:
            raise RecordError(
                partial,
                "an interrupted recording is in the way; recover it first (kanoa recover)",
            ) from None
        except OSError as e:
            raise RecordError(partial, f"cannot create: {e.strerror or e}") from None
        try:
            writer = Writer(
                stream,
                chunk_size=chunk_size,
                compression=_COMPRESSION[compression],
                enable_crcs=True,
            )
            writer.start(profile=PROFILE, library=LIBRARY)
        except OSError as e:
            stream.close()
            raise RecordError(partial, f"cannot write: {e.strerror or e}") from None
        channels = {}
        for topic, schema in TOPICS.items():
            sid = writer.register_schema(
                name=SCHEMA_NAMES[topic],
                encoding="jsonschema",
                data=json.dumps(schema, separators=(",", ":")).encode(),
            )
            channels[topic] = writer.register_channel(
                topic=topic, message_encoding="json", schema_id=sid
            )
        # The magic and header are on disk already (unbuffered): a crash leaves a recognisable
        # file.
        return cls(path, stream, writer, channels, flush_interval=flush_interval)

    # -- writing

    @property
    def closed(self) -> bool:
        return self.final_path is not None

    def _check_open(self) -> None:
        if self.closed:
            raise RecordError(self.path, "the recording is closed")

    def _next_time(self, wanted: int | None = None) -> int:
        # Strictly increasing log times: readers order by them and recovery is checked by them.
        t = max(time.time_ns() if wanted is None else wanted, self._last_time + 1)
        self._last_time = t
        return t

    def write(self, topic: str, message: Mapping[str, Any], log_time_ns: int | None = None) -> int:
        """Validate and record one message; returns its log time. A `log_time_ns` not after
        the last one is moved to just after it (and kept as the publish time)."""
        validator = _VALIDATORS.get(topic)
        if validator is None:
            raise MessageError(f"unknown topic {topic!r}; the topics are {', '.join(TOPICS)}")
        try:
            data = json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
        except (TypeError, ValueError) as e:
            raise MessageError(f"{topic} message is not plain JSON: {e}") from None
        # What is validated is what a reader decodes (tuples become lists, and so on).
        decoded = json.loads(data)
        error = None if _valid(topic, decoded) else best_match(validator.iter_errors(decoded))
        if error is not None:
            where = "/".join(str(p) for p in error.absolute_path) or "(message)"
            text = _one_line(f"{topic} message refused at {where}: {error.message}")
            raise MessageError(text if len(text) <= 300 else text[:297] + "...")
        if log_time_ns is not None and (type(log_time_ns) is not int or log_time_ns < 0):
            raise MessageError(f"log_time_ns must be a non-negative int, got {log_time_ns!r}")
        with self._lock:
            self._check_open()
            t = self._next_time(log_time_ns)
            self._writer.add_message(
                self._channels[topic],
                log_time=t,
                publish_time=t if log_time_ns is None else log_time_ns,
                data=data,
                sequence=self.counts[topic],
            )
            self.counts[topic] += 1
            due = (
                self._flush_interval is not None
                and time.monotonic() - self._last_flush >= self._flush_interval
            )
            if topic in FLUSH_TOPICS or due:
                self.flush()
        return t

    def flush(self) -> None:
        """End the open chunk and hand everything to the OS (a killed process loses nothing
        written before)."""
        with self._lock:
            self._check_open()
            self._writer.flush()
            self._last_flush = time.monotonic()

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        """Attach a file (the problem file, say); written outside chunks, on disk at once."""
        if not isinstance(data, bytes | bytearray | memoryview):
            raise TypeError(f"attachment {name!r}: data must be bytes")
        with self._lock:
            self._check_open()
            t = self._next_time()
            self._writer.add_attachment(
                create_time=t, log_time=t, name=name, media_type=media_type, data=bytes(data)
            )
            self._stream.flush()

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A named string -> string metadata record, on disk at once."""
        if name == RECORDING:
            raise MessageError(f"metadata name {RECORDING!r} is reserved for the recorder")
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise MessageError(f"metadata {name!r}: keys and values must be strings: {bad}")
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, dict(data))
            self._stream.flush()

    # -- closing

    def finish(self) -> Path:
        """Close the file and rename it into place; returns the final path."""
        with self._lock:
            if self.final_path is not None:
                return self.final_path
            return self._close(self.path, "finished", {})

    def abort(self, reason: str, *, stage: str = "run", kind: str = "aborted") -> Path:
        """Record `reason` on /error, then finish into NAME.failed.mcap (NAME-2.failed.mcap
        if that exists); returns that path."""
        with self._lock:
            if self.final_path is not None:
                return self.final_path
            message = _one_line(reason) or "aborted"
            with contextlib.suppress(Exception):  # the error record is best effort, the file not
                self.write("/error", {"stage": stage, "message": message, "kind": kind})
            return self._close(_unique(failed_path(self.path)), "aborted", {"reason": message})

    def _close(self, target: Path, status: str, extra: dict[str, str]) -> Path:
        try:
            self._writer.add_metadata(
                RECORDING,
                {
                    "format": FORMAT,
                    "status": status,
                    "started_ns": str(self._started),
                    "finished_ns": str(time.time_ns()),
                    "messages": str(sum(self.counts.values())),
                    "host": socket.gethostname(),
                    **extra,
                },
            )
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            rename_new(self.partial, target)
        except OSError as e:
            self._stream.close()
            self.final_path = self.partial
            reason = f"{target.name} exists" if isinstance(e, FileExistsError) else str(e)
            raise RecordError(
                self.partial, f"could not finish ({reason}); the partial is kept"
            ) from e
        _fsync_dir(target.parent)
        self.final_path = target
        return target

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.closed:
            return
        if exc is None:
            self.finish()
        else:
            kind = "interrupted" if isinstance(exc, KeyboardInterrupt) else exc_type.__name__
            self.abort(f"{exc_type.__name__}: {exc}" if str(exc) else exc_type.__name__, kind=kind)


# ---- message builders from kanoa objects (duck-typed: importing them would pull in pymoo)


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else x


def _plain(value: Any) -> Any:
    """Frozen dataclasses to JSON values: no `pos` fields, tuples as lists, infinities null."""
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value) if f.name != "pos"}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return _finite(value)
    return value


def problem_to_json(problem: Any) -> dict[str, Any]:
    """A `kanoa.problem.Problem` as plain JSON (the /problem `problem` field)."""
    tasks = []
    for t in problem.tasks:
        kind = "compound" if hasattr(t, "subtasks") else "atomic"
        tasks.append({"kind": kind, **_plain(t)})
    return {
        "name": problem.name,
        "locations": _plain(problem.locations),
        "paths": _plain(problem.paths),
        "obstacles": _plain(problem.obstacles),
        "tasks": tasks,
        "robots": _plain(problem.robots),
        "mission": _plain(problem.mission),
        "constraints": _plain(problem.constraints),
    }


def problem_from_json(data: Mapping[str, Any], file: str = "<recorded>") -> Problem:
    """The `kanoa.problem.Problem` of a /problem `problem` field: the inverse of
    `problem_to_json` (source positions are not recorded, so they stay empty)."""
    # Imported here: kanoa.problem is light, but recording never needs it.
    from kanoa import problem as kp

    def bound(value: float | None, unbounded: float) -> float:
        return unbounded if value is None else float(value)  # null stands for an infinity

    def task(t: Mapping[str, Any]) -> Any:
        if t["kind"] == "compound":
            return kp.CompoundTask(
                t["name"],
                tuple(t["subtasks"]),
                t["location"],
                t["critical"],
                t["ordered"],
                t["consecutive"],
                t["description"],
            )
        return kp.AtomicTask(
            t["name"], t["robots_needed"], t["location"], t["critical"], t["description"]
        )

    c = data["constraints"]
    constraints = kp.Constraints(
        time_available=c["time_available"],
        max_idle=c["max_idle"],
        all_deployed=c["all_deployed"],
        areas=tuple(
            kp.Area(
                a["robot"],
                a["axis"],
                bound(a["low"], -math.inf),
                bound(a["high"], math.inf),
                a["low_strict"],
                a["high_strict"],
            )
            for a in c["areas"]
        ),
        assignments=tuple(kp.Assignment(a["task"], a["robot"]) for a in c["assignments"]),
        task_limits=tuple(kp.TaskLimit(t["robot"], t["limit"]) for t in c["task_limits"]),
        min_success=c["min_success"],
        allocations=c["allocations"],
        population=c["population"],
        evaluations=c["evaluations"],
    )
    return kp.Problem(
        name=data["name"],
        locations=tuple(
            kp.Location(x["name"], float(x["x"]), float(x["y"]), x["description"])
            for x in data["locations"]
        ),
        paths=tuple(kp.Path(p["source"], p["target"], float(p["distance"])) for p in data["paths"]),
        obstacles=tuple(
            kp.Obstacle(o["name"], float(o["x0"]), float(o["y0"]), float(o["x1"]), float(o["y1"]))
            for o in data["obstacles"]
        ),
        tasks=tuple(task(t) for t in data["tasks"]),
        robots=tuple(
            kp.Robot(
                r["name"],
                r["start"],
                float(r["velocity"]),
                tuple(
                    kp.Capability(k["task"], float(k["time"]), float(k["success"]))
                    for k in r["capabilities"]
                ),
            )
            for r in data["robots"]
        ),
        mission=tuple(
            kp.MissionTask(
                m["name"],
                m["task"],
                m["form"],
                m["location"],
                None if m["locations"] is None else tuple(m["locations"]),
                m["criticality"],
                m["description"],
            )
            for m in data["mission"]
        ),
        constraints=constraints,
        file=file,
    )


def problem_message(problem: Any, text: bytes | None = None) -> dict[str, Any]:
    """The /problem message; `text`: the file's bytes, for its sha256."""
    out: dict[str, Any] = {
        "name": problem.name,
        "file": str(problem.file),
        "problem": problem_to_json(problem),
    }
    if text is not None:
        out["sha256"] = hashlib.sha256(text).hexdigest()
    return out


def distances_message(distances: Any) -> dict[str, Any]:
    """A `kanoa.world.Distances` table as the /distances message."""
    return {
        "distances": [
            {"from": a, "to": b, "distance": d, "source": distances.source.get((a, b), "given")}
            for (a, b), d in sorted(distances.table.items())
        ]
    }


def _lists(pairs: Any) -> dict[str, list[str]]:
    """Allocation (.robots), Orders (.sequences) or a mapping, as {name: [names]}."""
    if hasattr(pairs, "sequences"):
        pairs = pairs.sequences
    elif hasattr(pairs, "robots") and not isinstance(pairs, Mapping):
        pairs = pairs.robots
    items = pairs.items() if isinstance(pairs, Mapping) else pairs
    return {str(k): list(v) for k, v in items}


def _objectives(o: Any) -> dict[str, float] | None:
    if o is None:
        return None
    if isinstance(o, Sequence):
        o = dict(zip(("failure_probability", "idle", "travel"), o, strict=True))
    if isinstance(o, Mapping):
        return {k: float(o[k]) for k in ("failure_probability", "idle", "travel")}
    return {
        "failure_probability": float(o.failure_probability),
        "idle": float(o.idle),
        "travel": float(o.travel),
    }


def allocation_message(index: int, allocation: Any, clusters: Iterable[Any]) -> dict[str, Any]:
    """`clusters`: kanoa.cluster.Cluster objects (or robot-name sequences)."""
    return {
        "index": index,
        "allocation": _lists(allocation),
        "clusters": [list(getattr(c, "robots", c)) for c in clusters],
    }


def model_message(cluster_result: Any) -> dict[str, Any]:
    """A `kanoa.evaluate.ClusterResult` (a model that was built and checked) as /model."""
    r = cluster_result.result
    return {
        "hash": cluster_result.model_hash,
        "cluster": list(cluster_result.cluster.robots),
        "instances": list(cluster_result.cluster.instances),
        "text": cluster_result.model.text,
        "state_bound": cluster_result.model.state_bound,
        "states": r.states,
        "transitions": r.transitions,
        "choices": r.choices,
        "build_time": r.build_time,
        "check_time": r.check_time,
        "status": r.status,
        "message": r.message,
        "feasible": min(max(r.feasible, 0.0), 1.0),  # Storm's values may overshoot by 1 ulp
        "success": min(max(r.success, 0.0), 1.0),
        "idle": _finite(r.idle),
        "travel": _finite(r.travel),
    }


def evaluation_message(candidate: Any) -> dict[str, Any]:
    """A `kanoa.search.Candidate` as /evaluation."""
    ev = candidate.evaluation
    return {
        "index": candidate.index,
        "generation": candidate.generation,
        "genes": [float(g) for g in candidate.genes],
        "feasible": bool(candidate.feasible),
        "objectives": _objectives(candidate.objectives),
        "reason": candidate.reason,
        "cache_hits": candidate.cached_clusters,
        "clusters": candidate.clusters,
        "seconds": candidate.seconds,
        "models": [] if ev is None else [c.model_hash for c in ev.clusters],
        "orders": _lists(candidate.orders),
    }


def generation_message(stats: Any, quality: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A `kanoa.search.GenerationStats` as /generation (with its front's quality, if known)."""
    extra = {} if quality is None else {"quality": dict(quality)}
    return {
        **extra,
        "generation": stats.generation,
        "evaluations": stats.evaluations,
        "feasible": stats.feasible,
        "front_size": stats.front_size,
        "hypervolume": stats.hypervolume,
        "best": _objectives(stats.best),
        "cache_hits": stats.cache_hits,
        "cache_lookups": stats.cache_lookups,
        "seconds": stats.seconds,
    }


def front_message(
    front: Sequence[Any],
    plans: Sequence[Any],
    hypervolume: float,
    reference_point: Sequence[float],
    **extra: Any,
) -> dict[str, Any]:
    """The front's candidates with their plans (`kanoa.plan.Plan` or plan dicts or None)."""
    points = []
    for cand, plan in zip(front, plans, strict=True):
        points.append(
            {
                "objectives": _objectives(cand.objectives),
                "allocation": _lists(cand.allocation),
                "orders": _lists(cand.orders),
                "plan": plan.to_json() if hasattr(plan, "to_json") else plan,
            }
        )
    return {
        "points": points,
        "hypervolume": hypervolume,
        "reference_point": [float(x) for x in reference_point],
        **extra,
    }


# ---- low-level reading


_RECORD_TYPES: dict[int, Any] = {
    Opcode.HEADER: Header,
    Opcode.FOOTER: Footer,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.MESSAGE: Message,
    Opcode.CHUNK: Chunk,
    Opcode.MESSAGE_INDEX: MessageIndex,
    Opcode.CHUNK_INDEX: ChunkIndex,
    Opcode.ATTACHMENT: Attachment,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex,
    Opcode.STATISTICS: Statistics,
    Opcode.METADATA: Metadata,
    Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.SUMMARY_OFFSET: SummaryOffset,
    Opcode.DATA_END: DataEnd,
}


class _Damage(Exception):
    """Where and why sequential reading had to stop."""

    def __init__(self, offset: int, reason: str) -> None:
        self.offset = offset
        self.reason = reason
        super().__init__(f"{reason} at byte {offset}")


def _parse(opcode: int, body: bytes) -> Any:
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    record = _RECORD_TYPES[opcode].read(stream)
    if opcode == Opcode.ATTACHMENT:
        # The reader skips the attachment CRC; check it, so a damaged attachment is not kept.
        (crc,) = struct.unpack("<I", body[-4:])
        if crc and crc != zlib.crc32(body[:-4]):
            raise ValueError("attachment CRC mismatch")
    return record


def _records(f: IO[bytes], size: int) -> Iterator[tuple[int, int, Any]]:
    """(offset, opcode, record) of the records after the magic, in file order; raises _Damage
    at the first record that is cut off, has an impossible length or does not parse."""
    offset = len(MAGIC)
    f.seek(offset)
    while offset < size:
        head = f.read(9)
        if len(head) < 9:
            raise _Damage(offset, "truncated in a record header")
        opcode, length = struct.unpack("<BQ", head)
        name = _RECORD_TYPES.get(opcode)
        if name is None:
            # Our writer never writes other records; an unknown opcode is damage, not extension.
            raise _Damage(offset, f"unknown record opcode 0x{opcode:02x}")
        kind = name.__name__
        if length > size - offset - 9:
            raise _Damage(offset, f"truncated in a {kind} record")
        body = f.read(length)
        try:
            record = _parse(opcode, body)
        except Exception as e:  # any parse failure means a damaged record
            raise _Damage(offset, f"damaged {kind} record ({type(e).__name__}: {e})") from None
        yield offset, opcode, record
        offset += 9 + length
        if opcode == Opcode.FOOTER:
            return


def _sniff(path: Path) -> int:
    """The file's size; RecordError unless it exists and starts with the MCAP magic."""
    try:
        size = path.stat().st_size
        if path.is_dir():
            raise RecordError(path, "is a directory, not an MCAP file")
        with open(path, "rb") as f:
            start = f.read(len(MAGIC))
    except FileNotFoundError:
        raise RecordError(path, "no such file") from None
    except OSError as e:
        raise RecordError(path, f"cannot read: {e.strerror or e}") from None
    if size == 0:
        raise RecordError(path, "empty file, not an MCAP file")
    if start != MAGIC[: len(start)]:
        raise RecordError(path, f"not an MCAP file (starts with {start[:8]!r})")
    if len(start) < len(MAGIC):
        raise RecordError(path, f"truncated MCAP file ({size} bytes, not even the magic)")
    return size


def _check_complete(path: Path) -> tuple[int, Footer]:
    """RecordError unless the file ends with a footer and magic and its summary's CRC holds."""
    size = _sniff(path)
    with open(path, "rb") as f:
        if size >= len(MAGIC) * 2 + _FOOTER_RECORD:
            f.seek(size - len(MAGIC) - _FOOTER_RECORD)
            tail = f.read()
        else:
            tail = b""
        if tail[-len(MAGIC) :] != MAGIC or tail[:9] != struct.pack("<BQ", Opcode.FOOTER, 20):
            raise RecordError(
                path,
                "truncated MCAP file (no footer: the writer stopped before finish); "
                "kanoa recover keeps its complete chunks",
            )
        footer = Footer.read(ReadDataStream(io.BytesIO(tail[9:29])))
        footer_at = size - len(MAGIC) - _FOOTER_RECORD
        start = footer.summary_start
        if start and not len(MAGIC) <= start <= footer_at:
            raise RecordError(path, "corrupt MCAP file (summary offset outside the file)")
        if footer.summary_crc and start:
            f.seek(start)
            covered = f.read(footer_at + 25 - start)  # summary, footer opcode/length/offsets
            if zlib.crc32(covered) != footer.summary_crc:
                raise RecordError(path, "corrupt MCAP file (summary CRC mismatch)")
    return size, footer


def is_complete(path: Path | str) -> bool:
    """Whether the file was finished: footer present, summary readable (for resume)."""
    path = Path(path)
    try:
        _, footer = _check_complete(path)
        if not footer.summary_start:
            return False
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        return summary is not None and summary.statistics is not None
    except RecordError:
        return False
    except Exception:  # any failure to read the summary means "not complete"
        return False


# ---- reading complete files


@dataclass(frozen=True)
class RunAttachment:
    name: str
    media_type: str
    data: bytes
    log_time: int


@dataclass(frozen=True)
class Run:
    path: Path
    messages: dict[str, list[dict[str, Any]]]  # topic -> decoded messages in log-time order
    attachments: dict[str, RunAttachment]
    metadata: dict[str, dict[str, str]]
    log_times: dict[str, list[int]] = field(repr=False, default_factory=dict)

    @property
    def status(self) -> str | None:
        """finished, aborted or recovered (None for a file not written by a Recorder)."""
        return self.metadata.get(RECORDING, {}).get("status")

    def __getitem__(self, topic: str) -> list[dict[str, Any]]:
        return self.messages.get(topic, [])

    def counts(self) -> dict[str, int]:
        return {t: len(m) for t, m in self.messages.items()}


def _read_all(path: Path) -> tuple[Any, list[tuple[Schema | None, Channel, Message]], Run]:
    _check_complete(path)
    messages: dict[str, list[dict[str, Any]]] = {}
    times: dict[str, list[int]] = {}
    raw = []
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise RecordError(path, "corrupt MCAP file (no summary statistics)")
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                raw.append((schema, channel, message))
                try:
                    decoded = json.loads(message.data)
                except ValueError as e:
                    raise RecordError(
                        path, f"corrupt message on {channel.topic} (not JSON: {e})"
                    ) from None
                messages.setdefault(channel.topic, []).append(decoded)
                times.setdefault(channel.topic, []).append(message.log_time)
            attachments = {}
            for index in summary.attachment_indexes:
                # Read through the index by hand: mcap's reader skips the attachment CRC.
                f.seek(index.offset)
                opcode, length = struct.unpack("<BQ", f.read(9))
                if opcode != Opcode.ATTACHMENT or length != index.length - 9:
                    raise RecordError(
                        path, f"corrupt MCAP file (bad attachment index {index.name})"
                    )
                a = _parse(opcode, f.read(length))
                attachments[a.name] = RunAttachment(a.name, a.media_type, a.data, a.log_time)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except RecordError:
        raise
    except Exception as e:  # mcap, zstd, lz4 and struct all raise their own
        raise RecordError(path, f"corrupt MCAP file ({type(e).__name__}: {e})") from None
    expected = summary.statistics.message_count
    if len(raw) != expected:
        raise RecordError(
            path, f"corrupt MCAP file ({len(raw)} messages readable, the summary counts {expected})"
        )
    return summary, raw, Run(path, messages, attachments, metadata, times)


def read_run(path: Path | str) -> Run:
    """Every message, attachment and metadata record of a complete file; RecordError (one line)
    for a missing, foreign, truncated or corrupt file."""
    return _read_all(Path(path))[2]


# What readers take from a recording's /run message (replay rebuilds the variant from them,
# report labels its rows): keys the Recorder has always written. The rest vary by version.
_RUN_KEYS = ("sweep", "variant", "params", "seed")


def _json_type(value: Any) -> str:
    for kind, name in (
        (bool, "a boolean"),  # before int: a boolean is an int to Python
        (int, "an integer"),
        (float, "a number"),
        (str, "a string"),
        (list, "an array"),
        (dict, "an object"),
    ):
        if isinstance(value, kind):
            return name
    return "null"


def _run_problem(message: Any) -> str | None:
    """What a /run message lacks for the readers of a recording; None when it is usable."""
    if not isinstance(message, dict):
        return f"its /run message is {_json_type(message)}, not an object"
    missing = [k for k in _RUN_KEYS if k not in message]
    if missing:
        return "its /run message has no " + ", ".join(repr(k) for k in missing)
    properties = TOPICS["/run"]["properties"]
    for key in _RUN_KEYS:
        wanted = properties[key]["type"]
        if not Draft202012Validator.TYPE_CHECKER.is_type(message[key], wanted):
            article = "an" if wanted[0] in "aeiou" else "a"
            return f"its /run {key!r} is {_json_type(message[key])}, not {article} {wanted}"
    return None


def read_recording(path: Path | str) -> Run:
    """read_run of a file a kanoa Recorder wrote: a sound MCAP file without kanoa.recording
    metadata or a usable /run message is a RecordError "not a kanoa recording (...)" too."""
    run = read_run(path)
    if run.status is None:
        raise RecordError(run.path, f"not a kanoa recording (no {RECORDING} metadata)")
    if not run["/run"]:
        raise RecordError(run.path, "not a kanoa recording (no /run message)")
    for message in run["/run"]:
        problem = _run_problem(message)
        if problem is not None:
            raise RecordError(run.path, f"not a kanoa recording ({problem})")
    return run


@functools.lru_cache(maxsize=64)
def _file_validator(data: bytes) -> Any:
    """The jsonschema validator of a schema text found in a file (checking a schema is slow,
    and every file of a sweep carries the same ones)."""
    doc = json.loads(data)
    cls = validator_for(doc, default=Draft202012Validator)
    cls.check_schema(doc)
    return cls(doc)


def validate_run(path: Path | str) -> list[str]:
    """Problems of a complete file: every message checked against the schema registered in the
    file, channel encodings, per-channel sequences and increasing log times. [] when sound."""
    path = Path(path)
    summary, raw, _ = _read_all(path)
    problems: list[str] = []
    validators: dict[int, Any] = {}
    for cid, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        if channel.message_encoding != "json":
            problems.append(f"{channel.topic}: message encoding {channel.message_encoding!r}")
        if schema is None:
            problems.append(f"{channel.topic}: no schema")
            continue
        if schema.encoding != "jsonschema":
            problems.append(f"{channel.topic}: schema encoding {schema.encoding!r}")
            continue
        try:
            validators[cid] = _file_validator(bytes(schema.data))
        except (ValueError, SchemaError) as e:
            problems.append(f"{channel.topic}: invalid schema: {_one_line(e)[:200]}")
    last_time: int | None = None
    sequences: dict[int, int] = {}
    for _, channel, message in raw:
        seq = sequences.get(channel.id, 0)
        where = f"{channel.topic} #{seq}"
        if message.sequence != seq:
            problems.append(f"{where}: sequence {message.sequence}, expected {seq}")
        sequences[channel.id] = seq + 1
        if last_time is not None and message.log_time <= last_time:
            problems.append(f"{where}: log time {message.log_time} not after {last_time}")
        last_time = message.log_time
        validator = validators.get(channel.id)
        if validator is None:
            continue
        error = best_match(validator.iter_errors(json.loads(message.data)))
        if error is not None:
            at = "/".join(str(p) for p in error.absolute_path) or "(message)"
            problems.append(_one_line(f"{where}: at {at}: {error.message}")[:300])
    return problems


def resume_info(path: Path | str) -> dict[str, Any] | None:
    """The /run message of a complete, *finished* recording (compare its params, versions and
    commit to decide a variant is done); None for anything else (missing, partial, aborted,
    recovered, unreadable)."""
    path = Path(path)
    if not is_complete(path):
        return None
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            status = {m.name: m.metadata for m in reader.iter_metadata()}.get(RECORDING, {})
            if status.get("status") != "finished":
                return None
            for _, _, message in reader.iter_messages(topics=["/run"]):
                return json.loads(message.data)
    except Exception:  # an unreadable file is simply not done
        return None
    return None


# ---- recovery


@dataclass(frozen=True)
class RecoveryReport:
    src: Path
    dst: Path | None  # None when there was nothing to write (salvage of an empty partial)
    messages: dict[str, int]  # topic -> messages kept
    chunks: int  # complete chunks kept
    attachments: int
    metadata: int
    stopped_at: int | None  # byte offset of the first unreadable record; None: read to the end
    reason: str  # why reading stopped

    @property
    def total(self) -> int:
        return sum(self.messages.values())

    def __str__(self) -> str:
        kept = ", ".join(f"{t} {n}" for t, n in self.messages.items()) or "none"
        where = (
            "read to the end" if self.stopped_at is None else f"stopped at byte {self.stopped_at}"
        )
        return _one_line(
            f"{self.src} -> {self.dst}: kept {self.total} messages ({kept}) in {self.chunks} "
            f"chunks, {self.attachments} attachments, {self.metadata} metadata; {where}: "
            f"{self.reason}"
        )


@contextlib.contextmanager
def making_folders(folder: Path, target: Path | str) -> Iterator[None]:
    """Make `folder` and the folders missing above it, to write `target` in; the ones made here
    are removed again (when still empty) if the block raises, so a failed write leaves no empty
    folder behind. RecordError naming `target` when a file stands where a folder should be or
    a folder cannot be made; nothing is made then."""
    missing: list[Path] = []
    above = folder
    try:
        while not above.is_dir() and above != above.parent:
            if above.exists():
                raise RecordError(target, f"{above} is a file, so no folder can be made under it")
            if above.is_symlink():
                raise RecordError(target, f"{above} is a broken symbolic link, not a folder")
            missing.append(above)
            above = above.parent
    except OSError as e:  # a folder above that cannot be looked into
        raise RecordError(target, f"cannot look into {above}: {e.strerror or e}") from None
    created: list[Path] = []
    try:
        for p in reversed(missing):
            try:
                p.mkdir()
            except OSError as e:
                if isinstance(e, FileExistsError) and p.is_dir():
                    continue  # made meanwhile by someone else: theirs, not removed
                why = e.strerror or e
                raise RecordError(target, f"cannot make the folder {p}: {why}") from None
            created.append(p)
        yield
    except BaseException:
        for p in reversed(created):
            with contextlib.suppress(OSError):
                p.rmdir()
        raise


def recover(src: Path | str, dst: Path | str, *, overwrite: bool = False) -> RecoveryReport:
    """Rewrite a truncated or partial recording into `dst` (atomically), keeping every complete
    chunk with its schemas and channels, every attachment and metadata record before the first
    damaged record. `src` is only read. RecordError for a foreign file or a bad destination
    (a folder, one under a file, one that cannot be written); nothing is left behind then."""
    src, dst = Path(src), Path(dst)
    size = _sniff(src)
    if dst.is_dir():
        raise RecordError(dst, "is a folder; give the name of the file to write (NAME.mcap)")
    if (dst.exists() or dst.is_symlink()) and (dst.resolve() == src.resolve() or not overwrite):
        raise RecordError(dst, "exists; refusing to overwrite it")
    with making_folders(dst.parent, dst):
        try:
            fd, tmp_name = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".tmp", dir=dst.parent)
        except OSError as e:
            raise RecordError(dst, f"cannot write in {dst.parent}: {e.strerror or e}") from None
        tmp = Path(tmp_name)
        try:
            with open(src, "rb") as f, os.fdopen(fd, "wb") as out:
                report = _copy_records(src, dst, f, size, out)
                out.flush()
                os.fsync(out.fileno())
            try:
                # Not os.replace: a file that appeared at `dst` meanwhile is not ours to replace.
                (os.replace if overwrite else rename_new)(tmp, dst)
            except FileExistsError:
                raise RecordError(
                    dst, "exists (it appeared meanwhile); refusing to overwrite it"
                ) from None
            _fsync_dir(dst.parent)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return report


class _Copier:
    """Re-registers schemas and channels on first sight and copies messages to a new Writer."""

    def __init__(self, out: IO[bytes]) -> None:
        self.out = out
        self.writer: Writer | None = None
        self.header = Header(profile="", library=LIBRARY)
        self.schemas: dict[int, int] = {}  # source id -> new id
        self.channels: dict[int, tuple[int, str]] = {}  # source id -> (new id, topic)
        self.counts: dict[str, int] = {}
        self.orphans = 0

    def start(self, compression: str) -> Writer:
        if self.writer is None:
            self.writer = Writer(
                self.out, compression=_COMPRESSION.get(compression, CompressionType.ZSTD)
            )
            self.writer.start(profile=self.header.profile, library=self.header.library)
        return self.writer

    def apply(self, records: Iterable[Any], compression: str = "zstd") -> None:
        w = self.start(compression)
        for r in records:
            if isinstance(r, Schema):
                if r.id not in self.schemas:
                    self.schemas[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel):
                if r.id not in self.channels:
                    sid = self.schemas.get(r.schema_id, 0)
                    cid = w.register_channel(r.topic, r.message_encoding, sid, dict(r.metadata))
                    self.channels[r.id] = (cid, r.topic)
                    self.counts.setdefault(r.topic, 0)
            elif isinstance(r, Message):
                if r.channel_id not in self.channels:
                    self.orphans += 1  # no channel record survived: cannot be written
                    continue
                cid, topic = self.channels[r.channel_id]
                w.add_message(cid, r.log_time, r.data, r.publish_time, r.sequence)
                self.counts[topic] += 1


def _copy_records(src: Path, dst: Path, f: IO[bytes], size: int, out: IO[bytes]) -> RecoveryReport:
    copier = _Copier(out)
    chunks = attachments = metadata = 0
    compression = "zstd"
    stopped_at: int | None = None
    reason = "the file ends without a footer"
    source_status = "partial"
    try:
        for offset, opcode, record in _records(f, size):
            if opcode == Opcode.HEADER:
                copier.header = record
            elif opcode == Opcode.CHUNK:
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as e:  # zstd, lz4, CRC: the chunk is damaged
                    raise _Damage(offset, f"damaged chunk ({type(e).__name__}: {e})") from None
                compression = record.compression
                copier.apply(inner, compression)  # all or nothing: inner was read whole
                chunks += 1
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                copier.apply([record], compression)
            elif opcode == Opcode.ATTACHMENT:
                copier.start(compression).add_attachment(
                    record.create_time, record.log_time, record.name, record.media_type, record.data
                )
                attachments += 1
            elif opcode == Opcode.METADATA:
                if record.name == RECORDING:
                    source_status = record.metadata.get("status", source_status)
                    continue  # replaced by the recovered file's own status record
                copier.start(compression).add_metadata(record.name, dict(record.metadata))
                metadata += 1
            elif opcode == Opcode.DATA_END:
                # The summary that follows only repeats and indexes the data section.
                reason = "read the whole data section"
                break
        else:
            stopped_at = size  # ended cleanly between records, but before the data section did
    except _Damage as d:
        stopped_at, reason = d.offset, d.reason
    w = copier.start(compression)
    w.add_metadata(
        RECORDING,
        {
            "format": FORMAT,
            "status": "recovered",
            "source": src.name,
            "source_status": source_status,
            "stopped_at": "" if stopped_at is None else str(stopped_at),
            "reason": reason,
            "finished_ns": str(time.time_ns()),
        },
    )
    w.finish()
    if copier.orphans:
        reason += f"; {copier.orphans} messages without a channel record dropped"
    return RecoveryReport(
        src, dst, dict(copier.counts), chunks, attachments, metadata, stopped_at, reason
    )


def salvage(path: Path | str) -> RecoveryReport | None:
    """Clear the way for re-recording `path` after a crash: recover PATH.partial into
    NAME.recovered.mcap (or NAME-2.recovered.mcap, ...) and move the partial, kept byte for
    byte, to PATH.partial.interrupted (numbered likewise). None when there is no partial. A
    partial that holds no MCAP data at all (a crash before the first write) is only moved."""
    path = Path(path)
    partial = partial_path(path)
    if not partial.exists():
        return None
    kept = _unique(partial.with_name(partial.name + ".interrupted"))
    try:
        report = recover(partial, _unique(recovered_path(path)))
    except RecordError as e:
        if partial.stat().st_size >= len(MAGIC) and not e.message.startswith("truncated"):
            raise  # foreign bytes under our name: leave them for a human
        os.replace(partial, kept)
        return RecoveryReport(partial, None, {}, 0, 0, 0, 0, f"nothing recorded ({e.message})")
    os.replace(partial, kept)
    return report


def recover_command(src: str, dst: str | None = None, *, print_line: Any = print) -> int:
    """`kanoa recover SRC [DST]`: one line of report; exit 0, or 2 for a bad file or an existing
    DST. Without DST: NAME.recovered.mcap next to SRC (NAME-2.recovered.mcap, ... if taken)."""
    source = Path(src)
    try:
        report = recover(source, Path(dst) if dst else _unique(recovered_path(source)))
    except RecordError as e:
        print_line(f"error: {e}")
        return 2
    except OSError as e:  # what recover does not foresee (a disk full) is still one line
        print_line(f"error: {e.filename or dst or src}: {e.strerror or e}")
        return 2
    print_line(str(report))
    return 0


__all__ = [
    "FLUSH_TOPICS",
    "TOPICS",
    "MessageError",
    "RecordError",
    "Recorder",
    "RecoveryReport",
    "Run",
    "RunAttachment",
    "allocation_message",
    "distances_message",
    "evaluation_message",
    "failed_path",
    "front_message",
    "generation_message",
    "is_complete",
    "making_folders",
    "model_message",
    "partial_path",
    "problem_from_json",
    "problem_message",
    "problem_to_json",
    "read_recording",
    "read_run",
    "recover",
    "recover_command",
    "recovered_path",
    "resume_info",
    "salvage",
    "validate_run",
]
