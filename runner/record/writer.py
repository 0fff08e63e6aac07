"""Writing one recording: `Recorder` (see runner/record/__init__.py for the life of a file)."""

from __future__ import annotations

import contextlib
import io
import json
import os
import socket
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

from jsonschema.exceptions import best_match
from mcap.writer import CompressionType, Writer

from runner.record.paths import (
    MessageError,
    RecordError,
    failed_path,
    fsync_dir,
    one_line,
    partial_path,
    rename_new,
    unique_path,
)
from runner.record.topics import (
    FLUSH_TOPICS,
    FORMAT,
    LIBRARY,
    PROFILE,
    RECORDING,
    SCHEMA_NAMES,
    SCHEMA_VALIDATORS,
    TOPICS,
    fast_valid,
)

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


# the `compression` names a Recorder takes, and the MCAP writer's types
COMPRESSION_TYPES = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "": CompressionType.NONE,
}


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
        if compression not in COMPRESSION_TYPES:
            raise ValueError(f"compression must be one of {sorted(COMPRESSION_TYPES)}")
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
                compression=COMPRESSION_TYPES[compression],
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
        validator = SCHEMA_VALIDATORS.get(topic)
        if validator is None:
            raise MessageError(f"unknown topic {topic!r}; the topics are {', '.join(TOPICS)}")
        try:
            data = json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
        except (TypeError, ValueError) as e:
            raise MessageError(f"{topic} message is not plain JSON: {e}") from None
        # What is validated is what a reader decodes (tuples become lists, and so on).
        decoded = json.loads(data)
        error = None if fast_valid(topic, decoded) else best_match(validator.iter_errors(decoded))
        if error is not None:
            where = "/".join(str(p) for p in error.absolute_path) or "(message)"
            text = one_line(f"{topic} message refused at {where}: {error.message}")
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
            message = one_line(reason) or "aborted"
            with contextlib.suppress(Exception):  # the error record is best effort, the file not
                self.write("/error", {"stage": stage, "message": message, "kind": kind})
            return self._close(unique_path(failed_path(self.path)), "aborted", {"reason": message})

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
        fsync_dir(target.parent)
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
