"""An MCAP writer for many small messages: chunks built in bulk, everything else by the book.

mcap's `Writer.add_message` costs about 4 µs per message in Python (a record object,
struct packing, the chunk's index and statistics, one message at a time); at one
message per physics step that alone outweighs the simulation. `BulkWriter` takes a
whole block of messages of one channel at once: their records are packed with one
struct call each and joined, their message index computed from the lengths. Every
other record (header, schemas, channels, attachments, metadata, chunk and message
indexes, statistics, summary offsets, footer) is written with the mcap library's own
record classes, so the file is what `mcap.writer.Writer` would write; the tests read
it with mcap's seeking and streaming readers.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)

from planquad.logs.format import MAGIC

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
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._start_time, self._end_time = None, 0
        # the chunk in progress: record bytes, and per channel lists of (log times, offsets)
        self._pieces: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[tuple[int, int]]] = defaultdict(list)
        self._chunk_times = [None, 0]
        stream.write(MAGIC)
        self._write_record(Header(profile="", library=library))

    def _write_record(self, record) -> int:
        """Write one record outside chunks; its offset in the file."""
        builder = RecordBuilder()
        record.write(builder)
        offset = self._stream.tell()
        self._stream.write(builder.end())
        return offset

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write_record(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata={})
        self._channels.append(channel)
        self._write_record(channel)
        return channel.id

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        attachment = Attachment(log_time=log_time, create_time=create_time, name=name,
                                media_type=media_type, data=data)
        start = self._write_record(attachment)
        self._attachment_indexes.append(AttachmentIndex(
            offset=start, length=self._stream.tell() - start, log_time=log_time,
            create_time=create_time, data_size=len(data), name=name, media_type=media_type))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        start = self._write_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=start, length=self._stream.tell() - start,
                                                    name=name))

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
        chunk = Chunk(message_start_time=self._chunk_times[0], message_end_time=self._chunk_times[1],
                      uncompressed_size=len(data), uncompressed_crc=zlib.crc32(data),
                      compression="zstd", data=compressed)
        chunk_start = self._write_record(chunk)
        index_start = self._stream.tell()
        offsets = {channel_id: self._write_message_index(channel_id, parts)
                   for channel_id, parts in self._index.items()}
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=chunk_start, chunk_length=index_start - chunk_start,
            message_index_offsets=offsets, message_index_length=self._stream.tell() - index_start,
            compression="zstd", compressed_size=len(compressed), uncompressed_size=len(data)))
        self._pieces, self._size, self._index = [], 0, defaultdict(list)
        self._chunk_times = [None, 0]

    def finish(self) -> None:
        """The last chunk, the summary section (as mcap's Writer writes it) and the footer."""
        self.finish_chunk()
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = self._stream.tell()
        builder = RecordBuilder()
        offsets = []
        statistics = Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time or 0, message_end_time=self._end_time,
            channel_message_counts=dict(self._counts))
        for opcode, records in ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                                (Opcode.STATISTICS, [statistics]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                                (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
                                (Opcode.METADATA_INDEX, self._metadata_indexes)):
            group_start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                         group_length=builder.count - group_start))
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
                         zlib.crc32(summary))
        self._stream.write(summary)
        self._write_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                  summary_crc=crc))
        self._stream.write(MAGIC)
