"""Reading run logs: every step back as arrays, and one-line errors for files that aren't logs.

`read_log` reads what `RunLogWriter` wrote, also a file cut short by a killed run
(up to its last whole chunk); `open_log` is the commands' way in: the same, with
every failure (missing, not MCAP, corrupt, not a planquad log) one LogError line.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import numpy as np
import orjson
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from planquad.errors import LogError
from planquad.logs.format import MAGIC, METADATA_NAME, SIGNALS_TOPIC, STEP_TOPIC, SUMMARY_TOPIC
from planquad.sim.records import STEP_FIELDS, StepBlock


@dataclasses.dataclass(frozen=True)
class RunLog:
    """A log read back: all steps, the summary (None if the run never wrote one),
    attachments by name, and metadata records by name. A user's controller's logged
    values are `steps.signals` (n, k), named by `signal_names`."""

    steps: StepBlock
    summary: dict | None
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]
    signal_names: tuple[str, ...] = ()

    def signal(self, name: str) -> np.ndarray:
        """One of the controller's logged values over the steps. Shape (n,)."""
        return self.steps.signals[:, self.signal_names.index(name)]


# Caps on what a log may make planquad do (a log is untrusted input). A log planquad writes is
# far inside them: 512 KiB chunks, messages of ~1 KiB, 20,000 steps for Case B.
MAX_LOG_STEPS = int(os.environ.get("PLANQUAD_MAX_LOG_STEPS", 1_000_000))   # 1000 s at 1 ms: 272 MB
MAX_CHUNK_BYTES = 64 << 20          # decompressed size of one chunk
MAX_RECORD_BYTES = 256 << 20        # one record as stored (an attachment, a compressed chunk)
MAX_MESSAGE_BYTES = 1 << 20         # one JSON message
_WIDTH = {name: int(np.prod(shape)) for name, (shape, _) in STEP_FIELDS.items()}
_ROW = sum(_WIDTH.values())         # the numbers of one step, flattened


class _Rows:
    """Rows of numbers gathered block by block into float64 arrays (None, JSON's null, is NaN):
    8 bytes a number, not a Python object each."""

    def __init__(self, width: int, block: int = 16384):
        self.width, self.block, self.full, self.current, self.used = width, block, [], None, 0

    def add(self, row: list) -> None:
        if self.current is None or self.used == self.block:
            if self.current is not None:
                self.full.append(self.current)
            self.current, self.used = np.empty((self.block, self.width)), 0
        self.current[self.used] = row
        self.used += 1

    def __len__(self) -> int:
        return len(self.full) * self.block + self.used

    def array(self, n: int) -> np.ndarray:
        parts = self.full + ([self.current[:self.used]] if self.current is not None else [])
        out = np.concatenate(parts) if parts else np.empty((0, self.width))
        return out[:n]


def _records(f, complete: bool, path):
    """The file's records in order, chunks broken up (the whole chunk, or nothing if it is
    broken), every size checked against the caps first. In a file without its end magic (a
    killed run), reading stops at the first record the cut broke."""
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    try:
        for record in StreamReader(f, emit_chunks=True, record_size_limit=MAX_RECORD_BYTES).records:
            if isinstance(record, Chunk):
                if record.compression not in ("", "zstd"):
                    raise ValueError(f"chunk compression {record.compression!r} (planquad writes zstd)")
                if record.uncompressed_size > MAX_CHUNK_BYTES:
                    raise ValueError(f"a chunk of {record.uncompressed_size} bytes decompressed, expected at "
                                     f"most {MAX_CHUNK_BYTES}")
                yield from breakup_chunk(record)
            else:
                yield record
    except ValueError:
        raise
    except Exception:  # any decoder can fail on a cut record; only then is it expected
        if complete:
            raise


