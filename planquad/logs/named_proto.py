"""The per-step topics of named columns in protobuf: a schema made at run time from the names.

/planquad/controller, /planquad/controller_states, /planquad/aero and /planquad/motor each log one
number per name per step, the names the run's (a user's controller's `signals` and `states`, the
aerodynamics' record, the motors' columns). Since planquad 0.7.0 each is a protobuf message (JSON
with --log-encoding json, and in logs of 0.6.0 and earlier) of the schema made here from the names:

    syntax = "proto2";
    package planquad;
    message ControllerSignals {              (the topic's title, writer.NAMED_TOPICS)
      optional double t = 1 [json_name = "t"];
      optional double <field> = 2 [json_name = "<logged name>"];
      ...                                    (one per name, in the run's order)
    }

A logged name that is a protobuf identifier ([A-Za-z_][A-Za-z0-9_]*, not `t`, its lowerCamelCase
JSON form unique among the fields) is its own field name; any other gets one made from it (see
`field_names`), and every field's json_name is the logged name: the mapping is in the schema, and
protobuf's JSON form of a message (MessageToDict) is the JSON record of the same step. Every field
is written, in number order, as a key (1 byte up to field 15, 2 after) and 8 bytes: the messages
have one size and layout, so a block of steps is one numpy structured array, its values copied a
column at a time (float64 bits, NaN included), its keys constants, as planquad.logs.step_proto
writes /planquad/step. planquad's reader takes a channel only under the schema it would write for
the names the schema records, and only messages of exactly its layout: anything else, one line.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

from planquad.logs.step_proto import _FIXED64, _LABEL_OPTIONAL, _TYPE_DOUBLE, _key, _string, _sub, _varint

IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
MAX_NAMES = 256             # fields of one message besides t: keys stay within 2 bytes
MAX_SCHEMA_BYTES = 64 << 10   # a schema planquad writes for MAX_NAMES names of 64 characters is ~40 KiB


def _camel(name: str) -> str:
    """protobuf's default JSON name of a field (ToJsonName: drop each _, capitalise what follows)."""
    out, upper = [], False
    for c in name:
        if c == "_":
            upper = True
        else:
            out.append(c.upper() if upper else c)
            upper = False
    return "".join(out)


def field_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """The protobuf field name of each logged name: the name itself where it is a protobuf identifier
    that no earlier field (t included) takes, as a name or as a lowerCamelCase JSON name; else the
    name with every other character as _, a leading _ where it starts with a digit, and _<i> (its
    1-based place) appended until it is free."""
    taken, json_taken, out = {"t"}, {"t"}, []
    for i, name in enumerate(names, start=1):
        field = re.sub(r"[^A-Za-z0-9_]", "_", name)      # "rotor-1" -> "rotor_1"
        if not IDENTIFIER.fullmatch(field):
            field = "_" + field                          # "1st" -> "_1st"
        while field in taken or _camel(field) in json_taken:
            field += f"_{i}"
        taken.add(field)
        json_taken.add(_camel(field))
        out.append(field)
    return tuple(out)


def _field(name: str, number: int, json_name: str) -> bytes:
    """FieldDescriptorProto: name (1), number (3), label (4), type (5), json_name (10)."""
    return (_string(1, name) + _key(3, 0) + _varint(number) + _key(4, 0) + _varint(_LABEL_OPTIONAL)
            + _key(5, 0) + _varint(_TYPE_DOUBLE) + _string(10, json_name))


