"""What an MCAP's chunks may cost a reader: bounded by the file, not by what they inflate to.

Regressions of attack31 (planquad/logs/layout.py):
- a 5 KB cut log whose one zstd chunk inflates to 60 MiB of copies of one channel record: 2 million
  declarations, each parsed and compared, took `replay` 3 min 48 s (no reader counted them);
- 8 chunks of 16 KB in all, each one 60 MiB schema: 770 MB held (every schema is kept, and a cut
  log has no summary to bound them);
- one 5 KB chunk of 2 million empty /tf messages: 58 s and 460 MB before the 1,025th message was
  refused, since a chunk's messages were all parsed before the first was handed on.
A re-chunked log whose chunks each re-declare their channels (as the mcap CLI writes them) still
verifies.
"""

import io
import tracemalloc
import zlib

import pytest
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, Header, Message, Schema

from planquad.cli.app import main
from planquad.logs import layout
from planquad.logs.reader import read_log

MAX_DECLARATIONS = 1 << 16
MAX_DECLARATION_BYTES = 1 << 17
MAX_DECLARED = 256
MAGIC = b"\x89MCAP0\r\n"


def _record(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _chunk(raw: bytes, *, compress: bool = True, start: int = 0, end: int = 0) -> bytes:
    data = zstandard.ZstdCompressor(level=19).compress(raw) if compress else raw
    return _record(Chunk(message_start_time=start, message_end_time=end, uncompressed_size=len(raw),
                         uncompressed_crc=zlib.crc32(raw), compression="zstd" if compress else "", data=data))


def _cut_log(*chunks: bytes) -> bytes:
    """A log cut short (no summary, no footer) holding these chunks: no summary bounds them."""
    return MAGIC + _record(Header(profile="", library="planquad 0.8.0")) + b"".join(chunks)


def _refused(tmp_path, data: bytes, capsys) -> str:
    path = tmp_path / "bomb.mcap"
    path.write_bytes(data)
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("planquad: error:") and len(err.strip().splitlines()) == 1, err
    return err


def _channel(ident: int = 1, topic: str = "/x") -> Channel:
    return Channel(id=ident, topic=topic, message_encoding="json", schema_id=0, metadata={})


def test_a_chunk_of_copies_of_one_channel_record_is_refused_at_the_second(tmp_path, capsys):
    copies = _record(_channel()) * 10_000
    err = _refused(tmp_path, _cut_log(_chunk(copies)), capsys)
    assert "a channel declared twice in one chunk" in err


def test_a_channel_repeated_in_more_chunks_than_any_log_has_is_refused(tmp_path, capsys):
    one = _chunk(_record(_channel()), compress=False)
    err = _refused(tmp_path, _cut_log(*[one] * (layout.MAX_DECLARATIONS + 1)), capsys)
    assert f"more than {layout.MAX_DECLARATIONS} schema and channel records" in err


def test_schemas_that_inflate_past_any_planquad_writes_are_refused(tmp_path, capsys):
    big = Schema(id=1, name="s", encoding="protobuf", data=b"\x01" * (layout.MAX_DECLARATION_BYTES + 1))
    err = _refused(tmp_path, _cut_log(_chunk(_record(big))), capsys)
    assert f"a schema record of {layout.MAX_DECLARATION_BYTES + 1 + 2 + 4 + 1 + 4 + 8 + 4} bytes" in err
    many = b"".join(_record(Schema(id=i, name=f"s{i}", encoding="protobuf", data=b""))
                    for i in range(1, layout.MAX_DECLARED + 2))
    err = _refused(tmp_path, _cut_log(_chunk(many)), capsys)
    assert f"more than {layout.MAX_DECLARED} schemas" in err


def test_a_chunk_of_two_million_messages_is_refused_at_the_first_one_too_many(tmp_path):
    """The reader counts a chunk's messages as they are parsed: refused at the 1,025th /tf message
    with the chunk's 16 MiB of data and little else held (before: every message of the chunk as
    a Python object first, ~150 MB here)."""
    message = _record(Message(channel_id=1, sequence=0, log_time=0, publish_time=0, data=b""))
    raw = _record(_channel(topic="/tf")) + message * ((16 << 20) // len(message))
    path = tmp_path / "bomb.mcap"
    path.write_bytes(_cut_log(_chunk(raw)))
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="1025 /tf messages after 0 steps"):
            read_log(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 40 << 20, f"{peak / 2**20:.0f} MiB held"


def _redeclaring(log, chunk_size: int) -> bytes:
    """The records as one MCAP whose every chunk declares the schemas and channels of its messages
    (as the mcap CLI re-chunks a file), written by mcap's Writer."""
    from mcap.writer import CompressionType, Writer

    out = io.BytesIO()
    writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    builder = writer._Writer__chunk_builder
    writer.start(profile=log.header[0], library=log.header[1])
    for name, media_type, data, log_time, create_time in log.attachments:
        writer.add_attachment(create_time, log_time, name, media_type, data)
    for name, entries in log.metadata:
        writer.add_metadata(name, entries)
    ids, declared = {}, {}
    for topic, encoding, schema, metadata in log.channels:
        schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
        ids[topic] = writer.register_channel(topic, encoding, schema_id, metadata)
        declared[ids[topic]] = (Schema(id=schema_id, name=schema.name, encoding=schema.encoding, data=schema.data),
                                Channel(id=ids[topic], topic=topic, message_encoding=encoding,
                                        schema_id=schema_id, metadata=metadata))
    in_chunk, last = set(ids.values()), 0     # the first chunk holds what register_* wrote
    for topic, log_time, publish_time, data, sequence in log.messages:
        channel = ids[topic]
        if builder.num_messages == 0 and last > 0:
            in_chunk = set()
        if channel not in in_chunk:
            schema, record = declared[channel]
            if all(declared[c][0].id != schema.id for c in in_chunk):
                builder.add_schema(schema)
            builder.add_channel(record)
            in_chunk.add(channel)
        writer.add_message(channel, log_time, data, publish_time, sequence)
        last = builder.num_messages
    writer.finish()
    return out.getvalue()


def test_a_log_whose_chunks_each_redeclare_their_channels_verifies(tmp_path, capsys):
    from log_records import records

    genuine = tmp_path / "b.mcap"
    assert main(["run", "scenarios/case_b.yaml", "--set", "duration=0.3", "--log", str(genuine)]) == 0
    redeclared = tmp_path / "redeclared.mcap"
    redeclared.write_bytes(_redeclaring(records(genuine.read_bytes()), chunk_size=4096))
    capsys.readouterr()
    assert main(["replay", str(redeclared), "--verify"]) == 0, capsys.readouterr().err


def test_chunks_that_inflate_a_thousandfold_are_refused_before_they_are_read(tmp_path, capsys):
    """Chunks of 60 one-MiB JSON steps padded with blanks (each step valid, each chunk ~5 KB): an
    88 KB file of 20 took replay 11 s (a 1 MB file 100 s); now refused at the chunk that takes
    the file past 64 MiB + 1024 times its size, before inflating it."""
    import orjson
    from mcap.records import MessageIndex

    from planquad.sim.records import STEP_FIELDS

    step = {name: 0.0 if not shape else [0.0] * shape[0] for name, (shape, _) in STEP_FIELDS.items()}
    body = orjson.dumps(step)
    padded = body[:-1] + b" " * ((1 << 20) - len(body) - 64) + b"}"
    message = _record(Message(channel_id=1, sequence=0, log_time=0, publish_time=0, data=padded))
    raw = _record(_channel(topic="/planquad/step")) + message * 60
    start = len(raw) - 60 * len(message)
    chunk = _chunk(raw) + _record(MessageIndex(channel_id=1, records=[(0, start + i * len(message))
                                                                       for i in range(60)]))
    err = _refused(tmp_path, _cut_log(*[chunk] * 3), capsys)
    assert "inflate to more than 1024 times the file's" in err and "decompression bomb" in err
