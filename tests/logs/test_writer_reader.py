"""Run logs: bit-exact round trips, the format as plain MCAP readers see it, and
files left by runs that fail or are killed."""

import json
import math
import re
import subprocess
import sys

import numpy as np
from conftest import REPO
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from planquad.logs.reader import read_log
from planquad.logs.writer import RunLogWriter
from planquad.sim.records import STEP_FIELDS, StepBlock

DOCS = REPO / "docs" / "log-format.md"
SCENARIO_TEXT = "name: case_t\nduration: 1.0  # comment kept as given\n"
MODEL_XML = "<mujoco model='planar_quad'/>"
MODEL_MJB = bytes(range(256)) * 3
REFERENCE = np.column_stack([np.cos(np.linspace(0, 6.3, 50)), np.sin(np.linspace(0, 6.3, 50))])
ARM = 0.7
METADATA = {"planquad": "0.1.0", "mujoco": "4.0.1", "python": "3.11"}


def random_block(rng, n, t0=0.0, h=1e-3):
    """A block with random values in every field, at t0, t0 + h, ..."""
    fields = {f: rng.normal(size=(n, *shape)) for f, (shape, _) in STEP_FIELDS.items()}
    fields["t"] = t0 + h * np.arange(n)
    return StepBlock(**fields)


def blocks_of(rng, sizes, h=1e-3):
    blocks, t0 = [], 0.0
    for n in sizes:
        blocks.append(random_block(rng, n, t0, h))
        t0 += n * h
    return blocks


def write(path, blocks, summary=None, **kwargs):
    with RunLogWriter(path, scenario_name="case_t", scenario_text=SCENARIO_TEXT,
                      model_xml=MODEL_XML, model_mjb=MODEL_MJB, reference_path=REFERENCE,
                      arm=ARM, metadata=METADATA, **kwargs) as writer:
        for block in blocks:
            writer.write_block(block)
        if summary is not None:
            writer.write_summary(summary)


def assert_bit_equal(a: StepBlock, b: StepBlock):
    assert len(a) == len(b)
    for f in STEP_FIELDS:
        np.testing.assert_array_equal(getattr(a, f).view(np.uint64), getattr(b, f).view(np.uint64),
                                      err_msg=f)


def plain_messages(path, topic):
    with open(path, "rb") as f:
        return list(make_reader(f).iter_messages(topics=[topic]))


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


@pytest.mark.parametrize("encoding", ["protobuf", "json"])
def test_round_trip_is_bit_exact(tmp_path, rng, encoding):
    blocks = blocks_of(rng, [7, 333, 1, 1001])
    # floats whose decimal form is hard: negative zero, subnormal, huge, thirds
    blocks[0].x[:, 1] = [-0.0, 5e-324, 1.7976931348623157e308, 1 / 3, -2 / 3, 1e-300, 0.1]
    summary = {"outcome": "ok", "max_error_m": 1.25e-11, "steps": 1342, "nested": {"a": [1, 2]}}
    write(tmp_path / "a.mcap", blocks, summary, chunk_size=16 * 1024, encoding=encoding)  # many chunks
    log = read_log(tmp_path / "a.mcap")
    assert_bit_equal(log.steps, StepBlock.concat(blocks))
    assert log.summary == summary


def test_plain_mcap_reader_and_json_decode(tmp_path, rng):
    block = random_block(rng, 257, t0=0.5)
    write(tmp_path / "a.mcap", [block], {"outcome": "ok"}, encoding="json")   # as logs before 0.7.0
    messages = plain_messages(tmp_path / "a.mcap", "/planquad/step")
    assert len(messages) == len(block)
    schema, channel, _ = messages[0]
    assert (schema.name, schema.encoding, channel.message_encoding) == (
        "planquad.Step", "jsonschema", "json")
    json_schema = json.loads(schema.data)
    assert json_schema["required"] == list(STEP_FIELDS) + ["position_error"]
    for i, (_, _, message) in enumerate(messages):
        step = json.loads(message.data)
        assert message.log_time == message.publish_time == round(block.t[i] * 1e9)
        assert list(step) == list(STEP_FIELDS) + ["position_error"]
        assert step["position_error"] == [block.x[i, 0] - block.x_ref[i, 0],
                                          block.x[i, 2] - block.x_ref[i, 2]]
        for f, (shape, _) in STEP_FIELDS.items():
            assert np.shape(step[f]) == shape, f
            if shape:
                assert json_schema["properties"][f]["maxItems"] == shape[0]
            assert step[f] == getattr(block, f)[i].tolist(), f
    (summary_schema, summary_channel, summary_msg), = plain_messages(
        tmp_path / "a.mcap", "/planquad/summary")
    assert summary_schema.name == "planquad.Summary"
    assert summary_channel.message_encoding == "json"
    assert json.loads(summary_msg.data) == {"outcome": "ok"}
    assert summary_msg.log_time == messages[-1][2].log_time