def read_log(path) -> RunLog:
    """Reads a log written by `RunLogWriter`, also one cut short by a killed run.

    JSON-decodes /planquad/step and /planquad/summary; ignores /tf and /scene. Bounded: at
    most MAX_LOG_STEPS steps (env PLANQUAD_MAX_LOG_STEPS raises it), chunks and messages
    capped (ValueError beyond).
    """
    with open(os.fspath(path), "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if f.read(len(MAGIC)) != MAGIC:
            raise ValueError(f"{path}: not an MCAP file (its first bytes are not the MCAP magic)")
        f.seek(-len(MAGIC), os.SEEK_END)
        complete = size > 2 * len(MAGIC) and f.read() == MAGIC
        f.seek(0)
        channels: dict[int, str] = {}
        rows = _Rows(_ROW)
        summary, attachments, metadata = None, {}, {}
        signal_names, signal_rows = None, None
        for record in _records(f, complete, path):
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                if len(record.data) > MAX_MESSAGE_BYTES:
                    raise ValueError(f"a message of {len(record.data)} bytes, expected at most {MAX_MESSAGE_BYTES}")
                topic = channels.get(record.channel_id)
                if topic == STEP_TOPIC:
                    if len(rows) >= MAX_LOG_STEPS:
                        raise ValueError(f"more than {MAX_LOG_STEPS} steps (set PLANQUAD_MAX_LOG_STEPS to "
                                         f"read a longer log)")
                    rows.add(_step_row(orjson.loads(record.data)))
                elif topic == SUMMARY_TOPIC:
                    summary = orjson.loads(record.data)
                    if not isinstance(summary, dict):
                        raise ValueError("its summary is not a JSON object")
                elif topic == SIGNALS_TOPIC:
                    values = orjson.loads(record.data)
                    if signal_names is None:
                        signal_names = tuple(str(k) for k in values if k != "t")[:64]
                        signal_rows = _Rows(len(signal_names))
                    if len(signal_rows) < MAX_LOG_STEPS:
                        signal_rows.add([values.get(k) for k in signal_names])
            elif isinstance(record, Attachment):
                attachments[record.name] = record.data
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    n = len(rows)
    if signal_names is not None:   # a cut file may end between a step and its signals
        n = min(n, len(signal_rows))
    flat, columns, at = rows.array(n), {}, 0
    for name, (shape, _) in STEP_FIELDS.items():
        columns[name] = flat[:, at:at + _WIDTH[name]].reshape(n, *shape)
        at += _WIDTH[name]
    steps = StepBlock(**columns, signals=None if signal_names is None else signal_rows.array(n))
    return RunLog(steps=steps, summary=summary, attachments=attachments, metadata=metadata,
                  signal_names=signal_names or ())


def log_digest(path, prefix: dict[str, int] | None = None) -> dict[str, dict]:
    """Everything a log holds, as digests (bounded like read_log): "channels" {topic: sorted
    (message encoding, schema name, schema encoding, schema SHA-256) declared for it},
    "messages" {topic: (count, SHA-256 over each message's log time, publish time and data)},
    "attachments" {name: (media type, SHA-256)}, "metadata" {name: entries}. Two logs with
    equal digests hold the same records, however they are chunked or compressed. With
    `prefix` {topic: n}, a topic's hash covers only its first n messages (its count stays whole):
    the digest a log cut short after n messages would have."""
    import hashlib

    from mcap.records import Schema

    schemas, channels, topics, declared = {}, {}, {}, {}
    digest = {"channels": declared, "messages": {}, "attachments": {}, "metadata": {}}
    hashes = {}
    with open(os.fspath(path), "rb") as f:
        size = os.fstat(f.fileno()).st_size
        f.seek(-len(MAGIC), os.SEEK_END)
        complete = size > 2 * len(MAGIC) and f.read() == MAGIC
        f.seek(0)
        for record in _records(f, complete, path):
            if isinstance(record, Schema):
                schemas[record.id] = (record.name, record.encoding, hashlib.sha256(record.data).hexdigest())
            elif isinstance(record, Channel):
                channels[record.id] = record.topic
                entry = (record.message_encoding, *schemas.get(record.schema_id, ("", "", "")))
                declared.setdefault(record.topic, set()).add(entry)
            elif isinstance(record, Message):
                topic = channels.get(record.channel_id, f"<undeclared channel {record.channel_id}>")
                if topic not in hashes:
                    hashes[topic], topics[topic] = hashlib.sha256(), 0
                topics[topic] += 1
                if prefix is not None and topics[topic] > prefix.get(topic, 0):
                    continue
                hashes[topic].update(b"%d %d %d:" % (record.log_time, record.publish_time, len(record.data)))
                hashes[topic].update(record.data)
            elif isinstance(record, Attachment):
                digest["attachments"][record.name] = (record.media_type, hashlib.sha256(record.data).hexdigest())
            elif isinstance(record, Metadata):
                digest["metadata"][record.name] = dict(record.metadata)
    digest["channels"] = {topic: sorted(entries) for topic, entries in declared.items()}
    digest["messages"] = {topic: (topics[topic], hashes[topic].hexdigest()) for topic in topics}
    return digest


def _step_row(step) -> list:
    """One step message's numbers in STEP_FIELDS order (ValueError for a malformed one)."""
    if not isinstance(step, dict):
        raise ValueError("a /planquad/step message that is not a JSON object")
    row = []
    for name, width in _WIDTH.items():
        value = step.get(name)
        values = value if isinstance(value, list) else [value]
        if len(values) != width or not all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
                                           for v in values):
            raise ValueError(f"a /planquad/step message whose {name} is not {width} number(s)")
        row.extend(values)
    return row


def open_log(path, *, need: tuple[str, ...] = ()) -> RunLog:
    """read_log with one-line errors: missing, a folder, not MCAP, corrupt, no planquad
    channels, or lacking an attachment named in `need` (e.g. "model.mjb")."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise LogError(f"{path}: is a directory, expected an MCAP log")
    if not path.is_file():
        raise LogError(f"{path}: no such log file")
    try:
        log = read_log(path)
    except Exception as error:   # the mcap reader raises several types for damaged files
        detail = " ".join(str(error).split()).removeprefix(f"{path}: ") or type(error).__name__
        raise LogError(f"{path}: cannot read the log: {detail}") from None
    if METADATA_NAME not in log.metadata and not len(log.steps) and "scenario.yaml" not in log.attachments:
        raise LogError(f"{path}: not a planquad log (no planquad metadata or /planquad/step messages)")
    for name in need:
        if name not in log.attachments:
            raise LogError(f"{path}: the log has no {name} attachment; re-run the scenario with this "
                           f"planquad to write one")
    return log
