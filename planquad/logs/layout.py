"""One MCAP, read as every reader reads it: the record walk under `read_log` and `log_digest`.

An MCAP file is read two ways: streaming from its start (planquad's reader, mcap's
NonSeekingReader) or through the summary section its footer points at (mcap's
`make_reader`, Foxglove, the mcap CLI). A file where the two differ shows one run to
some readers and another to the rest: a genuine log with a forged MCAP appended after
its footer, a summary indexing other chunks than the data section holds, a message index
pointing elsewhere. `walk` reads a file once, record by record, and refuses (LayoutError,
one line) any finished file that is not exactly one MCAP whose summary describes its data
section: nothing after the footer's magic; every record encoded as mcap writes it (no
padding, no unknown opcode, no message outside a chunk); each chunk's size, CRC, times and
message indexes true; the summary's schemas and channels those of the data section, its
statistics counted, its chunk, attachment and metadata indexes those of the data section in
order, its group offsets and CRC true; each topic's messages in log-time order (so that
readers in log-time order read them in file order); no two attachments or metadata records
of one name. A file without its footer (a killed run) is held to the same, up to the record its
end cuts: where it stops; no indexed reader opens such a file.

What a walk may cost is bounded by the file, not by what its chunks claim to inflate to: all
its chunks together inflate to at most MIN_INFLATION + INFLATION times the file's size; a
chunk's messages are handed on as they are parsed (a reader that counts them refuses the first
one too many, not a chunk of two million later); and the schema and channel records, which no
reader counts, are bounded here: at most MAX_DECLARED of each kind, each at most
MAX_DECLARATION_BYTES, each id at most once a chunk, MAX_DECLARATIONS records in all (repeats
included). Before (attack31): a 5 KB chunk of 2 million copies of one channel record took 4
minutes; 8 chunks of one 60 MiB schema each, 16 KB, held 770 MB; 88 KB of chunks of one-MiB JSON
steps took 11 s (a 1 MB file 100 s).
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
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

from planquad.logs.format import MAGIC

_PREFIX = struct.Struct("<BQ")               # opcode, record length
_MESSAGE = struct.Struct("<HIQQ")            # channel, sequence, log time, publish time
_FOOTER_RECORD = _PREFIX.size + 8 + 8 + 4
_READERS = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.CHUNK: Chunk,
            Opcode.MESSAGE_INDEX: MessageIndex, Opcode.ATTACHMENT: Attachment, Opcode.METADATA: Metadata,
            Opcode.DATA_END: DataEnd, Opcode.STATISTICS: Statistics, Opcode.CHUNK_INDEX: ChunkIndex,
            Opcode.ATTACHMENT_INDEX: AttachmentIndex, Opcode.METADATA_INDEX: MetadataIndex,
            Opcode.SUMMARY_OFFSET: SummaryOffset, Opcode.FOOTER: Footer}
_DATA = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK, Opcode.ATTACHMENT, Opcode.METADATA, Opcode.DATA_END)
# Schema and Channel records: a run declares 4 to 8 of each, once, each under 64 KiB (a named
# topic's schema is at most planquad.logs.named_proto.MAX_SCHEMA_BYTES); a tool that re-chunks a
# log (the mcap CLI) repeats them in each chunk that uses them.
MAX_DECLARED = 256                   # distinct schemas, and distinct channels
MAX_DECLARATION_BYTES = 1 << 17      # one Schema or Channel record
MAX_DECLARATIONS = 1 << 16           # Schema and Channel records in all, repeats included
# What all the chunks of a file may inflate to: a log of a hover at rest (every step the same but
# its time) inflates 30-fold, Case B's 1.6-fold; a chunk of 60 one-MiB JSON steps of blanks, 4.4 KB
# (14,000-fold: a 1 MB file took replay 100 s, verify several passes of that).
INFLATION = 1024                     # times the file's size, beyond MIN_INFLATION
MIN_INFLATION = 64 << 20
_SUMMARY = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.STATISTICS, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT_INDEX,
            Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET, Opcode.FOOTER)


class LayoutError(ValueError):
    """A file that is not exactly one MCAP whose summary describes its data section."""


class _Cut(Exception):
    """The file ends inside a record: where a killed run's file ends."""


