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
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema

from planquad.errors import LogError
from planquad.logs import named_proto, step_proto
from planquad.logs.format import (AERO_TOPIC, METADATA_NAME, MOTOR_TOPIC, SCENE_TOPIC, SIGNALS_TOPIC, STATES_TOPIC,
                                  STEP_TOPIC, SUMMARY_TOPIC, TF_TOPIC)
from planquad.logs.layout import finished, walk
from planquad.logs.writer import NAMED_TOPICS
from planquad.sim.records import STEP_FIELDS, StepBlock


@dataclasses.dataclass(frozen=True)
class RunLog:
    """A log read back: all steps, the summary (None if the run never wrote one),
    attachments by name, and metadata records by name. A user's controller's logged
    values are `steps.signals` (n, k), named by `signal_names`; its own states `steps.states`
    (n, m), named by `state_names` (logs of 0.5.0 on); with motors with a speed, their columns
    `steps.motor` (n, k), named by `motor_names` (0.6.0 on)."""

    steps: StepBlock
    summary: dict | None
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]
    signal_names: tuple[str, ...] = ()
    state_names: tuple[str, ...] = ()
    motor_names: tuple[str, ...] = ()
    step_encoding: str = "json"      # the /planquad/step channel's: "protobuf" (0.7.0 on) or "json"

    def motor(self, name: str) -> np.ndarray:
        """One of the motors' columns (omega_1, omega_cmd_1, torque_1, yaw_torque, ...). Shape (n,)."""
        if self.steps.motor is None or name not in self.motor_names:
            raise KeyError(f"no motor column {name!r}; the log's are {', '.join(self.motor_names) or 'none'}")
        return self.steps.motor[:, self.motor_names.index(name)].copy()

    def signal(self, name: str) -> np.ndarray:
        """One of the controller's logged values over the steps. Shape (n,)."""
        return named_column(self.steps.signals, self.signal_names, name, "signal")

    def state(self, name: str) -> np.ndarray:
        """One of the controller's own states over the steps (at each step's start). Shape (n,)."""
        return named_column(self.steps.states, self.state_names, name, "state")


def named_column(values: np.ndarray | None, names: tuple[str, ...], name: str, what: str) -> np.ndarray:
    """The column `name` of a controller's (n, k) signals or states; KeyError naming those there are."""
    if values is None or name not in names:
        raise KeyError(f"no controller {what} {name!r}; the controller's {what}s are "
                       f"{', '.join(names) or 'none'}")
    return values[:, names.index(name)]


# Caps on what a log may make planquad do (a log is untrusted input). A log planquad writes is
# far inside them: 128 KiB chunks (512 KiB before 0.7.0), messages of ~1 KiB, 20,000 steps for Case B.
MAX_LOG_STEPS = int(os.environ.get("PLANQUAD_MAX_LOG_STEPS", 1_000_000))   # 1000 s at 1 ms: 272 MB
MAX_CHUNK_BYTES = 64 << 20          # decompressed size of one chunk
MAX_RECORD_BYTES = 256 << 20        # one record as stored (an attachment, a compressed chunk)
MAX_MESSAGE_BYTES = 1 << 20         # one JSON message
# What a log may hold beyond what its run writes (every message is walked, hashed and compared by
# verify: 1.5 million tiny /tf messages took replay 19 s and verify minutes). A run writes one
# message a step at most on each per-step topic (a block's steps before its other topics), one
# /scene and one summary, nothing on any other topic.
MESSAGE_LEAD = 1024                 # per-step topics' messages beyond the steps read so far (re-chunking)
MAX_SINGLE_MESSAGES = 16            # /scene, /planquad/summary (a run writes one each)
MAX_FOREIGN_MESSAGES = 1024         # messages on topics planquad never writes, all together
MAX_CHANNELS = 256                  # channels (a run writes at most 8)
_TITLES = {topic: title for topic, title, _ in NAMED_TOPICS.values()}    # the named topics' schema names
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