def test_tf_decodes_and_its_quaternion_is_theta_about_y(tmp_path, rng):
    block = random_block(rng, 101, t0=2.0)
    block.x[:, 4] = np.linspace(-1.5, 1.5, 101)  # theta, rad
    write(tmp_path / "a.mcap", [block])
    messages = plain_messages(tmp_path / "a.mcap", "/tf")
    # One transform at the first step of every 10 ms of log time (TF_PERIOD).
    slots = np.rint(block.t * 1e9).astype(np.int64) // 10_000_000
    first = np.flatnonzero(np.diff(slots, prepend=-1) > 0)
    assert len(messages) == len(first) == 11
    schema, channel, _ = messages[0]
    assert (schema.name, schema.encoding, channel.message_encoding) == (
        "foxglove.FrameTransform", "protobuf", "protobuf")
    # Decode as Foxglove does: a message class built from the schema data alone.
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    from_schema = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    for i, (_, _, message) in zip(first, messages):
        tf = FrameTransform.FromString(message.data)
        assert from_schema.FromString(message.data).rotation.y == tf.rotation.y
        assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "vehicle")
        assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == message.log_time
        assert (tf.translation.x, tf.translation.y, tf.translation.z) == (
            block.x[i, 0], 0.0, block.x[i, 2])
        q = np.array([tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w])
        theta = block.x[i, 4]
        np.testing.assert_allclose(q, [0, math.sin(theta / 2), 0, math.cos(theta / 2)],
                                   rtol=0, atol=1e-15)
        # The convention that matters: body +z (the thrust) tilts toward +X for theta > 0.
        qv, w = q[:3], q[3]
        thrust_dir = np.array([0, 0, 1.0])
        rotated = thrust_dir + 2 * np.cross(qv, np.cross(qv, thrust_dir) + w * thrust_dir)
        np.testing.assert_allclose(rotated, [math.sin(theta), 0, math.cos(theta)], atol=1e-15)


def test_scene_decodes(tmp_path, rng):
    write(tmp_path / "a.mcap", [random_block(rng, 3)])
    (schema, channel, message), = plain_messages(tmp_path / "a.mcap", "/scene")
    assert (schema.name, schema.encoding, channel.message_encoding) == (
        "foxglove.SceneUpdate", "protobuf", "protobuf")
    assert message.log_time == 0
    entities = {e.id: e for e in SceneUpdate.FromString(message.data).entities}
    assert set(entities) == {"reference", "vehicle"}
    ref, vehicle = entities["reference"], entities["vehicle"]
    assert (ref.frame_id, vehicle.frame_id) == ("world", "vehicle")
    for entity in entities.values():
        assert (entity.lifetime.seconds, entity.lifetime.nanos) == (0, 0)
    (line,) = ref.lines
    assert line.type == 0  # LINE_STRIP
    np.testing.assert_array_equal([[p.x, p.y, p.z] for p in line.points],
                                  np.column_stack([REFERENCE[:, 0], 0 * REFERENCE[:, 0],
                                                   REFERENCE[:, 1]]))
    (beam,) = vehicle.cubes
    assert beam.size.x == pytest.approx(2 * ARM) and beam.pose.position.x == 0
    rotor1, rotor2 = vehicle.cylinders
    assert (rotor1.pose.position.x, rotor2.pose.position.x) == (-ARM, ARM)
    assert rotor1.color.r > rotor1.color.b and rotor2.color.b > rotor2.color.r


def test_attachments_and_metadata_are_present(tmp_path, rng):
    write(tmp_path / "a.mcap", [random_block(rng, 5)])
    log = read_log(tmp_path / "a.mcap")
    assert log.attachments == {"scenario.yaml": SCENARIO_TEXT.encode(),
                               "model.xml": MODEL_XML.encode(), "model.mjb": MODEL_MJB}
    assert log.metadata == {"planquad": {**METADATA, "scenario": "case_t"}}
    with open(tmp_path / "a.mcap", "rb") as f:
        media_types = {a.name: a.media_type for a in make_reader(f).iter_attachments()}
    assert media_types == {"scenario.yaml": "application/yaml", "model.xml": "application/xml",
                           "model.mjb": "application/octet-stream"}


