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

from runner.record.messages import (
    allocation_message,
    distances_message,
    evaluation_message,
    front_message,
    generation_message,
    model_message,
    problem_from_json,
    problem_message,
    problem_to_json,
    relaxation_message,
)
from runner.record.paths import (
    MessageError,
    RecordError,
    failed_path,
    partial_path,
    recovered_path,
    unique_path,
)
from runner.record.reader import (
    Run,
    RunAttachment,
    is_complete,
    read_recording,
    read_run,
    resume_info,
    validate_run,
)
from runner.record.recover import RecoveryReport, making_folders, recover, salvage
from runner.record.topics import FLUSH_TOPICS, RECORDING, TOPICS
from runner.record.writer import Recorder

__all__ = [
    "FLUSH_TOPICS",
    "RECORDING",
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
    "recovered_path",
    "relaxation_message",
    "resume_info",
    "salvage",
    "unique_path",
    "validate_run",
]