class _ProtoRows:
    """planquad.Step protobuf messages gathered into float64 rows, decoded a block at a time
    (step_proto.decode: one numpy view of the block, no Python per message): at most a block of
    raw messages is held, the rest as 8 bytes a number."""

    def __init__(self, block: int = 16384):
        self.block, self.full, self.pending = block, [], []

    def add(self, data: bytes) -> None:
        if len(data) != step_proto.SIZE:   # checked here: a bad one never waits in memory
            raise ValueError(f"a /planquad/step message of {len(data)} bytes, expected {step_proto.SIZE} "
                             f"(planquad.Step as planquad writes it: every field, at its width)")
        self.pending.append(data)
        if len(self.pending) == self.block:
            self._decode()

    def _decode(self) -> None:
        if self.pending:
            self.full.append(step_proto.decode(b"".join(self.pending), len(self.pending)))
            self.pending = []

    def __len__(self) -> int:
        return sum(map(len, self.full)) + len(self.pending)

    def array(self, n: int) -> np.ndarray:
        self._decode()
        return (np.concatenate(self.full) if self.full else np.empty((0, _ROW)))[:n]


def _step_rows(channel: Channel, schemas: dict[int, Schema]):
    """The rows that a /planquad/step channel's messages go to, by its encoding (ValueError, one line,
    for an encoding or schema planquad does not write)."""
    if channel.message_encoding == "json":
        return _Rows(_ROW), "json"
    if channel.message_encoding != "protobuf":
        raise ValueError(f"its /planquad/step channel has message encoding {channel.message_encoding[:40]!r}; "
                         f"planquad writes protobuf (or json, before 0.7.0 and with --log-encoding json)")
    schema = schemas.get(channel.schema_id)
    if schema is None or (schema.name, schema.encoding, schema.data) != (
            step_proto.SCHEMA_NAME, "protobuf", step_proto.SCHEMA):
        raise ValueError("its /planquad/step channel's protobuf schema is not planquad.Step as planquad writes "
                         "it (planquad/Step.proto, docs/log-format.md)")
    return _ProtoRows(), "protobuf"


class _NamedProtoRows:
    """A named topic's protobuf messages (planquad.logs.named_proto) gathered into float64 rows, a
    block at a time, as _ProtoRows gathers the steps'."""

    def __init__(self, proto, topic: str, block: int = 16384):
        self.proto, self.topic, self.block, self.full, self.pending = proto, topic, block, [], []

    def add(self, data: bytes) -> None:
        if len(data) != self.proto.size:
            raise ValueError(f"a {self.topic} message of {len(data)} bytes, expected {self.proto.size} "
                             f"({self.proto.schema_name} as planquad writes it for its names)")
        self.pending.append(data)
        if len(self.pending) == self.block:
            self._decode()

    def _decode(self) -> None:
        if self.pending:
            self.full.append(self.proto.decode(b"".join(self.pending), len(self.pending), self.topic))
            self.pending = []

    def __len__(self) -> int:
        return sum(map(len, self.full)) + len(self.pending)

    def array(self, n: int) -> np.ndarray:
        self._decode()
        return (np.concatenate(self.full) if self.full else np.empty((0, len(self.proto.names))))[:n]


def _named_rows(channel: Channel, schemas: dict[int, Schema], title: str):
    """[names, rows] of a named topic's protobuf channel, its names those its schema records
    (ValueError, one line, for an encoding or schema planquad does not write there); None for JSON,
    whose names come with its first message."""
    if channel.message_encoding == "json":
        return None
    if channel.message_encoding != "protobuf":
        raise ValueError(f"its {channel.topic} channel has message encoding {channel.message_encoding[:40]!r}; "
                         f"planquad writes protobuf (or json, before 0.7.0 and with --log-encoding json)")
    schema = schemas.get(channel.schema_id)
    if schema is None or schema.encoding != "protobuf" or schema.name != title:
        raise ValueError(f"its {channel.topic} channel's schema is not {title} in protobuf, as planquad writes it")
    names = named_proto.names_from_schema(title, schema.data)
    return [names, _NamedProtoRows(named_proto.record(title, names), channel.topic)]


