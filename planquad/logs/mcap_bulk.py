"""An MCAP writer for many small messages: chunks built in bulk, everything else by the book.

mcap's `Writer.add_message` costs about 4 µs per message in Python (a record object,
struct packing, the chunk's index and statistics, one message at a time); at one
message per physics step that alone outweighs the simulation. `BulkWriter` takes a
whole block of messages of one channel at once: their records are packed with one
struct call each and joined, their message index computed from the lengths. Every
other record (header, schemas, channels, attachments, metadata, chunk and message
indexes, statistics, summary offsets, footer) is packed here field by field as the
mcap library's record classes write them (`mcap.records`, whose ~20 dataclasses cost a
run's start ~8 ms of CPU to import: issue 25, item 3), so the file is what
`mcap.writer.Writer` would write: tests/logs/test_mcap_bulk.py re-encodes every record
mcap's streaming reader finds with mcap's own classes and gets the file's bytes back,
and reads it with mcap's seeking and streaming readers.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict

import numpy as np
import zstandard

from planquad.logs.format import MAGIC


class Opcode:
    """The MCAP specification's record opcodes (mcap.opcode.Opcode's values, held by a test)."""

    HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = range(0x01, 0x09)
    ATTACHMENT, ATTACHMENT_INDEX, STATISTICS, METADATA = range(0x09, 0x0D)
    METADATA_INDEX, SUMMARY_OFFSET, DATA_END = range(0x0D, 0x10)


def _record(opcode: int, *fields: bytes) -> bytes:
    """One record: opcode, body length (u64), body (the fields joined)."""
    body = b"".join(fields)
    return struct.pack("<BQ", opcode, len(body)) + body


def _string(value: str) -> bytes:
    """A length-prefixed (u32) UTF-8 string, as mcap's RecordBuilder.write_prefixed_string."""
    encoded = value.encode()
    return struct.pack("<I", len(encoded)) + encoded


def _string_map(values: dict[str, str]) -> bytes:
    """A map of strings: its byte length (u32), then each key and value prefixed."""
    body = b"".join(_string(k) + _string(v) for k, v in values.items())
    return struct.pack("<I", len(body)) + body


def _id_map(values: dict[int, int]) -> bytes:
    """A map of u16 ids to u64 values (a chunk index's offsets, the statistics' counts)."""
    return struct.pack("<I", 10 * len(values)) + b"".join(struct.pack("<HQ", k, v) for k, v in values.items())

_MESSAGE_HEADER = struct.Struct("<BQHIQQ")   # opcode, record length, channel, sequence, log, publish
_MESSAGE_FIXED = 2 + 4 + 8 + 8
COMPRESSION_LEVEL = 1


