"""The two Foxglove messages a log carries, /tf and /scene, encoded without the protobuf runtime.

Importing protobuf and the foxglove schema modules costs about 35 ms, a tenth of
`planquad run`'s own start-up, for two message types with a dozen scalar fields.
So they are written here in protobuf's wire format directly (field numbers from
foxglove's .proto files), and the schemas a channel carries (serialized
FileDescriptorSets) are package data (`foxglove_schemas/*.fds`), written by
`python -m planquad.logs.foxglove` from the foxglove-schemas-protobuf package.
tests/logs/test_foxglove.py holds both to that package: the stored schemas equal
its descriptors, and these bytes equal what protobuf serializes for the same
messages (fields in number order, proto3 defaults omitted, set sub-messages kept).
"""

from __future__ import annotations

import functools
import pathlib
import struct

import numpy as np

SCHEMAS = pathlib.Path(__file__).resolve().with_name("foxglove_schemas")
FRAME_TRANSFORM, SCENE_UPDATE = "foxglove.FrameTransform", "foxglove.SceneUpdate"
_DOUBLE = struct.Struct("<d")


def schema(name: str) -> bytes:
    """The serialized FileDescriptorSet of foxglove message `name`, dependencies first."""
    return (SCHEMAS / f"{name}.fds").read_bytes()


# --- protobuf wire format: varint (0), 64-bit (1), length-delimited (2).

def _varint(value: int) -> bytes:
    value &= (1 << 64) - 1          # negative int64s take ten bytes, as protobuf writes them
    out = bytearray()
    while value > 0x7F:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _double(field: int, value: float) -> bytes:
    """A double field, omitted when it is +0.0 (proto3's default: all bits zero)."""
    data = _DOUBLE.pack(value)
    return b"" if data == b"\0" * 8 else _varint(field << 3 | 1) + data


def _integer(field: int, value: int) -> bytes:
    return _varint(field << 3) + _varint(value) if value else b""


def _boolean(field: int, value: bool) -> bytes:
    return _varint(field << 3) + b"\x01" if value else b""


def _string(field: int, value: str) -> bytes:
    data = value.encode()
    return _varint(field << 3 | 2) + _varint(len(data)) + data if data else b""


def _message(field: int, payload: bytes) -> bytes:
    """A sub-message that was set: present even when empty."""
    return _varint(field << 3 | 2) + _varint(len(payload)) + payload


def _xyz(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> bytes:
    """foxglove.Vector3 or Point3."""
    return _double(1, x) + _double(2, y) + _double(3, z)


def _pose(x: float = 0.0, z: float = 0.0) -> bytes:
    """foxglove.Pose at (x, 0, z), unrotated (quaternion w = 1)."""
    return _message(1, _xyz(x, 0.0, z)) + _message(2, _double(4, 1.0))


def _color(r: float, g: float, b: float, a: float) -> bytes:
    return _double(1, r) + _double(2, g) + _double(3, b) + _double(4, a)


@functools.lru_cache(maxsize=4096)
def _timestamp(seconds: int, nanos: int) -> bytes:
    """FrameTransform's timestamp (field 1): at 100 Hz its nanos take 100 values, so cached."""
    return _message(1, _integer(1, seconds) + _integer(2, nanos))


_KEYS = {field: _varint(field << 3 | 1) for field in (1, 2, 3, 4)}     # double fields 1..4
_ZERO = bytes(8)


def frame_transforms(t_ns: list[int], X: np.ndarray, Z: np.ndarray, theta: np.ndarray) -> list[bytes]:
    """foxglove.FrameTransform world → vehicle at each time: translation (X, 0, Z), rotation
    about +y by θ, q = (0, sin θ/2, 0, cos θ/2). t_ns (n,) log times; X, Z, theta (n,).
    The bytes of _message(4, _xyz(X, 0, Z)) + _message(5, ...), written out (it runs per message)."""
    frames = _string(2, "world") + _string(3, "vehicle")
    pack, keys, zero = _DOUBLE.pack, _KEYS, _ZERO
    out = []
    for ns, x, z, qy, qw in zip(t_ns, X.tolist(), Z.tolist(), np.sin(theta / 2).tolist(),
                                np.cos(theta / 2).tolist()):
        x, z, qy, qw = pack(x), pack(z), pack(qy), pack(qw)
        translation = (b"" if x == zero else keys[1] + x) + (b"" if z == zero else keys[3] + z)
        rotation = (b"" if qy == zero else keys[2] + qy) + (b"" if qw == zero else keys[4] + qw)
        out.append(_timestamp(*divmod(ns, 1_000_000_000)) + frames + b"\x22" + bytes((len(translation),))
                   + translation + b"\x2a" + bytes((len(rotation),)) + rotation)
    return out


def scene_update(reference_path: np.ndarray, arm: float) -> bytes:
    """foxglove.SceneUpdate: the reference line (frame "world", y = 0) and the vehicle drawing
    (frame "vehicle"): a beam from -arm to +arm along x, rotor 1 (red) at -arm, rotor 2
    (blue) at +arm. No timestamps or lifetimes: the entities never expire.
    reference_path: (k, 2) points X, Z."""
    points = b"".join(_message(5, _xyz(X, 0.0, Z)) for X, Z in reference_path.tolist())
    line = (_message(2, _pose()) + _double(3, 2.0) + _boolean(4, True) + points   # LINE_STRIP (0)
            + _message(6, _color(0.2, 0.8, 0.2, 1.0)))
    reference = _string(2, "world") + _string(3, "reference") + _boolean(5, True) + _message(11, line)
    beam = (_message(1, _pose()) + _message(2, _xyz(2 * arm, 0.08 * arm, 0.04 * arm))
            + _message(3, _color(0.6, 0.6, 0.6, 1.0)))
    rotors = b"".join(
        _message(10, _message(1, _pose(x, 0.03 * arm)) + _message(2, _xyz(0.5 * arm, 0.5 * arm, 0.02 * arm))
                 + _double(3, 1.0) + _double(4, 1.0) + _message(5, _color(r, g, b, 0.8)))
        for x, (r, g, b) in ((-arm, (0.9, 0.2, 0.2)), (arm, (0.2, 0.4, 0.9))))
    vehicle = _string(2, "vehicle") + _string(3, "vehicle") + _boolean(5, True) + _message(8, beam) + rotors
    return _message(2, reference) + _message(2, vehicle)


def descriptor_set(message_class) -> bytes:
    """Serialized FileDescriptorSet of a protobuf message's file and its imports, dependencies
    first (needs protobuf: used to write the stored schemas, and by the tests)."""
    from google.protobuf.descriptor_pb2 import FileDescriptorSet

    fds, seen = FileDescriptorSet(), set()

    def add(file_descriptor):
        if file_descriptor.name in seen:
            return
        seen.add(file_descriptor.name)
        for dependency in file_descriptor.dependencies:
            add(dependency)
        file_descriptor.CopyToProto(fds.file.add())

    add(message_class.DESCRIPTOR.file)
    return fds.SerializeToString()


def write_schemas() -> list[pathlib.Path]:
    """Store the FileDescriptorSets of both messages from the installed foxglove-schemas-protobuf."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    SCHEMAS.mkdir(exist_ok=True)
    written = []
    for name, message in ((FRAME_TRANSFORM, FrameTransform), (SCENE_UPDATE, SceneUpdate)):
        path = SCHEMAS / f"{name}.fds"
        path.write_bytes(descriptor_set(message))
        written.append(path)
    return written


if __name__ == "__main__":
    for written in write_schemas():
        print(written)