_PER_STEP = frozenset((TF_TOPIC, SIGNALS_TOPIC, STATES_TOPIC, AERO_TOPIC, MOTOR_TOPIC))
_SINGLE = frozenset((SCENE_TOPIC, SUMMARY_TOPIC))


class _Counted:
    """Messages per topic while a log is read, refused as soon as they pass what a run writes."""

    def __init__(self):
        self.counts: dict[str | None, int] = {}
        self.foreign = 0

    def add(self, topic: str | None, steps: int) -> None:
        if topic == STEP_TOPIC:
            return                   # bounded by MAX_LOG_STEPS
        count = self.counts[topic] = self.counts.get(topic, 0) + 1
        if topic in _PER_STEP:
            if count > steps + MESSAGE_LEAD:
                raise ValueError(f"{count} {topic} messages after {steps} steps: a run writes at most one a step")
        elif topic in _SINGLE:
            if count > MAX_SINGLE_MESSAGES:
                raise ValueError(f"more than {MAX_SINGLE_MESSAGES} {topic} messages (a run writes one)")
        else:
            self.foreign += 1
            if self.foreign > MAX_FOREIGN_MESSAGES:
                from planquad.printable import printable

                raise ValueError(f"more than {MAX_FOREIGN_MESSAGES} messages on topics planquad never writes "
                                 f"(the latest on {printable(topic or '<undeclared channel>', 60)})")


