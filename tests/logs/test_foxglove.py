"""The hand-encoded /tf and /scene messages and the stored schemas, against foxglove's own package."""

import math

import numpy as np
import pytest

from planquad.logs import foxglove

FrameTransform = pytest.importorskip("foxglove_schemas_protobuf.FrameTransform_pb2").FrameTransform
SceneUpdate = pytest.importorskip("foxglove_schemas_protobuf.SceneUpdate_pb2").SceneUpdate


def test_stored_schemas_are_foxglove_s_descriptors():
    """If this fails after upgrading foxglove-schemas-protobuf: python -m planquad.logs.foxglove."""
    assert foxglove.schema(foxglove.FRAME_TRANSFORM) == foxglove.descriptor_set(FrameTransform)
    assert foxglove.schema(foxglove.SCENE_UPDATE) == foxglove.descriptor_set(SceneUpdate)


def test_frame_transforms_are_what_protobuf_serializes():
    rng = np.random.default_rng(5)
    n = 200
    t_ns = sorted(rng.integers(0, 10**11, n).tolist()) + [0, 10**9, -0]
    X, Z, theta = (np.concatenate([rng.normal(0, 3, n), [0.0, -0.0, 1e-300]]) for _ in range(3))
    ours = foxglove.frame_transforms(t_ns, X, Z, theta)
    for ns, x, z, th, data in zip(t_ns, X, Z, theta, ours):
        tf = FrameTransform(parent_frame_id="world", child_frame_id="vehicle")
        tf.timestamp.seconds, tf.timestamp.nanos = divmod(ns, 1_000_000_000)
        tf.translation.x, tf.translation.z = x, z
        tf.rotation.y, tf.rotation.w = math.sin(th / 2), math.cos(th / 2)
        assert data == tf.SerializeToString()
        assert FrameTransform.FromString(data) == tf


def test_scene_update_is_what_protobuf_serializes():
    rng = np.random.default_rng(6)
    path = rng.normal(0, 2, (300, 2))
    path[:3] = 0.0                                   # points on the axes: fields omitted
    arm = 0.046
    scene = SceneUpdate()

    def pose(x=0.0, z=0.0):
        return {"position": {"x": x, "z": z}, "orientation": {"w": 1.0}}

    scene.entities.add(id="reference", frame_id="world", frame_locked=True).lines.add(
        type=0, pose=pose(), thickness=2.0, scale_invariant=True,
        points=[{"x": X, "y": 0.0, "z": Z} for X, Z in path.tolist()],
        color={"r": 0.2, "g": 0.8, "b": 0.2, "a": 1.0})
    vehicle = scene.entities.add(id="vehicle", frame_id="vehicle", frame_locked=True)
    vehicle.cubes.add(pose=pose(), size={"x": 2 * arm, "y": 0.08 * arm, "z": 0.04 * arm},
                      color={"r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0})
    for x, (r, g, b) in ((-arm, (0.9, 0.2, 0.2)), (arm, (0.2, 0.4, 0.9))):
        vehicle.cylinders.add(pose=pose(x, 0.03 * arm), bottom_scale=1.0, top_scale=1.0,
                              size={"x": 0.5 * arm, "y": 0.5 * arm, "z": 0.02 * arm},
                              color={"r": r, "g": g, "b": b, "a": 0.8})
    assert foxglove.scene_update(path, arm) == scene.SerializeToString()


def test_writing_a_log_imports_no_protobuf():
    import subprocess
    import sys

    code = ("import sys, numpy as np, planquad.logs.writer as w, tempfile, os\n"
            "from planquad.sim.records import StepBlock\n"
            "path = os.path.join(tempfile.mkdtemp(), 'a.mcap')\n"
            "with w.RunLogWriter(path, scenario_name='a', scenario_text='', model_xml='', model_mjb=b'',"
            " reference_path=np.zeros((3, 2)), arm=1.0, metadata={}) as log:\n"
            "    z = np.zeros\n"
            "    log.write_block(StepBlock(t=np.arange(5) * 0.01, x=z((5, 6)), x_ref=z((5, 6)),"
            " flat_X=z((5, 5)), flat_Z=z((5, 5)), u_ff=z((5, 2)), u=z((5, 2)), thrust_cmd=z((5, 2)),"
            " thrust=z((5, 2)), saturated=z((5, 2)), kappa_plus=z(5)))\n"
            "sys.exit(any(m.startswith('google.protobuf') for m in sys.modules))\n")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