@dataclasses.dataclass(frozen=True)
class NamedRecord:
    """One topic's protobuf record for the run's names. `schema` the serialized FileDescriptorSet;
    `dtype` one message as a packed numpy record (key, value per field); `framing` its key columns'
    constant values."""

    schema_name: str            # planquad.<Message>
    names: tuple[str, ...]      # as logged (the JSON record's keys, the reader's names)
    fields: tuple[str, ...]     # protobuf field names, numbers 2.. in this order
    schema: bytes
    dtype: np.dtype
    framing: dict

    @property
    def size(self) -> int:
        return self.dtype.itemsize

    def fill(self, messages: np.ndarray, t: np.ndarray, values: np.ndarray) -> None:
        """Fill `messages` (n,) of dtype (possibly a field of a larger record) from t (n,) and values (n, k)."""
        for column, value in self.framing.items():
            messages[column] = value
        messages["v0"] = t
        for j in range(len(self.names)):
            messages[f"v{j + 1}"] = values[:, j]

    def encode(self, t: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The messages, shape (n,) of dtype; `.tobytes()` is n messages of `size` bytes."""
        messages = np.empty(len(t), dtype=self.dtype)
        self.fill(messages, t, values)
        return messages

    def decode(self, data: bytes, count: int, topic: str) -> np.ndarray:
        """The names' values of `count` messages joined in `data`, shape (count, k), float64 bits as
        written (t is left out, as the JSON reader leaves it). ValueError, one line, for data that is
        not `count` messages of this layout."""
        if len(data) != count * self.size:
            raise ValueError(f"{topic} messages of {len(data)} bytes in all, expected {count} of {self.size} "
                             f"bytes each ({self.schema_name} as planquad writes it)")
        messages = np.frombuffer(data, dtype=self.dtype, count=count)
        for column, value in self.framing.items():
            if count and not np.all(messages[column] == value):
                i = int(np.flatnonzero(messages[column] != value)[0])
                j = int(column[1:])
                field = "t" if j == 0 else self.fields[j - 1]
                raise ValueError(f"a {topic} message whose {field} key is {int(messages[column][i]):#x}, expected "
                                 f"{value:#x} (message {i} of its block): not {self.schema_name} as planquad "
                                 f"writes it")
        if not self.names:
            return np.empty((count, 0))
        return np.stack([messages[f"v{j + 1}"] for j in range(len(self.names))], axis=1)


def record(schema_name: str, names: tuple[str, ...]) -> NamedRecord:
    """The record of a topic titled `schema_name` ("planquad.ControllerSignals") for `names`
    (ValueError beyond MAX_NAMES, or for a name that is not a non-empty str)."""
    names = tuple(names)
    if len(names) > MAX_NAMES:
        raise ValueError(f"{schema_name}: {len(names)} names, expected at most {MAX_NAMES}")
    bad = [n for n in names if not isinstance(n, str) or not n]
    if bad or len(set(names)) != len(names) or "t" in names:
        raise ValueError(f"{schema_name}: names must be distinct non-empty strings other than t, got "
                         f"{[n for n in names if names.count(n) > 1 or n == 't' or n in bad][:3]}")
    package, message = schema_name.split(".")
    fields = field_names(names)
    body = _string(1, message) + _sub(2, _field("t", 1, "t")) + b"".join(
        _sub(2, _field(field, number, name)) for number, (field, name) in enumerate(zip(fields, names), start=2))
    file = (_string(1, f"{package}/{message}.proto") + _string(2, package) + _sub(4, body)
            + _string(12, "proto2"))
    parts, framing = [], {}
    for j in range(len(names) + 1):
        key = (j + 1) << 3 | _FIXED64
        if key < 0x80:
            parts.append((f"k{j}", "u1"))
            framing[f"k{j}"] = key
        else:                       # two varint bytes, read as one little-endian u2
            parts.append((f"k{j}", "<u2"))
            framing[f"k{j}"] = (key & 0x7F | 0x80) | (key >> 7) << 8
        parts.append((f"v{j}", "<f8"))
    return NamedRecord(schema_name, names, fields, _sub(1, file), np.dtype(parts), framing)


# --- reading a schema from a log (untrusted): only what `record` writes, for the names it records


def _wire(data: bytes, what: str) -> list[tuple[int, int, object]]:
    """The (field, wire type, value) of a protobuf message's fields, top level only (ValueError, one
    line, for anything malformed): varints as int, length-delimited as bytes."""
    out, at, n = [], 0, len(data)

    def varint() -> int:
        nonlocal at
        value, shift = 0, 0
        while True:
            if at >= n or shift > 63:
                raise ValueError(f"{what}: a truncated or overlong varint")
            byte = data[at]
            at += 1
            value |= (byte & 0x7F) << shift
            shift += 7
            if byte < 0x80:
                return value

    while at < n:
        key = varint()
        field, wire = key >> 3, key & 7
        if wire == 0:
            out.append((field, wire, varint()))
        elif wire == 2:
            length = varint()
            if at + length > n:
                raise ValueError(f"{what}: a field of {length} bytes past its message's end")
            out.append((field, wire, data[at:at + length]))
            at += length
        elif wire in (1, 5):
            width = 8 if wire == 1 else 4
            if at + width > n:
                raise ValueError(f"{what}: a truncated fixed-width field")
            out.append((field, wire, data[at:at + width]))
            at += width
        else:
            raise ValueError(f"{what}: wire type {wire}, which planquad's schemas never hold")
    return out


def _only(fields, number: int, what: str) -> bytes:
    found = [v for f, w, v in fields if f == number and w == 2]
    if len(found) != 1:
        raise ValueError(f"{what}: expected one message, found {len(found)}")
    return found[0]


def names_from_schema(schema_name: str, data: bytes) -> tuple[str, ...]:
    """The logged names a schema of `record(schema_name, names)` records (the fields' json_names
    after t's); ValueError, one line, for a schema that is not exactly that for them."""
    what = f"its {schema_name} schema"
    if len(data) > MAX_SCHEMA_BYTES:
        raise ValueError(f"{what} is {len(data)} bytes, expected at most {MAX_SCHEMA_BYTES}")
    file = _wire(_only(_wire(data, what), 1, what), what)
    message = _wire(_only(file, 4, what), what)
    json_names = []
    for field, wire, value in message:
        if field == 2 and wire == 2:
            found = [v for f, w, v in _wire(value, what) if f == 10 and w == 2]
            if len(found) != 1:
                raise ValueError(f"{what}: a field without its json_name (the logged name)")
            try:
                json_names.append(found[0].decode("utf-8"))
            except UnicodeDecodeError:
                raise ValueError(f"{what}: a json_name that is not UTF-8") from None
        if len(json_names) > MAX_NAMES + 1:
            raise ValueError(f"{what}: more than {MAX_NAMES} names")
    if not json_names or json_names[0] != "t":
        raise ValueError(f"{what} does not start with the field t")
    names = tuple(json_names[1:])
    try:
        expected = record(schema_name, names).schema
    except ValueError as error:
        raise ValueError(f"{what}: {error}") from None
    if data != expected:
        raise ValueError(f"{what} is not the one planquad writes for its names (docs/log-format.md)")
    return names
