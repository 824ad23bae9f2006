"""The /planquad/step record in protobuf: fixed-size messages of doubles, a block at a time.

Since planquad 0.7.0 a step is one `planquad.Step` protobuf message (docs/log-format.md).
Every field is always written, in field-number order, at its fixed width: a scalar as an
`optional double` (tag byte, 8 bytes), an array as a `repeated double [packed = true]` (tag
byte, length byte, 8 bytes a value). So every message has the same size and layout, and a
block of n steps is one numpy structured array of n messages: its values assigned a column
at a time (float64 bits copied, NaN included), its tag and length bytes constants: no Python
per message, in writing or in reading. Any protobuf reader decodes them with the schema the
channel carries (a serialized FileDescriptorSet, built here in protobuf's own wire format;
tests/logs/test_step_proto.py holds it to protobuf's descriptor_pb2 and the messages to
protobuf's parser). planquad's reader takes only messages of exactly this layout, and only
under exactly this schema: anything else is refused in one line.
"""

from __future__ import annotations

import numpy as np

from planquad.logs.foxglove import _varint  # the one protobuf varint writer
from planquad.sim.records import STEP_FIELDS

SCHEMA_NAME = "planquad.Step"
PROTO_FILE = "planquad/Step.proto"

# The derived fields written after the step's (planquad.logs.writer.DERIVED_FIELDS' names and
# shapes; kept here so that this module needs no writer).
DERIVED = {"position_error": (2,)}

# name: width; a scalar is () in STEP_FIELDS and written as one optional double.
FIELDS: dict[str, tuple[int, ...]] = {**{name: shape for name, (shape, _) in STEP_FIELDS.items()}, **DERIVED}

_FIXED64, _LENGTH_DELIMITED = 1, 2
_LABEL_OPTIONAL, _LABEL_REPEATED, _TYPE_DOUBLE = 1, 3, 1


def _key(field: int, wire: int) -> bytes:
    return _varint(field << 3 | wire)


def _string(field: int, value: str) -> bytes:
    data = value.encode()
    return _key(field, _LENGTH_DELIMITED) + _varint(len(data)) + data


def _sub(field: int, payload: bytes) -> bytes:
    return _key(field, _LENGTH_DELIMITED) + _varint(len(payload)) + payload


def _field_descriptor(name: str, number: int, shape: tuple[int, ...]) -> bytes:
    """google.protobuf.FieldDescriptorProto: name (1), number (3), label (4), type (5), options (8)."""
    repeated = bool(shape)
    body = (_string(1, name) + _key(3, 0) + _varint(number)
            + _key(4, 0) + _varint(_LABEL_REPEATED if repeated else _LABEL_OPTIONAL)
            + _key(5, 0) + _varint(_TYPE_DOUBLE))
    if repeated:
        body += _sub(8, _key(2, 0) + b"\x01")          # FieldOptions.packed = true
    return body


def schema() -> bytes:
    """The serialized google.protobuf.FileDescriptorSet of planquad/Step.proto (proto2):

        syntax = "proto2";
        package planquad;
        message Step {
          optional double t = 1;
          repeated double x = 2 [packed = true];
          ...                                   (STEP_FIELDS, then position_error, in order)
        }
    """
    fields = b"".join(_sub(2, _field_descriptor(name, number, shape))
                      for number, (name, shape) in enumerate(FIELDS.items(), start=1))
    message = _string(1, "Step") + fields
    file = _string(1, PROTO_FILE) + _string(2, "planquad") + _sub(4, message) + _string(12, "proto2")
    return _sub(1, file)


SCHEMA = schema()


def _message_dtype() -> np.dtype:
    """One message as a packed numpy record: key byte [, length byte], then the doubles of each field."""
    parts = []
    for number, (name, shape) in enumerate(FIELDS.items(), start=1):
        width = int(np.prod(shape)) if shape else 1
        if shape:
            if number > 15 or 8 * width > 0x7F:
                raise AssertionError("a field of planquad.Step needs a longer key or length than one byte")
            parts += [(f"key_{name}", "u1"), (f"length_{name}", "u1"), (name, "<f8", (width,))]
        else:
            parts += [(f"key_{name}", "u1"), (name, "<f8")]
    return np.dtype(parts)


DTYPE = _message_dtype()
SIZE = DTYPE.itemsize
# The constant bytes of every message: {column: value}.
FRAMING = {}
for _number, (_name, _shape) in enumerate(FIELDS.items(), start=1):
    FRAMING[f"key_{_name}"] = _number << 3 | (_LENGTH_DELIMITED if _shape else _FIXED64)
    if _shape:
        FRAMING[f"length_{_name}"] = 8 * int(np.prod(_shape))


def frame(messages: np.ndarray) -> None:
    """Write the constant key and length bytes into a structured array of DTYPE (in place)."""
    for column, value in FRAMING.items():
        messages[column] = value


def encode(block, derived: dict[str, np.ndarray]) -> np.ndarray:
    """The messages of a StepBlock's steps, shape (n,) of DTYPE (`.tobytes()` is n messages of SIZE
    bytes one after the other). derived: {name: (n, *shape)} of the DERIVED fields."""
    messages = np.empty(len(block), dtype=DTYPE)
    fill(messages, block, derived)
    return messages


def fill(messages: np.ndarray, block, derived: dict[str, np.ndarray]) -> None:
    """Fill `messages` (n,) of DTYPE, possibly a field of a larger record, from a StepBlock."""
    frame(messages)
    n = len(messages)
    for name, shape in FIELDS.items():
        values = derived[name] if name in DERIVED else getattr(block, name)
        messages[name] = values.reshape(n, -1) if shape else values


def decode(data: bytes, count: int) -> np.ndarray:
    """The STEP_FIELDS' numbers of `count` messages joined in `data`, one row each in STEP_FIELDS
    order (shape (count, sum of widths)), float64 bits as written. ValueError (one line) for data
    that is not `count` messages of planquad's layout."""
    if len(data) != count * SIZE:
        raise ValueError(f"/planquad/step messages of {len(data)} bytes in all, expected {count} of {SIZE} "
                         f"bytes each (planquad.Step as planquad writes it)")
    messages = np.frombuffer(data, dtype=DTYPE, count=count)
    for column, value in FRAMING.items():
        if count and not np.all(messages[column] == value):
            i = int(np.flatnonzero(messages[column] != value)[0])
            what = "key" if column.startswith("key_") else "length"
            field = column.split("_", 1)[1]
            raise ValueError(f"a /planquad/step message whose {field} {what} byte is "
                             f"{int(messages[column][i])}, expected {value} (step {i} of its block): not "
                             f"planquad.Step as planquad writes it")
    return np.concatenate([messages[name].reshape(count, -1) for name in STEP_FIELDS], axis=1)
