"""The named topics' protobuf records (planquad.logs.named_proto) against protobuf itself, and logs
that hold them read back bit for bit by planquad's reader and by the stock ones."""

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory
from mcap.reader import make_reader

from planquad.logs import named_proto
from planquad.logs.reader import read_log
from planquad.logs.writer import NAMED_TOPICS, RunLogWriter
from planquad.sim.aero import RECORD_NAMES
from planquad.sim.records import STEP_FIELDS, StepBlock

METADATA = {"planquad": "0.7.0", "mujoco": "4.1.0"}
FC_NAMES = ("command_time", "command_computed", "measured_X", "measured_Z", "measured_theta", "measured_thetadot",
            *(f"{k}_{c}" for k in ("estimate", "variance") for c in ("X", "Xdot", "Z", "Zdot", "theta", "thetadot")),
            "nees", "estimate_gyro_bias", "variance_gyro_bias",
            *(f"{k}_{c}" for k in ("estimate", "variance") for c in ("thrust_scale", "accel_X", "accel_Z", "torque_scale")))


def bits(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).view(np.int64)


def message_class(schema_name: str, schema: bytes):
    """The class protobuf builds from the schema bytes alone, as Foxglove and mcap-protobuf-support do."""
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def edge_values(rng, n, k):
    values = rng.normal(size=(n, k))
    values[0, :min(k, 6)] = [0.0, -0.0, np.inf, -np.inf, 5e-324, 1.7976931348623157e308][:min(k, 6)]
    values[1, 0] = np.frombuffer(np.int64(0x7FF0_0000_0000_0ABC).tobytes(), np.float64)[0]   # a signalling NaN
    values[2, -1] = -np.nan
    return values


@pytest.mark.parametrize("names", [RECORD_NAMES, FC_NAMES, ("z",), tuple(f"s{i}" for i in range(64))])
def test_schema_is_the_descriptor_protobuf_builds_and_messages_are_its_bytes(names):
    """The schema against descriptor_pb2, field by field (json_name the logged name); each message
    parses to the same bits and serializes back to the same bytes (keys of 2 bytes from field 16)."""
    proto = named_proto.record("planquad.ControllerSignals", names)
    expected = descriptor_pb2.FileDescriptorSet()
    file = expected.file.add(name="planquad/ControllerSignals.proto", package="planquad", syntax="proto2")
    message = file.message_type.add(name="ControllerSignals")
    for number, name in enumerate(("t", *names), start=1):
        message.field.add(name=name, number=number, json_name=name,
                          type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                          label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)
    assert proto.schema == expected.SerializeToString()
    assert proto.fields == names
    assert proto.size == 9 * (len(names) + 1) + max(0, len(names) + 1 - 15)
    rng = np.random.default_rng(7)
    t, values = 1e-3 * np.arange(40), edge_values(rng, 40, len(names))
    data = proto.encode(t, values).tobytes()
    cls = message_class("planquad.ControllerSignals", proto.schema)
    for i in range(40):
        raw = data[i * proto.size:(i + 1) * proto.size]
        parsed = cls.FromString(raw)
        assert bits(parsed.t) == bits(t[i])
        np.testing.assert_array_equal(bits([getattr(parsed, f) for f in proto.fields]), bits(values[i]))
        assert parsed.SerializeToString() == raw, i
    np.testing.assert_array_equal(bits(proto.decode(data, 40, "/planquad/controller")), bits(values))
    assert named_proto.names_from_schema("planquad.ControllerSignals", proto.schema) == names


def test_names_that_are_not_protobuf_identifiers_are_mapped_and_the_mapping_is_in_the_schema():
    """A name protobuf cannot take as a field gets one made from it; its json_name keeps the logged
    name, so protobuf's own JSON form of a message has the logged names as keys; protobuf's pool
    accepts the schema (no two fields, nor their lowerCamelCase JSON names, alike)."""
    names = ("rotor-1 speed", "1st", "a_b", "aB", "é", "_", "t_", "rotor_1_speed")   # t_ is t in JSON
    fields = named_proto.field_names(names)
    assert fields == ("rotor_1_speed", "_1st", "a_b", "aB_4", "_", "__6", "t__7", "rotor_1_speed_8")
    assert all(named_proto.IDENTIFIER.fullmatch(f) for f in fields)
    proto = named_proto.record("planquad.Motors", names)
    cls = message_class("planquad.Motors", proto.schema)
    step = cls.FromString(proto.encode(np.array([0.5]), np.arange(len(names), dtype=float)[None]).tobytes())
    assert json_format.MessageToDict(step) == {"t": 0.5, **{n: float(i) for i, n in enumerate(names)}}
    assert named_proto.names_from_schema("planquad.Motors", proto.schema) == names
    with pytest.raises(ValueError, match="distinct non-empty strings other than t"):
        named_proto.record("planquad.Motors", ("a", "a"))
    with pytest.raises(ValueError, match="at most 256"):
        named_proto.record("planquad.Motors", tuple(f"s{i}" for i in range(257)))


