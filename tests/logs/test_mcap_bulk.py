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
