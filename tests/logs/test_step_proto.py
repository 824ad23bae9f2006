"""The protobuf step record (planquad.logs.step_proto) against protobuf itself, and hostile logs
that claim to hold it."""

import re

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from planquad.errors import LogError
from planquad.logs import step_proto
from planquad.logs.reader import open_log, read_log
from planquad.logs.writer import DERIVED_FIELDS, RunLogWriter
from planquad.sim.records import STEP_FIELDS, StepBlock

METADATA = {"planquad": "0.7.0", "mujoco": "4.1.0"}
NAMED = ("/planquad/controller", "/planquad/controller_states", "/planquad/aero", "/planquad/motor")


def random_block(rng, n, t0=0.0):
    fields = {f: rng.normal(size=(n, *shape)) for f, (shape, _) in STEP_FIELDS.items()}
    fields["t"] = t0 + 1e-3 * np.arange(n)
    return StepBlock(**fields)


def write(path, blocks, **kwargs):
    with RunLogWriter(path, scenario_name="case_t", scenario_text="duration: 1.0\n", model_xml="<mujoco/>",
                      model_mjb=b"mjb", reference_path=np.zeros((2, 2)), arm=1.0, metadata=METADATA,
                      **kwargs) as writer:
        for block in blocks:
            writer.write_block(block)
        writer.write_summary({"outcome": "completed"})


def step_class(schema_data: bytes = step_proto.SCHEMA):
    """The message class protobuf builds from the schema bytes alone, as Foxglove and mcap's
    protobuf decoder do."""
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema_data).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(step_proto.SCHEMA_NAME))


def bits(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).view(np.int64)


@pytest.fixture
def rng():
    return np.random.default_rng(2512)


def test_the_schema_is_the_descriptor_protobuf_builds_for_it():
    expected = descriptor_pb2.FileDescriptorSet()
    file = expected.file.add(name="planquad/Step.proto", package="planquad", syntax="proto2")
    message = file.message_type.add(name="Step")
    for number, (name, shape) in enumerate({**{n: s for n, (s, _) in STEP_FIELDS.items()},
                                            **{n: s for n, (s, _) in DERIVED_FIELDS.items()}}.items(), start=1):
        field = message.field.add(name=name, number=number, type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                                  label=descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED if shape
                                  else descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)
        if shape:
            field.options.packed = True
    assert step_proto.SCHEMA == expected.SerializeToString()
    assert list(step_proto.DERIVED) == list(DERIVED_FIELDS)
    assert step_proto.SIZE == 310      # 36 doubles, 12 keys, 10 lengths


def test_messages_are_what_protobuf_serializes_bit_for_bit(rng):
    """Random values and the edge cases (zeros, -0.0, NaN with a payload, infinities, subnormals):
    protobuf parses each message to the same bits, and serializes the same message to the same bytes."""
    block = random_block(rng, 64)
    block.x[0] = [0.0, -0.0, np.inf, -np.inf, 5e-324, 1.7976931348623157e308]
    block.t[0] = 0.0
    block.kappa_plus[:3] = [np.nan, 0.0, -0.0]
    block.u[1, 0] = np.frombuffer(np.int64(0x7FF0_0000_0000_0ABC).tobytes(), np.float64)[0]   # a signalling NaN
    block.saturated[:] = 0.0
    derived = {"position_error": block.x[:, [0, 2]] - block.x_ref[:, [0, 2]]}
    data = step_proto.encode(block, derived).tobytes()
    Step = step_class()
    for i in range(len(block)):
        raw = data[i * step_proto.SIZE:(i + 1) * step_proto.SIZE]
        parsed = Step.FromString(raw)
        for name, shape in step_proto.FIELDS.items():
            ours = (derived[name] if name in derived else getattr(block, name))[i]
            np.testing.assert_array_equal(bits(getattr(parsed, name)), bits(ours), err_msg=f"{name} step {i}")
        assert parsed.SerializeToString() == raw, i
    np.testing.assert_array_equal(bits(step_proto.decode(data, len(block))),
                                  bits(np.concatenate([getattr(block, f).reshape(len(block), -1)
                                                       for f in STEP_FIELDS], axis=1)))