def finished(f, size: int) -> bool:
    """Whether the file ends as a finished MCAP ends (its end magic, or a footer record before
    its last 8 bytes: mcap's Python reader opens that too). Such a file is held whole."""
    tail = _FOOTER_RECORD + len(MAGIC)
    if size < len(MAGIC) + tail:
        f.seek(max(size - len(MAGIC), 0))
        return size >= 2 * len(MAGIC) and f.read() == MAGIC
    f.seek(size - tail)
    end = f.read(tail)
    return end[-len(MAGIC):] == MAGIC or end[:_PREFIX.size] == _PREFIX.pack(Opcode.FOOTER, _FOOTER_RECORD - 9)


def walk(f, *, max_record: int, max_chunk: int) -> Iterator:
    """The records of the file `f` (seekable, at any position) in file order, as any reader reads
    them: its Header; each Schema and Channel once; every Message (chunks broken up); Attachments
    and Metadata. A finished file (see `finished`) that is not one consistent MCAP raises
    LayoutError, one line; one without its footer ends at the record its end cuts (any other
    fault before it is a LayoutError too).
    Records are at most `max_record` bytes, chunks at most `max_chunk` decompressed."""
    f.seek(0, io.SEEK_END)
    size = f.tell()
    whole = finished(f, size)
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        raise LayoutError("not an MCAP file (its first bytes are not the MCAP magic)")
    state = _State(f, size, max_record, max_chunk)
    try:
        yield from state.records()
    except (_Cut, McapError, ValueError, KeyError, IndexError, OverflowError, struct.error,
            zstandard.ZstdError) as error:   # LayoutError, and what a damaged record raises in a parser
        if whole or state.footer_seen or not isinstance(error, _Cut):
            raise error if isinstance(error, LayoutError) else LayoutError(_reason(error)) from None
        # no footer, and a record the end of the file cut: a killed run's file, read up to its cut


def _reason(error: Exception) -> str:
    if isinstance(error, _Cut):
        return f"it ends inside a record ({error}) though it ends like a finished MCAP"
    return " ".join(str(error).split()) or type(error).__name__