def read_log(path) -> RunLog:
    """Reads a log written by `RunLogWriter`, also one cut short by a killed run.

    Decodes /planquad/step (planquad.Step protobuf messages, or JSON in logs before 0.7.0 and
    those written with encoding "json") and the JSON /planquad/summary; ignores /tf and /scene. A finished file
    must be exactly one MCAP whose summary describes its data section, so that this reader and
    the indexed ones (mcap's make_reader, Foxglove) read the same records (planquad.logs.layout;
    LayoutError, a ValueError, otherwise). Bounded: at most MAX_LOG_STEPS steps (env
    PLANQUAD_MAX_LOG_STEPS raises it), chunks and messages capped (ValueError beyond).
    """
    with open(os.fspath(path), "rb") as f:
        channels: dict[int, str] = {}
        schemas: dict[int, Schema] = {}
        rows, encoding = _Rows(_ROW), None
        summary, attachments, metadata = None, {}, {}
        named = {SIGNALS_TOPIC: [None, None], STATES_TOPIC: [None, None],
                 AERO_TOPIC: [None, None], MOTOR_TOPIC: [None, None]}    # topic: [names, rows]
        seen: set[str] = set()       # the named topics with a channel
        counted = _Counted()
        for record in walk(f, max_record=MAX_RECORD_BYTES, max_chunk=MAX_CHUNK_BYTES):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record.topic
                if len(channels) > MAX_CHANNELS:
                    raise ValueError(f"more than {MAX_CHANNELS} channels (a run writes at most 8)")
                if record.topic in named:
                    entry = _named_rows(record, schemas, _TITLES[record.topic])
                    if record.topic in seen and (entry is not None
                                                 or isinstance(named[record.topic][1], _NamedProtoRows)):
                        raise ValueError(f"it has two {record.topic} channels, one of them protobuf")
                    seen.add(record.topic)
                    if entry is not None:
                        named[record.topic] = entry
                if record.topic == STEP_TOPIC:
                    found, kind = _step_rows(record, schemas)
                    if encoding is None:
                        rows, encoding = found, kind
                    elif kind != encoding:
                        raise ValueError("it has /planquad/step channels of two encodings")
            elif isinstance(record, Message):
                if len(record.data) > MAX_MESSAGE_BYTES:
                    raise ValueError(f"a message of {len(record.data)} bytes, expected at most {MAX_MESSAGE_BYTES}")
                topic = channels.get(record.channel_id)
                counted.add(topic, len(rows))
                if topic == STEP_TOPIC:
                    if len(rows) >= MAX_LOG_STEPS:
                        raise ValueError(f"more than {MAX_LOG_STEPS} steps (set PLANQUAD_MAX_LOG_STEPS to "
                                         f"read a longer log)")
                    rows.add(record.data if encoding == "protobuf" else _step_row(orjson.loads(record.data)))
                elif topic == SUMMARY_TOPIC:
                    summary = orjson.loads(record.data)
                    if not isinstance(summary, dict):
                        raise ValueError("its summary is not a JSON object")
                elif topic in named and isinstance(named[topic][1], _NamedProtoRows):
                    if len(named[topic][1]) < MAX_LOG_STEPS:
                        named[topic][1].add(record.data)
                elif topic in named:
                    values = orjson.loads(record.data)
                    if not isinstance(values, dict):
                        raise ValueError(f"a {topic} message that is not a JSON object")
                    entry = named[topic]
                    if entry[0] is None:
                        entry[0] = tuple(str(k) for k in values if k != "t")[:64]
                        entry[1] = _Rows(len(entry[0]))
                    if len(entry[1]) < MAX_LOG_STEPS:
                        entry[1].add([values.get(k) for k in entry[0]])
            elif isinstance(record, Attachment):
                attachments[record.name] = record.data
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    n = len(rows)
    for names, kept in named.values():    # a cut file may end between a step and its signals
        if names is not None:
            n = min(n, len(kept))
    flat, columns, at = rows.array(n), {}, 0
    for name, (shape, _) in STEP_FIELDS.items():
        columns[name] = flat[:, at:at + _WIDTH[name]].reshape(n, *shape)
        at += _WIDTH[name]
    (signal_names, signal_rows), (state_names, state_rows) = named[SIGNALS_TOPIC], named[STATES_TOPIC]
    motor_names, motor_rows = named[MOTOR_TOPIC]
    steps = StepBlock(**columns, signals=None if signal_names is None else signal_rows.array(n),
                      states=None if state_names is None else state_rows.array(n),
                      aero=None if named[AERO_TOPIC][0] is None else named[AERO_TOPIC][1].array(n),
                      motor=None if motor_names is None else motor_rows.array(n))
    return RunLog(steps=steps, summary=summary, attachments=attachments, metadata=metadata,
                  signal_names=signal_names or (), state_names=state_names or (),
                  motor_names=motor_names or (), step_encoding=encoding or "json")


class _Digest:
    """Digests of records fed one by one, in reading order (see `log_digest`)."""

    def __init__(self, prefix: dict[str, int] | None):
        import hashlib

        self.sha256, self.prefix = hashlib.sha256, prefix
        self.header, self.schemas, self.topics = None, {}, {}
        self.declared: dict[str, list] = {}
        self.counts: dict[str, int] = {}
        self.hashes: dict[str, object] = {}
        self.attachments: list[tuple] = []
        self.metadata: dict[str, dict[str, str]] = {}

    def add(self, record) -> None:
        if isinstance(record, Header):
            self.header = (record.profile, record.library)
        elif isinstance(record, Schema):
            self.schemas[record.id] = (record.id, record.name, record.encoding,
                                       self.sha256(record.data).hexdigest())
        elif isinstance(record, Channel):
            self.topics[record.id] = record.topic
            schema = self.schemas.get(record.schema_id, (record.schema_id, "", "", ""))
            self.declared.setdefault(record.topic, []).append(
                (record.id, record.message_encoding, tuple(sorted(record.metadata.items())), *schema))
        elif isinstance(record, Message):
            topic = self.topics.get(record.channel_id, f"<undeclared channel {record.channel_id}>")
            if topic not in self.hashes:
                self.hashes[topic], self.counts[topic] = self.sha256(), 0
            self.counts[topic] += 1
            if self.prefix is not None and self.counts[topic] > self.prefix.get(topic, 0):
                return
            self.hashes[topic].update(b"%d %d %d %d %d:" % (record.channel_id, record.sequence, record.log_time,
                                                           record.publish_time, len(record.data)))
            self.hashes[topic].update(record.data)
        elif isinstance(record, Attachment):
            self.attachments.append((record.name, record.media_type, record.log_time, record.create_time,
                                     self.sha256(record.data).hexdigest()))
        elif isinstance(record, Metadata):
            self.metadata.setdefault(record.name, []).append(dict(record.metadata))

    def result(self) -> dict[str, object]:
        return {"header": self.header,
                "channels": {topic: sorted(entries) for topic, entries in self.declared.items()},
                "messages": {topic: (self.counts[topic], self.hashes[topic].hexdigest()) for topic in self.counts},
                "attachments": self.attachments,
                "metadata": self.metadata}