def test_a_log_reads_back_bit_for_bit_and_as_plain_readers_see_it(tmp_path, rng):
    """planquad's reader, mcap's reader with mcap-protobuf-support's decoder, and a class built from
    the channel's schema alone all read the same bits, NaN payloads included."""
    blocks = [random_block(rng, n, t0) for n, t0 in ((700, 0.0), (1, 0.7), (2000, 0.701))]
    blocks[0].kappa_plus[5] = -np.nan
    write(tmp_path / "a.mcap", blocks, chunk_size=64 * 1024)
    steps = StepBlock.concat(blocks)
    log = read_log(tmp_path / "a.mcap")
    assert log.step_encoding == "protobuf"
    for name in STEP_FIELDS:
        np.testing.assert_array_equal(bits(getattr(log.steps, name)), bits(getattr(steps, name)), err_msg=name)
    decoder_factory = pytest.importorskip("mcap_protobuf.decoder").DecoderFactory
    with open(tmp_path / "a.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[decoder_factory()])
        decoded = list(reader.iter_decoded_messages(topics=["/planquad/step"]))
    schema, channel, message, _ = decoded[0]
    assert (schema.name, schema.encoding, channel.message_encoding) == ("planquad.Step", "protobuf", "protobuf")
    assert len(decoded) == len(steps)
    for i, (_, _, message, step) in enumerate(decoded):
        assert message.log_time == message.publish_time == round(steps.t[i] * 1e9)
    np.testing.assert_array_equal(bits([s.t for *_, s in decoded]), bits(steps.t))
    np.testing.assert_array_equal(bits([list(s.x) for *_, s in decoded]), bits(steps.x))
    np.testing.assert_array_equal(bits([s.kappa_plus for *_, s in decoded]), bits(steps.kappa_plus))
    np.testing.assert_array_equal(bits([list(s.position_error) for *_, s in decoded]),
                                  bits(steps.x[:, [0, 2]] - steps.x_ref[:, [0, 2]]))


def test_the_json_encoding_writes_what_releases_before_0_7_0_wrote(tmp_path, rng):
    blocks = [random_block(rng, 30)]
    write(tmp_path / "p.mcap", blocks)
    write(tmp_path / "j.mcap", blocks, encoding="json")
    with open(tmp_path / "j.mcap", "rb") as f:
        (schema, channel, _), *_ = make_reader(f).iter_messages(topics=["/planquad/step"])
    assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
    a, b = read_log(tmp_path / "p.mcap"), read_log(tmp_path / "j.mcap")
    assert (a.step_encoding, b.step_encoding) == ("protobuf", "json")
    for name in STEP_FIELDS:
        np.testing.assert_array_equal(bits(getattr(a.steps, name)), bits(getattr(b.steps, name)))
    with pytest.raises(ValueError, match=re.escape("encoding: expected one of protobuf, json, got 'cbor'")):
        write(tmp_path / "c.mcap", blocks, encoding="cbor")


def test_files_are_smaller_than_json(tmp_path, rng):
    """Smooth values, as a run logs them: the protobuf record takes less room than JSON's."""
    t = 1e-3 * np.arange(3000)
    fields = {f: np.sin(t[:, None] * (1 + np.arange(int(np.prod(shape)) or 1))).reshape(3000, *shape)
              for f, (shape, _) in STEP_FIELDS.items()}
    block = StepBlock(**{**fields, "t": t})
    write(tmp_path / "p.mcap", [block])
    write(tmp_path / "j.mcap", [block], encoding="json")
    assert (tmp_path / "p.mcap").stat().st_size < 0.9 * (tmp_path / "j.mcap").stat().st_size


# --- hostile logs: each refused in one line (LogError through open_log), never a crash


def _forge(tmp_path, rng, *, schema=step_proto.SCHEMA, schema_name=step_proto.SCHEMA_NAME,
           messages=None, encoding="protobuf"):
    """A log written record by record with mcap's own writer: a planquad-looking log whose step
    channel has the given schema and messages."""
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "forged.mcap"
    block = random_block(rng, 5)
    good = step_proto.encode(block, {"position_error": np.zeros((5, 2))}).tobytes()
    if messages is None:
        messages = [good[i * step_proto.SIZE:(i + 1) * step_proto.SIZE] for i in range(5)]
    with open(path, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(library="planquad 0.7.0")
        schema_id = writer.register_schema(schema_name, "protobuf" if encoding == "protobuf" else "jsonschema",
                                           schema)
        channel = writer.register_channel("/planquad/step", encoding, schema_id)
        for i, data in enumerate(messages):
            writer.add_message(channel, log_time=i * 10**6, data=data, publish_time=i * 10**6)
        writer.add_metadata("planquad", {"planquad": "0.7.0"})
        writer.finish()
    return path


def test_a_forged_log_of_good_messages_reads(tmp_path, rng):
    """The reference for the hostile cases below: the same forge with nothing changed reads."""
    assert len(open_log(_forge(tmp_path, rng)).steps) == 5


@pytest.mark.parametrize("case, match", [
    ("wrong schema", "protobuf schema is not planquad.Step as planquad writes it"),
    ("wrong schema name", "protobuf schema is not planquad.Step as planquad writes it"),
    ("truncated message", "a /planquad/step message of 309 bytes, expected 310"),
    ("longer message", "a /planquad/step message of 319 bytes, expected 310"),
    ("mismatched field count", "whose x length byte is 40, expected 48"),
    ("huge declared length", "whose x_ref length byte is 255, expected 48"),
    ("fields swapped", "whose t key byte is 18, expected 9"),
    ("unknown encoding", "message encoding 'cbor'"),
])
def test_hostile_step_records_are_refused_in_one_line(tmp_path, rng, case, match):
    good = step_proto.encode(random_block(rng, 5), {"position_error": np.zeros((5, 2))}).tobytes()
    one = [good[i * step_proto.SIZE:(i + 1) * step_proto.SIZE] for i in range(5)]
    x_at = 1 + 8                                       # t's key and value, then x's key
    x_ref_at = x_at + 2 + 48
    forged = {
        "wrong schema": dict(schema=step_proto.SCHEMA.replace(b"kappa_plus", b"kappa_minu")),
        "wrong schema name": dict(schema_name="planquad.Steps"),
        "truncated message": dict(messages=one[:4] + [one[4][:-1]]),
        "longer message": dict(messages=[one[0] + b"\x09" + bytes(8)] + one[1:]),
        "mismatched field count": dict(messages=[one[0][:x_at + 1] + b"\x28" + one[0][x_at + 2:]] + one[1:]),
        "huge declared length": dict(messages=one[:3] + [one[3][:x_ref_at + 1] + b"\xff" + one[3][x_ref_at + 2:]]
                                     + one[4:]),
        "fields swapped": dict(messages=one[:2] + [b"\x12" + one[2][1:]] + one[3:]),
        "unknown encoding": dict(encoding="cbor"),
    }[case]
    path = _forge(tmp_path, rng, **forged)
    with pytest.raises(LogError) as error:
        open_log(path)
    line = str(error.value)
    assert "\n" not in line and match in line, line


def test_the_shipped_foxglove_layouts_paths_resolve_in_protobuf_steps(tmp_path, rng):
    """Each plot path of foxglove/planquad-layout.json, as Foxglove resolves it in a message decoded
    from the channel's schema: the field exists, is repeated, and the index is in range."""
    import json

    from conftest import REPO

    layout = json.loads((REPO / "foxglove" / "planquad-layout.json").read_text())
    paths = [p["value"] for panel in layout["configById"].values() for p in panel.get("paths", [])]
    block = random_block(rng, 3)
    write(tmp_path / "a.mcap", [block])
    with open(tmp_path / "a.mcap", "rb") as f:
        (schema, _, message), *_ = make_reader(f).iter_messages(topics=["/planquad/step"])
    step = step_class(schema.data).FromString(message.data)
    derived = {"position_error": block.x[0, [0, 2]] - block.x_ref[0, [0, 2]]}
    for path in paths:
        topic, field, index = re.fullmatch(r"(/planquad/\w+)\.(\w+)(?:\[(\d+)\])?", path).groups()
        if topic != "/planquad/step":        # a named topic: its field in the schema a run makes
            assert topic in NAMED and index is None, path
            continue
        expected = derived[field] if field in derived else getattr(block, field)[0]
        assert getattr(step, field)[int(index)] == expected[int(index)], path
    assert any(p.startswith("/planquad/step.") for p in paths)


def test_a_foxglove_path_on_a_named_topic_resolves_by_its_logged_name(tmp_path, rng):
    """/planquad/aero.wind_X and the like, as a layout would name them: a field of the message protobuf
    builds from the channel's schema, holding the value logged."""
    from planquad.sim.aero import RECORD_NAMES

    block = random_block(rng, 3)
    block = StepBlock(**{f: getattr(block, f) for f in STEP_FIELDS}, aero=rng.normal(size=(3, 10)))
    write(tmp_path / "a.mcap", [block], aero=True)
    with open(tmp_path / "a.mcap", "rb") as f:
        (schema, _, message), *_ = make_reader(f).iter_messages(topics=["/planquad/aero"])
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    aero = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(message.data)
    for j, name in enumerate(RECORD_NAMES):
        assert getattr(aero, name) == block.aero[0, j], name


# --- hostile named topics (planquad.logs.named_proto): each refused in one line too


def _forge_named(tmp_path, rng, *, topic="/planquad/aero", schema_name="planquad.Aerodynamics", schema=None,
                 messages=None, encoding="protobuf", channels=1):
    """A forged log with good steps and one named topic whose schema and messages are given."""
    from mcap.writer import CompressionType, Writer

    from planquad.logs import named_proto
    from planquad.sim.aero import RECORD_NAMES

    proto = named_proto.record("planquad.Aerodynamics", RECORD_NAMES)
    schema = proto.schema if schema is None else schema
    if messages is None:
        data = proto.encode(1e-3 * np.arange(5), rng.normal(size=(5, len(RECORD_NAMES)))).tobytes()
        messages = [data[i * proto.size:(i + 1) * proto.size] for i in range(5)]
    block = random_block(rng, 5)
    good = step_proto.encode(block, {"position_error": np.zeros((5, 2))}).tobytes()
    path = tmp_path / "forged_named.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(library="planquad 0.7.0")
        step_schema = writer.register_schema(step_proto.SCHEMA_NAME, "protobuf", step_proto.SCHEMA)
        step_channel = writer.register_channel("/planquad/step", "protobuf", step_schema)
        named_schema = writer.register_schema(schema_name, "protobuf", schema)
        named = [writer.register_channel(topic, encoding, named_schema) for _ in range(channels)]
        for i in range(5):
            writer.add_message(step_channel, log_time=i * 10**6, data=good[i * 310:(i + 1) * 310],
                               publish_time=i * 10**6)
        for i, data in enumerate(messages):
            writer.add_message(named[0], log_time=i * 10**6, data=data, publish_time=i * 10**6)
        writer.add_metadata("planquad", {"planquad": "0.7.0"})
        writer.finish()
    return path


def test_a_forged_log_of_good_named_messages_reads(tmp_path, rng):
    log = open_log(_forge_named(tmp_path, rng))
    assert log.steps.aero.shape == (5, 10)


def _aero_schema(change):
    from planquad.logs import named_proto
    from planquad.sim.aero import RECORD_NAMES

    return change(named_proto.record("planquad.Aerodynamics", RECORD_NAMES).schema)


def _without_json_name(schema: bytes) -> bytes:
    files = descriptor_pb2.FileDescriptorSet.FromString(schema)
    files.file[0].message_type[0].field[3].ClearField("json_name")
    return files.SerializeToString()


@pytest.mark.parametrize("case, match", [
    ("field renamed", "its planquad.Aerodynamics schema is not the one planquad writes for its names"),
    ("json_name dropped", "a field without its json_name"),
    ("wrong schema name", "/planquad/aero channel's schema is not planquad.Aerodynamics in protobuf"),
    ("truncated schema", "past its message's end"),
    ("overlong varint", "a truncated or overlong varint"),
    ("bad wire type", "wire type 7"),
    ("huge schema", "expected at most 65536"),
    ("two names alike", "names must be distinct non-empty strings other than t"),
    ("truncated message", "a /planquad/aero message of 98 bytes, expected 99"),
    ("key changed", "a /planquad/aero message whose wind_Z key is 0x11, expected 0x19"),
    ("unknown encoding", "/planquad/aero channel has message encoding 'cbor'"),
    ("two channels", "two /planquad/aero channels"),
])
def test_hostile_named_records_are_refused_in_one_line(tmp_path, rng, case, match):
    from planquad.logs import named_proto
    from planquad.sim.aero import RECORD_NAMES

    proto = named_proto.record("planquad.Aerodynamics", RECORD_NAMES)
    data = proto.encode(1e-3 * np.arange(5), rng.normal(size=(5, 10))).tobytes()
    one = [data[i * 99:(i + 1) * 99] for i in range(5)]
    wind_z_key = 9 * 2                               # after t's and wind_X's key and value
    forged = {
        "field renamed": dict(schema=_aero_schema(lambda s: s.replace(b"\x0a\x06wind_X", b"\x0a\x06wind_Y", 1))),
        "json_name dropped": dict(schema=_aero_schema(_without_json_name)),
        "wrong schema name": dict(schema_name="planquad.Motors"),
        "truncated schema": dict(schema=_aero_schema(lambda s: s[:-3])),
        "overlong varint": dict(schema=b"\x0a" + b"\xff" * 11),
        "bad wire type": dict(schema=b"\x0f"),
        "huge schema": dict(schema=b"\x0a\x00" * 40000),
        "two names alike": dict(schema=named_proto.record("planquad.Aerodynamics", ("a", "b")).schema
                                .replace(b"R\x01b", b"R\x01a")),
        "truncated message": dict(messages=one[:4] + [one[4][:-1]]),
        "key changed": dict(messages=one[:1] + [one[1][:wind_z_key] + b"\x11" + one[1][wind_z_key + 1:]] + one[2:]),
        "unknown encoding": dict(encoding="cbor"),
        "two channels": dict(channels=2),
    }[case]
    path = _forge_named(tmp_path, rng, **forged)
    with pytest.raises(LogError) as error:
        open_log(path)
    line = str(error.value)
    assert "\n" not in line and match in line, line
