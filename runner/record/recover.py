"""Recovery of a partial recording: every complete chunk copied into a new, finished file."""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Header,
    Message,
    Schema,
)
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from runner.files import umask
from runner.record.paths import (
    RecordError,
    fsync_dir,
    one_line,
    partial_path,
    recovered_path,
    rename_new,
    unique_path,
)
from runner.record.reader import RecordDamage, mcap_size, raw_records
from runner.record.topics import FORMAT, LIBRARY, MAGIC, RECORDING
from runner.record.writer import COMPRESSION_TYPES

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
        return one_line(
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
    size = mcap_size(src)
    if dst.is_dir():
        raise RecordError(dst, "is a folder; give the name of the file to write (NAME.mcap)")
    if (dst.exists() or dst.is_symlink()) and (dst.resolve() == src.resolve() or not overwrite):
        raise RecordError(dst, "exists; refusing to overwrite it")
    with making_folders(dst.parent, dst):
        try:
            fd, tmp_name = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".tmp", dir=dst.parent)
            os.fchmod(fd, 0o666 & ~umask())  # a recovered file is as readable as a written one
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
            fsync_dir(dst.parent)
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
                self.out, compression=COMPRESSION_TYPES.get(compression, CompressionType.ZSTD)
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
        for offset, opcode, record in raw_records(f, size):
            if opcode == Opcode.HEADER:
                copier.header = record
            elif opcode == Opcode.CHUNK:
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as e:  # zstd, lz4, CRC: the chunk is damaged
                    raise RecordDamage(offset, f"damaged chunk ({type(e).__name__}: {e})") from None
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
    except RecordDamage as d:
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
    kept = unique_path(partial.with_name(partial.name + ".interrupted"))
    try:
        report = recover(partial, unique_path(recovered_path(path)))
    except RecordError as e:
        if partial.stat().st_size >= len(MAGIC) and not e.message.startswith("truncated"):
            raise  # foreign bytes under our name: leave them for a human
        os.replace(partial, kept)
        return RecoveryReport(partial, None, {}, 0, 0, 0, 0, f"nothing recorded ({e.message})")
    os.replace(partial, kept)
    return report