class _State:
    """What a walk has seen, to check the summary section against."""

    def __init__(self, f, size: int, max_record: int, max_chunk: int):
        self.f, self.size, self.max_record, self.max_chunk = f, size, max_record, max_chunk
        self.at = len(MAGIC)
        self.crc = self.crc_before = zlib.crc32(MAGIC)   # over the data section, for DataEnd's CRC
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunk_indexes: list[ChunkIndex] = []
        self.attachment_indexes: list[AttachmentIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.counts: dict[int, int] = {}
        self.times: list[int] = []           # first and last log time of any message
        self.last: dict[str, int] = {}       # the last log time on each topic
        self.names: dict[str, set[str]] = {"attachment": set(), "metadata": set()}
        self.footer_seen = False
        self.declarations = 0                # Schema and Channel records read in the data section
        self.inflated = 0                    # bytes the chunks read so far inflate to
        self.bodies: dict[tuple[int, int], bytes] = {}   # (opcode, id): the body that declared it

    # --- reading records

    def _next(self) -> tuple[int, int, bytes]:
        """(offset, opcode, body) of the next record."""
        start = self.at
        prefix = self.f.read(_PREFIX.size)
        if len(prefix) < _PREFIX.size:
            raise _Cut(f"at byte {start}")
        opcode, length = _PREFIX.unpack(prefix)
        if length > self.max_record:
            raise LayoutError(f"a record of {length} bytes at byte {start}, expected at most {self.max_record}")
        body = self.f.read(length)
        if len(body) < length:
            raise _Cut(f"at byte {start}")
        self.at = start + _PREFIX.size + length
        self.crc_before, self.crc = self.crc, zlib.crc32(body, zlib.crc32(prefix, self.crc))
        return start, opcode, body

    @staticmethod
    def _parse(opcode: int, body: bytes, where: str):
        """The record, which must be encoded as mcap encodes it (no padding, no repeated map key)."""
        if opcode not in _READERS:
            raise LayoutError(f"a record of opcode 0x{opcode:02x} {where}, which planquad does not write")
        record = _READERS[opcode].read(ReadDataStream(io.BytesIO(body)))
        builder = RecordBuilder()
        record.write(builder)
        if builder.end() != _PREFIX.pack(opcode, len(body)) + body:
            raise LayoutError(f"a {type(record).__name__} record {where} that is not encoded as MCAP encodes "
                              f"it (padding or a repeated key)")
        return record

    def records(self) -> Iterator:
        start, opcode, body = self._next()
        if opcode != Opcode.HEADER:
            raise LayoutError(f"its first record has opcode 0x{opcode:02x}, expected the MCAP header")
        yield self._parse(opcode, body, "at its start")
        pending = None                        # a chunk whose message indexes are being read
        while True:
            start, opcode, body = self._next()
            where = f"at byte {start}"
            if opcode == Opcode.MESSAGE_INDEX and pending is not None:
                self._message_index(pending, start, body)
                continue
            if pending is not None:
                self._close_chunk(pending, start)
                pending = None
            if opcode not in _DATA:
                what = "a message outside any chunk" if opcode == Opcode.MESSAGE else (
                    f"a {_READERS[opcode].__name__} record" if opcode in _READERS else f"opcode 0x{opcode:02x}")
                raise LayoutError(f"{what} in its data section ({where}), which planquad does not write")
            if opcode == Opcode.DATA_END:
                record = self._parse(opcode, body, where)
                if record.data_section_crc not in (0, self.crc_before):
                    raise LayoutError("its data section's CRC (DataEnd) does not match the data section")
                break
            if opcode == Opcode.CHUNK:
                pending = {}
                yield from self._chunk(start, body, where, pending)
            else:
                if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                    self._count_declaration(opcode, body, where)
                record = self._parse(opcode, body, where)
                if opcode == Opcode.ATTACHMENT:
                    self._attachment(start, record)
                elif opcode == Opcode.METADATA:
                    self._metadata(start, record)
                if self._declare(record, where):
                    self.bodies[(opcode, record.id)] = body
                    yield record
                elif opcode in (Opcode.ATTACHMENT, Opcode.METADATA):
                    yield record
        self._summary()

    # --- the data section

    def _count_declaration(self, opcode: int, body: bytes, where: str) -> None:
        """A Schema or Channel record's body, bounded before it is parsed (LayoutError beyond)."""
        self.declarations += 1
        kind = "schema" if opcode == Opcode.SCHEMA else "channel"
        if len(body) > MAX_DECLARATION_BYTES:
            raise LayoutError(f"a {kind} record of {len(body)} bytes {where}, expected at most "
                              f"{MAX_DECLARATION_BYTES} (planquad's are under 64 KiB)")
        if self.declarations > MAX_DECLARATIONS:
            raise LayoutError(f"more than {MAX_DECLARATIONS} schema and channel records (a run writes at most "
                              f"16; a re-chunked log repeats them once a chunk)")

    def _declare(self, record, where: str) -> bool:
        """A Schema or Channel: registered (True) the first time; a repeat must be identical."""
        if isinstance(record, Schema):
            known, kind, ident = self.schemas, "schema", record.id
        elif isinstance(record, Channel):
            known, kind, ident = self.channels, "channel", record.id
            if record.schema_id and record.schema_id not in self.schemas:
                raise LayoutError(f"channel {record.id} ({record.topic!r}) names schema {record.schema_id}, "
                                  f"which no record before it declares")
        else:
            return False
        if ident == 0 and kind == "schema":
            raise LayoutError(f"a schema with id 0 {where} (0 means no schema)")
        if ident in known:
            if known[ident] != record:
                raise LayoutError(f"two different {kind} records with id {ident}")
            return False
        if len(known) >= MAX_DECLARED:
            raise LayoutError(f"more than {MAX_DECLARED} {kind}s (a run writes at most 8)")
        known[ident] = record
        return True

    def _attachment(self, start: int, record: Attachment) -> None:
        if record.name in self.names["attachment"]:
            raise LayoutError(f"two attachments named {record.name[:80]!r}: readers would not agree which "
                              f"is the log's")
        self.names["attachment"].add(record.name)
        self.attachment_indexes.append(AttachmentIndex(
            offset=start, length=self.at - start, log_time=record.log_time, create_time=record.create_time,
            data_size=len(record.data), name=record.name, media_type=record.media_type))

    def _metadata(self, start: int, record: Metadata) -> None:
        if record.name in self.names["metadata"]:
            raise LayoutError(f"two metadata records named {record.name[:80]!r}: readers would not agree "
                              f"which is the log's")
        self.names["metadata"].add(record.name)
        self.metadata_indexes.append(MetadataIndex(offset=start, length=self.at - start, name=record.name))

    def _chunk(self, start: int, body: bytes, where: str, pending: dict) -> Iterator:
        """The chunk's records, each as it is parsed; then its checks, and `pending` filled with
        what its message indexes and its chunk index are checked against."""
        chunk = self._parse(Opcode.CHUNK, body, where)
        if chunk.compression not in ("", "zstd"):
            raise LayoutError(f"chunk compression {chunk.compression!r} (planquad writes zstd)")
        if chunk.uncompressed_size > self.max_chunk:
            raise LayoutError(f"a chunk of {chunk.uncompressed_size} bytes decompressed, expected at most "
                              f"{self.max_chunk}")
        self.inflated += chunk.uncompressed_size
        if self.inflated > MIN_INFLATION + INFLATION * self.size:
            raise LayoutError(f"its chunks inflate to more than {INFLATION} times the file's {self.size} bytes "
                              f"(a planquad log, at most ~30 times): a decompression bomb")
        data = _inflate(chunk.data, chunk.uncompressed_size) if chunk.compression else chunk.data
        if len(data) != chunk.uncompressed_size:
            raise LayoutError(f"a chunk ({where}) whose data is not the {chunk.uncompressed_size} bytes it says")
        if chunk.uncompressed_crc not in (0, zlib.crc32(data)):
            raise LayoutError(f"a chunk ({where}) whose CRC does not match its data")
        entries = {}                          # {channel: ([log times], [offsets])} in file order
        declared = set()                      # (opcode, id) of the schemas and channels this chunk declares
        topics = {ident: channel.topic for ident, channel in self.channels.items()}
        last, size, at = self.last, len(data), 0
        unpack_prefix, unpack_message, fixed = _PREFIX.unpack_from, _MESSAGE.unpack_from, _PREFIX.size + _MESSAGE.size
        while at < size:
            if size - at < _PREFIX.size:
                raise LayoutError(f"a chunk ({where}) ending inside a record")
            opcode, length = unpack_prefix(data, at)
            end = at + _PREFIX.size + length
            if end > size:
                raise LayoutError(f"a chunk ({where}) ending inside a record")
            if opcode == Opcode.MESSAGE:
                if length < _MESSAGE.size:
                    raise LayoutError(f"a message of {length} bytes in a chunk ({where})")
                channel_id, sequence, log_time, publish_time = unpack_message(data, at + _PREFIX.size)
                topic = topics.get(channel_id)
                if topic is None:
                    raise LayoutError(f"a message on channel {channel_id}, which no record before it declares")
                if log_time < last.get(topic, 0):
                    raise LayoutError(f"its {topic[:80]!r} messages are not in log-time order: readers in "
                                      f"log-time order would read them in another order than the file's")
                last[topic] = log_time
                found = entries.get(channel_id)
                if found is None:
                    found = entries[channel_id] = ([], [])
                found[0].append(log_time)
                found[1].append(at)
                yield Message(channel_id=channel_id, log_time=log_time, data=data[at + fixed:end],
                              publish_time=publish_time, sequence=sequence)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                inner = data[at + _PREFIX.size:end]
                self._count_declaration(opcode, inner, f"in the chunk {where}")
                key = (opcode, struct.unpack_from("<H", inner)[0] if len(inner) >= 2 else -1)
                if key in declared:
                    raise LayoutError(f"a {'schema' if opcode == Opcode.SCHEMA else 'channel'} declared twice in "
                                      f"one chunk ({where}), which no writer does")
                declared.add(key)
                if self.bodies.get(key) == inner:
                    at = end
                    continue                  # a repeat of a record already read, byte for byte
                record = self._parse(opcode, inner, f"in the chunk {where}")
                if self._declare(record, where):
                    self.bodies[key] = bytes(inner)
                    yield record
                    if isinstance(record, Channel):
                        topics[record.id] = record.topic
            else:
                raise LayoutError(f"a record of opcode 0x{opcode:02x} inside a chunk ({where}), which planquad "
                                  f"does not write")
            at = end
        # Each channel's times are in order (its topic's are): its first is its least, its last its most.
        span = (min(t[0] for t, _ in entries.values()), max(t[-1] for t, _ in entries.values())) if entries \
            else (0, 0)
        if (chunk.message_start_time, chunk.message_end_time) != span:
            raise LayoutError(f"a chunk ({where}) whose time range is not that of its messages")
        if entries:
            self.times = [min(self.times[0], span[0]), max(self.times[1], span[1])] if self.times else list(span)
        for channel_id, (times, _) in entries.items():
            self.counts[channel_id] = self.counts.get(channel_id, 0) + len(times)
        pending.update(chunk=chunk, start=start, end=self.at, entries=entries, indexes={})

    def _message_index(self, pending: dict, start: int, body: bytes) -> None:
        """A Message Index record after the chunk `pending`: its (log time, offset) pairs must be those
        of the chunk's messages on its channel (parsed here, not by mcap: one pair at a time is slow)."""
        if len(body) < 6:
            raise LayoutError(f"a message index of {len(body)} bytes at byte {start}")
        channel_id, length = struct.unpack_from("<HI", body)
        if length != len(body) - 6 or length % 16:
            raise LayoutError(f"a message index at byte {start} that is not encoded as MCAP encodes it")
        entries = pending["entries"].get(channel_id)
        if entries is None or channel_id in pending["indexes"]:
            raise LayoutError(f"a message index for channel {channel_id} after a chunk that holds no "
                              f"messages of it, or a second one")
        pairs = np.frombuffer(body, dtype="<u8", offset=6).reshape(-1, 2)
        held = np.array(entries, dtype=np.uint64).T
        if len(pairs) != len(held) or not np.array_equal(_sorted_pairs(pairs), _sorted_pairs(held)):
            raise LayoutError(f"the message index of channel {channel_id} (at byte {start}) does not "
                              f"point at its messages in the chunk before it")
        pending["indexes"][channel_id] = start

    def _close_chunk(self, pending: dict, next_start: int) -> None:
        """The chunk's index, as the summary must hold it (its message indexes end at `next_start`)."""
        chunk = pending["chunk"]
        if set(pending["indexes"]) != set(pending["entries"]):
            missing = sorted(set(pending["entries"]) - set(pending["indexes"]))
            raise LayoutError(f"the chunk at byte {pending['start']} has no message index for channel(s) "
                              f"{missing}: indexed readers would not find their messages")
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=pending["start"], chunk_length=pending["end"] - pending["start"],
            message_index_offsets=dict(pending["indexes"]), message_index_length=next_start - pending["end"],
            compression=chunk.compression, compressed_size=len(chunk.data),
            uncompressed_size=chunk.uncompressed_size))

    # --- the summary section

    def _summary(self) -> None:
        """Read the summary section and footer; check them against the data section."""
        summary_start = self.at
        groups: list[list] = []               # [opcode, start, end] of each run of one kind of record
        found: dict[int, list] = {}
        self.crc = 0                          # from here: over the summary section, for the footer's CRC
        while True:
            start, opcode, body = self._next()
            where = f"at byte {start} (its summary section)"
            if opcode not in _SUMMARY:
                raise LayoutError(f"a record of opcode 0x{opcode:02x} {where}, which does not belong there")
            record = self._parse(opcode, body, where)
            if opcode == Opcode.FOOTER:
                footer = record
                break
            if groups and groups[-1][0] == opcode:
                groups[-1][2] = self.at
            elif opcode in found:
                raise LayoutError(f"its summary section's {type(record).__name__} records are not in one group")
            else:
                groups.append([opcode, start, self.at])
            found.setdefault(opcode, []).append(record)
        self.footer_seen = True
        if self.f.read(len(MAGIC)) != MAGIC:
            raise LayoutError("its footer is not followed by the MCAP magic")
        extra = self.size - self.at - len(MAGIC)
        if extra:
            raise LayoutError(f"{extra} bytes after the end of its MCAP (its footer's magic): another file "
                              f"or a forgery appended, which indexed readers may read instead")
        if not groups:
            raise LayoutError("it has no summary section (planquad writes one: indexes and statistics)")
        offsets = found.pop(Opcode.SUMMARY_OFFSET, [])
        if footer.summary_start != summary_start or footer.summary_offset_start != (
                groups[-1][1] if offsets else 0) or (offsets and groups[-1][0] != Opcode.SUMMARY_OFFSET):
            raise LayoutError("its footer does not point at its summary section")
        if footer.summary_crc and footer.summary_crc != zlib.crc32(struct.pack(
                "<BQQQ", Opcode.FOOTER, 20, footer.summary_start, footer.summary_offset_start), self.crc_before):
            raise LayoutError("its summary section's CRC (in the footer) does not match the summary section")
        self._check_offsets(offsets, groups[:-1] if offsets else groups)
        self._check_indexes(found)

    def _check_offsets(self, offsets: list[SummaryOffset], groups: list[list]) -> None:
        """Every group of summary records has one true offset; an empty group's offset points at nothing."""
        told = {}
        for offset in offsets:
            if offset.group_opcode in told:
                raise LayoutError(f"two summary offsets for opcode 0x{offset.group_opcode:02x}")
            told[offset.group_opcode] = (offset.group_start, offset.group_length)
        for opcode, start, end in groups:
            if told.pop(opcode, None) != (start, end - start):
                raise LayoutError(f"its summary offset for {_READERS[opcode].__name__} records does not point "
                                  f"at them")
        if any(length for _, length in told.values()):
            raise LayoutError("a summary offset points at a group of records the summary does not hold")

    def _check_indexes(self, found: dict[int, list]) -> None:
        schemas, channels = found.get(Opcode.SCHEMA, []), found.get(Opcode.CHANNEL, [])
        if {s.id: s for s in schemas} != self.schemas or len(schemas) != len(self.schemas):
            raise LayoutError("its summary's schemas are not those of its data section")
        if {c.id: c for c in channels} != self.channels or len(channels) != len(self.channels):
            raise LayoutError("its summary's channels are not those of its data section: indexed readers "
                              "would read its messages under other topics or encodings")
        start, end = self.times or (0, 0)
        counted = Statistics(message_count=sum(self.counts.values()), schema_count=len(self.schemas),
                             channel_count=len(self.channels), attachment_count=len(self.attachment_indexes),
                             metadata_count=len(self.metadata_indexes), chunk_count=len(self.chunk_indexes),
                             message_start_time=start, message_end_time=end, channel_message_counts=self.counts)
        statistics = found.get(Opcode.STATISTICS, [])
        if len(statistics) != 1 or _stats(statistics[0]) != _stats(counted):
            raise LayoutError("its summary's statistics do not count its data section")
        for opcode, held, what in ((Opcode.CHUNK_INDEX, self.chunk_indexes, "chunk"),
                                   (Opcode.ATTACHMENT_INDEX, self.attachment_indexes, "attachment"),
                                   (Opcode.METADATA_INDEX, self.metadata_indexes, "metadata")):
            indexed = found.get(opcode, [])
            if indexed != held:
                raise LayoutError(f"its summary's {what} indexes ({len(indexed)}) are not the {len(held)} "
                                  f"{what} record(s) of its data section: indexed readers would read other "
                                  f"records than a reader from the start")


def _sorted_pairs(pairs: np.ndarray) -> np.ndarray:
    """(log time, offset) rows in order of time, then offset. Shape (n, 2)."""
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _stats(statistics: Statistics) -> tuple:
    counts = {k: v for k, v in statistics.channel_message_counts.items() if v}
    return (statistics.message_count, statistics.schema_count, statistics.channel_count,
            statistics.attachment_count, statistics.metadata_count, statistics.chunk_count,
            statistics.message_start_time, statistics.message_end_time, counts)


def _inflate(data: bytes, size: int) -> bytes:
    """zstd data decompressed, never to more than size + 1 bytes (whatever its frame header claims)."""
    reader = zstandard.ZstdDecompressor().stream_reader(data)
    parts, got = [], 0
    while got <= size:
        part = reader.read(size + 1 - got)
        if not part:
            break
        parts.append(part)
        got += len(part)
    return b"".join(parts)