def test_exception_inside_with_leaves_a_readable_file(tmp_path, rng):
    blocks = blocks_of(rng, [40, 13])
    with pytest.raises(RuntimeError, match="diverged"):
        with RunLogWriter(tmp_path / "a.mcap", scenario_name="case_t",
                          scenario_text=SCENARIO_TEXT, model_xml=MODEL_XML,
                          model_mjb=MODEL_MJB, reference_path=REFERENCE, arm=ARM,
                          metadata=METADATA) as writer:
            for block in blocks:
                writer.write_block(block)
            raise RuntimeError("diverged")
    log = read_log(tmp_path / "a.mcap")
    assert_bit_equal(log.steps, StepBlock.concat(blocks))
    assert log.summary is None
    assert len(plain_messages(tmp_path / "a.mcap", "/planquad/step")) == 53


@pytest.mark.parametrize("encoding", ["protobuf", "json"])
def test_killed_run_reads_up_to_the_last_complete_chunk(tmp_path, rng, encoding):
    blocks = blocks_of(rng, [300, 300, 300])
    written = StepBlock.concat(blocks)
    write(tmp_path / "full.mcap", blocks, {"outcome": "ok"}, chunk_size=32 * 1024, encoding=encoding)
    data = (tmp_path / "full.mcap").read_bytes()
    lengths = []
    for cut in range(300, len(data) - 1, 1499):  # cuts inside chunks, indexes, footer
        (tmp_path / "cut.mcap").write_bytes(data[:cut])
        log = read_log(tmp_path / "cut.mcap")
        assert_bit_equal(log.steps, written.head(len(log.steps)))
        assert log.attachments["scenario.yaml"] == SCENARIO_TEXT.encode()
        lengths.append(len(log.steps))
    assert lengths == sorted(lengths) and 0 < lengths[len(lengths) // 2] < len(written)
    assert lengths[-1] == len(written)  # cut in the summary section: all steps kept


def test_killed_process_file_holds_finished_chunks(tmp_path, rng):
    """What is on disk while the writer is open is what a killed process leaves."""
    path = tmp_path / "a.mcap"
    with RunLogWriter(path, scenario_name="case_t", scenario_text=SCENARIO_TEXT,
                      model_xml=MODEL_XML, model_mjb=MODEL_MJB, reference_path=REFERENCE,
                      arm=ARM, metadata=METADATA, chunk_size=32 * 1024) as writer:
        (tmp_path / "early.mcap").write_bytes(path.read_bytes())
        for block in blocks_of(rng, [500, 500]):
            writer.write_block(block)
        (tmp_path / "snapshot.mcap").write_bytes(path.read_bytes())
    early = read_log(tmp_path / "early.mcap")
    assert len(early.steps) == 0 and "model.mjb" in early.attachments
    assert early.metadata["planquad"]["scenario"] == "case_t"
    # Everything but the chunk in progress (which may hold only /tf messages).
    assert 500 < len(read_log(tmp_path / "snapshot.mcap").steps) <= 1000


def test_read_log_refuses_a_file_that_is_not_mcap(tmp_path):
    (tmp_path / "a.mcap").write_text("name: case_a\n")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_log(tmp_path / "a.mcap")


def test_non_finite_values_are_written_as_null_and_read_as_nan(tmp_path, rng):
    block = random_block(rng, 4)
    block.thrust_cmd[1] = [np.inf, -np.nan]
    block.x[3, 2] = np.nan
    write(tmp_path / "a.mcap", [block], {"max_error_m": np.float64(np.nan)}, encoding="json")
    log = read_log(tmp_path / "a.mcap")
    assert np.isnan(log.steps.thrust_cmd[1]).all() and np.isnan(log.steps.x[3, 2])
    assert json.loads(plain_messages(tmp_path / "a.mcap", "/planquad/step")[1][2].data)[
        "thrust_cmd"] == [None, None]
    assert log.summary == {"max_error_m": None}


def test_same_inputs_write_the_same_bytes(tmp_path, rng):
    blocks = blocks_of(rng, [123, 45])
    write(tmp_path / "a.mcap", blocks, {"outcome": "ok"})
    write(tmp_path / "b.mcap", blocks, {"outcome": "ok"})
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_step_block_shape_validation_names_the_field():
    good = {f: np.zeros((3, *shape)) for f, (shape, _) in STEP_FIELDS.items()}
    with pytest.raises(ValueError, match=re.escape("StepBlock.x: expected shape (3, 6) "
                                                   "(n = len(t)), got (3, 5)")):
        StepBlock(**{**good, "x": np.zeros((3, 5))})
    with pytest.raises(ValueError, match=re.escape("StepBlock.thrust: expected shape (3, 2)")):
        StepBlock(**{**good, "thrust": np.zeros((4, 2))})
    with pytest.raises(ValueError, match=re.escape("StepBlock.t: expected shape ('n',)")):
        StepBlock(**{**good, "t": np.zeros((3, 1))})


def test_concat_and_head(rng):
    a, b = blocks_of(rng, [5, 9])
    both = StepBlock.concat([a, b])
    assert len(both) == 14
    assert_bit_equal(both.head(5), a)
    np.testing.assert_array_equal(both.u[5:], b.u)
    with pytest.raises(ValueError, match="at least one block"):
        StepBlock.concat([])


def test_writer_refuses_bad_inputs(tmp_path, rng):
    kwargs = dict(scenario_name="s", scenario_text="", model_xml="", model_mjb=b"",
                  reference_path=REFERENCE, arm=1.0, metadata={})
    with pytest.raises(TypeError, match="mujoco"):
        RunLogWriter(tmp_path / "a.mcap", **{**kwargs, "metadata": {"mujoco": (4, 0)}})
    with pytest.raises(ValueError, match=re.escape("expected shape (k, 2), got (50,)")):
        RunLogWriter(tmp_path / "a.mcap", **{**kwargs, "reference_path": REFERENCE[:, 0]})
    with RunLogWriter(tmp_path / "a.mcap", **kwargs) as writer:
        with pytest.raises(ValueError, match=re.escape("StepBlock.t[0]: expected a finite time")):
            writer.write_block(random_block(rng, 3, t0=-1.0))
    with pytest.raises(ValueError, match="closed"):
        writer.write_block(random_block(rng, 3))


def docs_snippet(heading: str) -> str:
    """The first python code block after a heading of docs/log-format.md."""
    text = DOCS.read_text()
    after = text[text.index(f"## {heading}\n"):]
    return re.search(r"```python\n(.*?)```", after, re.DOTALL).group(1)


def test_docs_snippet_without_planquad_runs(tmp_path, rng, monkeypatch, capsys):
    blocks = blocks_of(rng, [20, 30])
    (tmp_path / "logs").mkdir()
    write(tmp_path / "logs" / "case_b.mcap", blocks, {"outcome": "ok"})
    monkeypatch.chdir(tmp_path)
    snippet = docs_snippet("Read a log without planquad")
    assert not re.search(r"(import|from) planquad", snippet)
    assert len(snippet.strip().splitlines()) <= 12
    namespace = {}
    exec(snippet, namespace)
    assert namespace["X"] == StepBlock.concat(blocks).x[:, 0].tolist()
    assert namespace["summary"] == [{"outcome": "ok"}]
    assert namespace["files"]["scenario.yaml"] == SCENARIO_TEXT.encode()
    assert namespace["meta"]["planquad"]["scenario"] == "case_t"
    assert "50 steps" in capsys.readouterr().out


def test_docs_snippet_with_planquad_runs(tmp_path, rng, monkeypatch):
    (tmp_path / "logs").mkdir()
    write(tmp_path / "logs" / "case_b.mcap", [random_block(rng, 4)])
    monkeypatch.chdir(tmp_path)
    exec(docs_snippet("Read a log with planquad"), {})


def test_docs_list_every_step_field():
    text = DOCS.read_text()
    for f, (shape, _) in STEP_FIELDS.items():
        assert f"| `{f}` | {shape[0] if shape else 'scalar'} |" in text, f


def test_logs_do_not_import_mujoco():
    code = "import sys, planquad.logs.writer, planquad.logs.reader; sys.exit('mujoco' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_foxglove_layout_plots_fields_the_log_has():
    """The shipped layout's plot paths name step fields, and its 3D view follows our frame."""
    import re

    layout = json.loads((REPO / "foxglove" / "planquad-layout.json").read_text())
    panels = layout["configById"]
    assert panels["3D!planquad"]["followTf"] == "vehicle"
    fields = {**STEP_FIELDS, "position_error": ((2,), "")}
    paths = [p["value"] for panel in panels.values() for p in panel.get("paths", [])]
    assert paths
    for path in paths:
        topic, field, index = re.fullmatch(r"(/planquad/step)\.(\w+)\[(\d+)\]", path).groups()
        assert field in fields and int(index) < fields[field][0][0]
    ids = set(re.findall(r'"(\w+![\w]+)"', json.dumps(layout["layout"])))
    assert ids == set(panels)
