"""A forger's tools for the evidence tests and the log-structure fuzz: a log's records as plain
lists, an MCAP file rebuilt from them (by mcap's own Writer, so as valid as a file can be), written
after other bytes (a second MCAP appended, its offsets those of the whole file), or with its
summary section rewritten."""

import dataclasses
import io
import struct
import zlib

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Footer, SummaryOffset
from mcap.stream_reader import StreamReader

MAGIC = b"\x89MCAP0\r\n"


@dataclasses.dataclass
class Records:
    """channels: [topic, message encoding, schema, channel metadata]; messages: [topic, log time,
    publish time, data, sequence]; attachments: [name, media type, data, log time, create time];
    metadata: [name, entries]; header: [profile, library]. Lists, so a test may edit them."""

    channels: list
    messages: list
    attachments: list
    metadata: list
    header: list


def records(data: bytes) -> Records:
    """What the indexed reader (mcap's make_reader) reads of a file."""
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    header = reader.get_header()
    channels = [[c.topic, c.message_encoding, summary.schemas[c.schema_id], dict(c.metadata)]
                for c in sorted(summary.channels.values(), key=lambda c: c.id)]
    messages = [[c.topic, m.log_time, m.publish_time, m.data, m.sequence]
                for _, c, m in reader.iter_messages(log_time_order=False)]
    attachments = [[a.name, a.media_type, a.data, a.log_time, a.create_time] for a in reader.iter_attachments()]
    metadata = [[m.name, dict(m.metadata)] for m in reader.iter_metadata()]
    return Records(channels, messages, attachments, metadata, [header.profile, header.library])


def rebuilt(log: Records, *, chunk_size: int = 512 * 1024, compression: str = "zstd", after: bytes = b"") -> bytes:
    """The records as one MCAP file (written after the bytes `after`, its offsets counted from
    the start of the whole)."""
    from mcap.writer import CompressionType, Writer

    out = io.BytesIO()
    out.write(after)
    writer = Writer(out, chunk_size=chunk_size, compression=CompressionType[compression.upper()])
    writer.start(profile=log.header[0], library=log.header[1])
    for name, media_type, data, log_time, create_time in log.attachments:
        writer.add_attachment(create_time, log_time, name, media_type, data)
    for name, entries in log.metadata:
        writer.add_metadata(name, entries)
    ids = {}
    for topic, encoding, schema, metadata in log.channels:
        schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
        ids.setdefault(topic, writer.register_channel(topic, encoding, schema_id, metadata))
    for topic, log_time, publish_time, data, sequence in log.messages:
        channel = ids.get(topic) or ids.setdefault(topic, writer.register_channel(topic, "json", 0))
        writer.add_message(channel, log_time, data, publish_time, sequence)
    writer.finish()
    return out.getvalue()


def summary_records(data: bytes) -> list:
    """The records of a file's summary section, but its summary offsets."""
    footer = Footer.read(_stream(data[-len(MAGIC) - 20:-len(MAGIC)]))
    found = []
    for record in StreamReader(io.BytesIO(data[footer.summary_start:]), skip_magic=True).records:
        if isinstance(record, Footer):
            return found
        if not isinstance(record, SummaryOffset):
            found.append(record)
    return found


def with_summary(data: bytes, edit) -> bytes:
    """The file with its summary section replaced by edit(its records): the data section
    untouched, summary offsets, footer and CRC written as mcap's Writer writes them."""
    footer = Footer.read(_stream(data[-len(MAGIC) - 20:-len(MAGIC)]))
    start = footer.summary_start
    builder = RecordBuilder()
    offsets, group = [], None
    for record in edit(summary_records(data)):
        opcode = _OPCODES[type(record).__name__]
        if group is None or group.group_opcode != opcode:
            group = SummaryOffset(group_opcode=opcode, group_start=start + builder.count, group_length=0)
            offsets.append(group)
        before = builder.count
        record.write(builder)
        group.group_length += builder.count - before
    offset_start = start + builder.count
    for offset in offsets:
        offset.write(builder)
    summary = builder.end()
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, start, offset_start), zlib.crc32(summary))
    end = RecordBuilder()
    Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc).write(end)
    return data[:start] + summary + end.end() + MAGIC


_OPCODES = {"Schema": Opcode.SCHEMA, "Channel": Opcode.CHANNEL, "Statistics": Opcode.STATISTICS,
            "ChunkIndex": Opcode.CHUNK_INDEX, "AttachmentIndex": Opcode.ATTACHMENT_INDEX,
            "MetadataIndex": Opcode.METADATA_INDEX}


def _stream(data: bytes):
    from mcap.data_stream import ReadDataStream

    return ReadDataStream(io.BytesIO(data))