def write(path, block, **kwargs):
    with RunLogWriter(path, scenario_name="case_t", scenario_text="duration: 1.0\n", model_xml="<mujoco/>",
                      model_mjb=b"mjb", reference_path=np.zeros((2, 2)), arm=1.0, metadata=METADATA,
                      **kwargs) as writer:
        for i in range(0, len(block), 700):
            writer.write_block(block.slice(i, i + 700))
        writer.write_summary({"outcome": "completed"})


def named_block(rng, n, k_signals, k_states, k_motor):
    fields = {f: rng.normal(size=(n, *shape)) for f, (shape, _) in STEP_FIELDS.items()}
    fields["t"] = 1e-3 * np.arange(n)
    return StepBlock(**fields, signals=edge_values(rng, n, k_signals), states=edge_values(rng, n, k_states),
                     aero=edge_values(rng, n, len(RECORD_NAMES)), motor=edge_values(rng, n, k_motor))


def test_a_log_of_every_named_topic_reads_back_bit_for_bit_as_plain_readers_see_it(tmp_path):
    """planquad's reader gets the bits written (NaN payloads too), in protobuf and in JSON (where
    JSON can say them: finite values); mcap's reader with mcap-protobuf-support's decoder gets each
    field under its name, and the schema, channel and times planquad documents."""
    rng = np.random.default_rng(25)
    motor = ("omega_1", "omega_2", "omega_cmd_1", "omega_cmd_2", "torque_1", "torque_2", "yaw_torque")
    block = named_block(rng, 2000, len(FC_NAMES), 2, len(motor))
    kwargs = dict(signal_names=FC_NAMES, state_names=("i_X", "i_Z"), aero=True, motor_names=motor)
    write(tmp_path / "p.mcap", block, chunk_size=64 * 1024, **kwargs)
    log = read_log(tmp_path / "p.mcap")
    assert (log.signal_names, log.state_names, log.motor_names) == (FC_NAMES, ("i_X", "i_Z"), motor)
    for field in ("signals", "states", "aero", "motor"):
        np.testing.assert_array_equal(bits(getattr(log.steps, field)), bits(getattr(block, field)), err_msg=field)
    decoder = pytest.importorskip("mcap_protobuf.decoder").DecoderFactory
    topics = {field: NAMED_TOPICS[field][0] for field in ("signals", "states", "aero", "motor")}
    names = {"signals": FC_NAMES, "states": ("i_X", "i_Z"), "aero": RECORD_NAMES, "motor": motor}
    with open(tmp_path / "p.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[decoder()])
        for field, topic in topics.items():
            decoded = list(reader.iter_decoded_messages(topics=[topic]))
            schema, channel, message, _ = decoded[0]
            assert (schema.name, schema.encoding, channel.message_encoding) == (
                NAMED_TOPICS[field][1], "protobuf", "protobuf")
            assert len(decoded) == len(block)
            assert [m.log_time for _, _, m, _ in decoded] == np.rint(block.t * 1e9).astype(int).tolist()
            np.testing.assert_array_equal(bits([[getattr(d, n) for n in names[field]] for *_, d in decoded]),
                                          bits(getattr(block, field)), err_msg=field)
    finite = named_block(rng, 300, 3, 1, 2)
    kwargs = dict(signal_names=("a", "b", "c"), state_names=("z",), aero=True, motor_names=("omega_1", "omega_2"))
    for field in ("signals", "states", "aero", "motor"):
        getattr(finite, field)[~np.isfinite(getattr(finite, field))] = 1.25
    write(tmp_path / "p2.mcap", finite, **kwargs)
    write(tmp_path / "j.mcap", finite, encoding="json", **kwargs)
    a, b = read_log(tmp_path / "p2.mcap"), read_log(tmp_path / "j.mcap")
    with open(tmp_path / "j.mcap", "rb") as f:
        (schema, channel, _), *_ = make_reader(f).iter_messages(topics=["/planquad/aero"])
    assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
    for field in ("signals", "states", "aero", "motor"):
        np.testing.assert_array_equal(bits(getattr(a.steps, field)), bits(getattr(b.steps, field)), err_msg=field)
    assert (a.signal_names, a.state_names, a.motor_names) == (b.signal_names, b.state_names, b.motor_names)