class BulkWriter:
    """Writes one MCAP file to a binary stream; zstd chunks of about `chunk_size` bytes."""

    def __init__(self, stream, *, chunk_size: int, library: str):
        self._stream = stream
        self._chunk_size = chunk_size
        # Level 1: about twice as fast as the default 3, for a slightly larger file. Measured with
        # 128 KiB chunks (docs/performance.md, "Issue 25: lean logs"): level -1 is ~20 % faster on
        # protobuf steps but makes larger files, Case B 247 against 242 B/step, JSON topics far
        # larger (Case B's JSON steps 490 against 302 B/step, the flight computer's 586 against 450).
        self._compressor = zstandard.ZstdCompressor(level=COMPRESSION_LEVEL)
        # The summary section's records, each as its bytes (a schema's and a channel's are the
        # data section's own).
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._start_time, self._end_time = None, 0
        # the chunk in progress: record bytes, and per channel lists of (log times, offsets)
        self._pieces: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[tuple[int, int]]] = defaultdict(list)
        self._chunk_times = [None, 0]
        stream.write(MAGIC)
        self._write_record(_record(Opcode.HEADER, _string(""), _string(library)))

    def _write_record(self, record: bytes) -> int:
        """Write one record outside chunks; its offset in the file."""
        offset = self._stream.tell()
        self._stream.write(record)
        return offset

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        schema = _record(Opcode.SCHEMA, struct.pack("<H", schema_id), _string(name), _string(encoding),
                         struct.pack("<I", len(data)), data)
        self._schemas.append(schema)
        self._write_record(schema)
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel_id = len(self._channels) + 1
        channel = _record(Opcode.CHANNEL, struct.pack("<HH", channel_id, schema_id), _string(topic),
                          _string(message_encoding), _string_map({}))
        self._channels.append(channel)
        self._write_record(channel)
        return channel_id

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        body = b"".join((struct.pack("<QQ", log_time, create_time), _string(name), _string(media_type),
                         struct.pack("<Q", len(data)), data))
        start = self._write_record(_record(Opcode.ATTACHMENT, body, struct.pack("<I", zlib.crc32(body))))
        self._attachment_indexes.append(_record(
            Opcode.ATTACHMENT_INDEX,
            struct.pack("<QQQQQ", start, self._stream.tell() - start, log_time, create_time, len(data)),
            _string(name), _string(media_type)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        start = self._write_record(_record(Opcode.METADATA, _string(name), _string_map(data)))
        self._metadata_indexes.append(_record(
            Opcode.METADATA_INDEX, struct.pack("<QQ", start, self._stream.tell() - start), _string(name)))

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:
        self.add_messages(channel_id, [log_time], [data])

    def add_messages(self, channel_id: int, log_times: list[int], datas: list[bytes]) -> None:
        """Messages of one channel, in time order, log time = publish time, sequence 0."""
        pack, opcode = _MESSAGE_HEADER.pack, Opcode.MESSAGE
        sizes = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas)) + 1 + 8 + _MESSAGE_FIXED
        ends = np.cumsum(sizes)
        start = 0
        while start < len(datas):
            # Fill the chunk in progress up to its size, then finish it.
            done = int(ends[start - 1]) if start else 0
            room = max(self._chunk_size - self._size, 1)
            stop = max(start + 1, int(np.searchsorted(ends, done + room, side="right")))
            times = log_times[start:stop]
            offsets = (self._size + ends[start:stop] - sizes[start:stop] - done).tolist()
            self._pieces.extend(pack(opcode, _MESSAGE_FIXED + len(d), channel_id, 0, t, t) + d
                                for t, d in zip(times, datas[start:stop]))
            self._size += int(ends[stop - 1]) - done
            self._index[channel_id].append((times, offsets))
            self._note_times(min(times), max(times))
            self._counts[channel_id] += stop - start
            start = stop
            if self._size >= self._chunk_size:
                self.finish_chunk()

    @staticmethod
    def message_records(channel_id: int, log_times: np.ndarray, dtype: np.dtype) -> np.ndarray:
        """MCAP Message records of one channel as one numpy array, shape (n,): each item a record's
        prefix and fields (log time = publish time, sequence 0) and its data, `data` a field of
        `dtype` (fixed-size messages) for the caller to fill in place before add_message_records."""
        record = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                           ("log_time", "<u8"), ("publish_time", "<u8"), ("data", dtype)])
        records = np.empty(len(log_times), dtype=record)
        records["opcode"], records["length"] = Opcode.MESSAGE, _MESSAGE_FIXED + dtype.itemsize
        records["channel"], records["sequence"] = channel_id, 0
        records["log_time"] = records["publish_time"] = log_times
        return records

    def add_message_records(self, channel_id: int, records: np.ndarray) -> None:
        """Fixed-size messages of one channel in time order, as message_records made them: no Python
        runs per message; the chunks and indexes are those add_messages would write."""
        n, size = len(records), records.dtype.itemsize
        log_times = records["log_time"].astype(np.int64)
        start = 0
        while start < n:
            room = max(self._chunk_size - self._size, 1)
            stop = min(n, start + max(1, room // size))
            times = log_times[start:stop]
            offsets = self._size + size * np.arange(stop - start, dtype=np.int64)
            self._pieces.append(records[start:stop].tobytes())
            self._size += size * (stop - start)
            self._index[channel_id].append((times, offsets))
            self._note_times(int(times.min()), int(times.max()))
            self._counts[channel_id] += stop - start
            start = stop
            if self._size >= self._chunk_size:
                self.finish_chunk()

    def add_message_array(self, channel_id: int, log_times: np.ndarray, messages: np.ndarray) -> None:
        """Fixed-size messages of one channel in time order: `messages` (n,) a numpy array whose
        items' bytes are the messages' data, log_times (n,) int64."""
        records = self.message_records(channel_id, log_times, messages.dtype)
        records["data"] = messages
        self.add_message_records(channel_id, records)

    def _note_times(self, first: int, last: int) -> None:
        self._chunk_times[0] = first if self._chunk_times[0] is None else min(self._chunk_times[0], first)
        self._chunk_times[1] = max(self._chunk_times[1], last)
        self._start_time = first if self._start_time is None else min(self._start_time, first)
        self._end_time = max(self._end_time, last)

    def _write_message_index(self, channel_id: int, parts) -> int:
        """A Message Index record, its (log_time, offset) pairs packed by numpy; its file offset."""
        pairs = np.empty((sum(len(t) for t, _ in parts), 2), dtype="<u8")
        row = 0
        for times, offsets in parts:
            pairs[row:row + len(times), 0], pairs[row:row + len(times), 1] = times, offsets
            row += len(times)
        body = struct.pack("<HI", channel_id, pairs.nbytes) + pairs.tobytes()
        offset = self._stream.tell()
        self._stream.write(struct.pack("<BQ", Opcode.MESSAGE_INDEX, len(body)) + body)
        return offset

    def finish_chunk(self) -> None:
        """Write the chunk in progress (if any) and its message indexes."""
        if not self._pieces:
            return
        data = b"".join(self._pieces)
        compressed = self._compressor.compress(data)
        first, last = self._chunk_times
        chunk_start = self._write_record(_record(
            Opcode.CHUNK, struct.pack("<QQQI", first, last, len(data), zlib.crc32(data)), _string("zstd"),
            struct.pack("<Q", len(compressed)), compressed))
        index_start = self._stream.tell()
        offsets = {channel_id: self._write_message_index(channel_id, parts)
                   for channel_id, parts in self._index.items()}
        self._chunk_indexes.append(_record(
            Opcode.CHUNK_INDEX, struct.pack("<QQQQ", first, last, chunk_start, index_start - chunk_start),
            _id_map(offsets), struct.pack("<Q", self._stream.tell() - index_start), _string("zstd"),
            struct.pack("<QQ", len(compressed), len(data))))
        self._pieces, self._size, self._index = [], 0, defaultdict(list)
        self._chunk_times = [None, 0]

    def finish(self) -> None:
        """The last chunk, the summary section (as mcap's Writer writes it) and the footer."""
        self.finish_chunk()
        self._write_record(_record(Opcode.DATA_END, struct.pack("<I", 0)))
        summary_start = self._stream.tell()
        statistics = _record(
            Opcode.STATISTICS,
            struct.pack("<QHIIII", sum(self._counts.values()), len(self._schemas), len(self._channels),
                        len(self._attachment_indexes), len(self._metadata_indexes), len(self._chunk_indexes)),
            struct.pack("<QQ", self._start_time or 0, self._end_time), _id_map(dict(self._counts)))
        groups, offsets, size = [], [], 0
        for opcode, records in ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                                (Opcode.STATISTICS, [statistics]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                                (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
                                (Opcode.METADATA_INDEX, self._metadata_indexes)):
            group = b"".join(records)
            groups.append(group)
            offsets.append(_record(Opcode.SUMMARY_OFFSET,
                                   struct.pack("<BQQ", opcode, summary_start + size, len(group))))
            size += len(group)
        summary_offset_start = summary_start + size
        summary = b"".join(groups + offsets)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
                         zlib.crc32(summary))
        self._stream.write(summary)
        self._write_record(_record(Opcode.FOOTER,
                                   struct.pack("<QQI", summary_start, summary_offset_start, crc)))
        self._stream.write(MAGIC)