def log_digest(path, prefix: dict[str, int] | None = None, *, indexed: bool = False) -> dict[str, object]:
    """Everything a log holds, as digests: "header" (profile, library); "channels" {topic: sorted
    (channel id, message encoding, channel metadata, schema id, name, encoding, SHA-256) of each
    channel on it}; "messages" {topic: (count, SHA-256 over each message's channel, sequence, log
    and publish times and data, in reading order)}; "attachments" [(name, media type, log time,
    create time, SHA-256)] in order; "metadata" {name: [entries of each record]}. Two logs with
    equal digests hold the same records, however they are chunked or compressed.

    Read from the start (planquad's walk, bounded like read_log), or with `indexed` as the
    indexed readers read it: mcap's make_reader through its summary (header, the summary's
    schemas and channels, iter_messages in log-time order, iter_attachments, iter_metadata); run
    that on a file read_log accepted (its sizes are checked). With `prefix` {topic: n}, a topic's
    hash covers only its first n messages (its count stays whole): the digest a log cut short
    after n messages would have."""
    digest = _Digest(prefix)
    with open(os.fspath(path), "rb") as f:
        if not indexed:
            for record in walk(f, max_record=MAX_RECORD_BYTES, max_chunk=MAX_CHUNK_BYTES):
                digest.add(record)
            return digest.result()
        from mcap.reader import SeekingReader

        reader = SeekingReader(f, record_size_limit=MAX_RECORD_BYTES)
        digest.add(reader.get_header())
        summary = reader.get_summary()
        for record in [*sorted(summary.schemas.values(), key=lambda s: s.id),
                       *sorted(summary.channels.values(), key=lambda c: c.id)]:
            digest.add(record)
        for _, _, message in reader.iter_messages():
            digest.add(message)
        for record in [*reader.iter_attachments(), *reader.iter_metadata()]:
            digest.add(record)
    return digest.result()


def is_finished(path) -> bool:
    """Whether the file ends as a finished MCAP (its footer and end magic): one that every
    reader opens through its summary; without them, a run that was killed."""
    with open(os.fspath(path), "rb") as f:
        return finished(f, os.fstat(f.fileno()).st_size)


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
        raise LogError(f"{path}: cannot read the log: it is damaged or not a planquad MCAP log ({detail}); "
                       f"a log cut short by a crash still reads, so re-run its scenario or get a new copy") from None
    if METADATA_NAME not in log.metadata and not len(log.steps) and "scenario.yaml" not in log.attachments:
        raise LogError(f"{path}: not a planquad log (no planquad metadata or /planquad/step messages)")
    for name in need:
        if name not in log.attachments:
            raise LogError(f"{path}: the log has no {name} attachment; re-run the scenario with this "
                           f"planquad to write one")
    return log
