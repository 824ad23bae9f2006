"""The bulk MCAP writer against mcap's own readers (seeking with indexes, and streaming)."""

import io

import numpy as np
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from planquad.logs.mcap_bulk import BulkWriter


def _file(rng, chunk_size=4096):
    stream = io.BytesIO()
    writer = BulkWriter(stream, chunk_size=chunk_size, library="test")
    schema = writer.register_schema("s", "jsonschema", b"{}")
    a, b = writer.register_channel("/a", "json", schema), writer.register_channel("/b", "json", schema)
    writer.add_attachment(0, 0, "x.bin", "application/octet-stream", b"\x00\x01")
    writer.add_metadata("meta", {"k": "v"})
    sent = []
    t = 0
    for _ in range(7):
        n = int(rng.integers(1, 300))
        times = list(range(t, t + n))
        datas = [bytes(rng.integers(0, 255, int(rng.integers(0, 90)), dtype=np.uint8)) for _ in times]
        writer.add_messages(a, times, datas)
        sent += [("/a", ti, d) for ti, d in zip(times, datas)]
        writer.add_message(b, times[-1], b"b%d" % t, times[-1])
        sent.append(("/b", times[-1], b"b%d" % t))
        t += n
    writer.finish()
    return stream.getvalue(), sent


def test_seeking_reader_finds_every_message_and_time_ranges(rng=np.random.default_rng(5)):
    data, sent = _file(rng)
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary.statistics.message_count == len(sent) and len(summary.chunk_indexes) > 3
    got = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=True)]
    assert sorted(got, key=lambda r: (r[1], r[0])) == sorted(sent, key=lambda r: (r[1], r[0]))
    lo, hi = 250, 900
    window = [(c.topic, m.log_time, m.data) for _, c, m in
              reader.iter_messages(topics=["/a"], starting_at=lo, ending_before=hi)]
    assert window == [r for r in sent if r[0] == "/a" and lo <= r[1] < hi]
    assert [a.name for a in reader.iter_attachments()] == ["x.bin"]
    assert [m.metadata for m in reader.iter_metadata()] == [{"k": "v"}]


def test_streaming_reader_reads_it_with_crcs_checked(rng=np.random.default_rng(6)):
    data, sent = _file(rng, chunk_size=1 << 20)
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True).records)
    assert type(records[-1]).__name__ == "Footer"


def test_every_record_is_the_bytes_mcaps_own_record_classes_write(rng=np.random.default_rng(7)):
    """BulkWriter packs its records itself (planquad imports no mcap.records to write a log):
    each record mcap's streaming reader finds, written again by mcap's own class, gives the
    file back byte for byte (chunks whole; attachments, metadata, both maps, the summary)."""
    from mcap.data_stream import RecordBuilder
    from mcap.opcode import Opcode

    from planquad.logs.format import MAGIC
    from planquad.logs.mcap_bulk import Opcode as BulkOpcode

    assert {name: getattr(BulkOpcode, name) for name in Opcode.__members__} == {
        name: int(value) for name, value in Opcode.__members__.items()}
    for chunk_size in (512, 4096, 1 << 20):
        data, _ = _file(rng, chunk_size=chunk_size)
        builder = RecordBuilder()
        records = list(StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records)
        for record in records:
            record.write(builder)
        assert {type(r).__name__ for r in records} >= {
            "Header", "Schema", "Channel", "Attachment", "Metadata", "Chunk", "MessageIndex", "DataEnd",
            "Statistics", "ChunkIndex", "AttachmentIndex", "MetadataIndex", "SummaryOffset", "Footer"}
        assert MAGIC + builder.end() + MAGIC == data


def test_the_files_are_those_the_writer_on_mcaps_record_classes_wrote():
    """The two files above as planquad 0.8.0's BulkWriter wrote them (its records through
    mcap.records' classes), by SHA-256: the same bytes, values included."""
    import hashlib

    digests = [hashlib.sha256(_file(np.random.default_rng(seed), **kw)[0]).hexdigest()
               for seed, kw in ((5, {}), (6, {"chunk_size": 1 << 20}))]
    assert digests == ["1dd89dff48b1d338a38e6ffb94f3ef2e3005898314147b30b2a8107b324a1f77",
                       "787d721b713e58c83b80241eef6e445881a11e3003d5101cc058f13a7f979685"]
