"""Reading recordings: raw records of possibly damaged files, complete files as `Run`, their
validation against the schemas, and what a resumed sweep needs to know."""

from __future__ import annotations

import functools
import io
import json
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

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

from runner.record.paths import RecordError, one_line
from runner.record.topics import FOOTER_RECORD_SIZE, MAGIC, RECORDING, TOPICS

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


class RecordDamage(Exception):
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


def raw_records(f: IO[bytes], size: int) -> Iterator[tuple[int, int, Any]]:
    """(offset, opcode, record) of the records after the magic, in file order; raises
    RecordDamage at the first record that is cut off, has an impossible length or does not
    parse."""
    offset = len(MAGIC)
    f.seek(offset)
    while offset < size:
        head = f.read(9)
        if len(head) < 9:
            raise RecordDamage(offset, "truncated in a record header")
        opcode, length = struct.unpack("<BQ", head)
        name = _RECORD_TYPES.get(opcode)
        if name is None:
            # Our writer never writes other records; an unknown opcode is damage, not extension.
            raise RecordDamage(offset, f"unknown record opcode 0x{opcode:02x}")
        kind = name.__name__
        if length > size - offset - 9:
            raise RecordDamage(offset, f"truncated in a {kind} record")
        body = f.read(length)
        try:
            record = _parse(opcode, body)
        except Exception as e:  # any parse failure means a damaged record
            raise RecordDamage(offset, f"damaged {kind} record ({type(e).__name__}: {e})") from None
        yield offset, opcode, record
        offset += 9 + length
        if opcode == Opcode.FOOTER:
            return


def mcap_size(path: Path) -> int:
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
    size = mcap_size(path)
    with open(path, "rb") as f:
        if size >= len(MAGIC) * 2 + FOOTER_RECORD_SIZE:
            f.seek(size - len(MAGIC) - FOOTER_RECORD_SIZE)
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
        footer_at = size - len(MAGIC) - FOOTER_RECORD_SIZE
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
            problems.append(f"{channel.topic}: invalid schema: {one_line(e)[:200]}")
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
            problems.append(one_line(f"{where}: at {at}: {error.message}")[:300])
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
