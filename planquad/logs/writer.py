"""Writing run logs: one MCAP file per run, written while the run goes.

The format is a user-facing contract, documented in `docs/log-format.md`: protobuf
step messages (planquad.logs.step_proto) and named-column messages (a controller's signals and
states, the aerodynamics, the motors: planquad.logs.named_proto), JSON for all of them with
`encoding="json"` as logs before 0.7.0 are, and JSON summary messages that any MCAP reader decodes, plus Foxglove `/tf` and
`/scene` protobuf messages for a 3D view. This module knows nothing of the
engines; it writes `StepBlock`s (planquad.sim.records).
"""

from __future__ import annotations

import os

import numpy as np
import orjson

from planquad.logs import foxglove, named_proto, step_proto
from planquad.logs.format import (AERO_TOPIC, CHUNK_SIZE, METADATA_NAME, MOTOR_TOPIC, SCENE_TOPIC, SIGNALS_TOPIC, STATES_TOPIC,
                                  STEP_TOPIC, SUMMARY_TOPIC, TF_PERIOD, TF_TOPIC)
from planquad.logs.mcap_bulk import BulkWriter
from planquad.sim.records import STEP_FIELDS, StepBlock
from planquad.version import __version__

# Written beside the fields, derived from them, for plots in viewers (Foxglove's plot
# panel can't subtract two series); read_log ignores them.
DERIVED_FIELDS: dict[str, tuple[tuple[int, ...], str]] = {
    "position_error": ((2,), "[X - X_ref, Z - Z_ref], m"),
}


# The step record's encodings: protobuf (0.7.0 on, the default) or JSON (every log before 0.7.0;
# `planquad run --log-encoding json`).
ENCODINGS = ("protobuf", "json")


def library(version: str = __version__) -> str:
    """The MCAP header's library of a log written by planquad `version`."""
    return f"planquad {version}"


def _derived(block: "StepBlock") -> dict[str, np.ndarray]:
    return {"position_error": block.x[:, [0, 2]] - block.x_ref[:, [0, 2]]}


def _step_template() -> bytes:
    """b'{"t":%s,"x":[%s],...}': one %s per field, in STEP_FIELDS order, then derived."""
    parts = [b'"%s":' % name.encode() + (b"%s" if shape == () else b"[%s]")
             for name, (shape, _) in {**STEP_FIELDS, **DERIVED_FIELDS}.items()]
    return b"{" + b",".join(parts) + b"}"


_STEP_TEMPLATE = _step_template()


def _json_rows(values: np.ndarray) -> list[bytes]:
    """Each row's numbers as JSON text without brackets: shape (n,) → b"1.5", (n, k) → b"1.5,2.0".

    orjson formats a whole column at once (shortest round-trip reprs, NaN/inf as
    null) and one split cuts it into rows: far cheaper than a dict per step.
    """
    text = orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)
    return text[1:-1].split(b",") if values.ndim == 1 else text[2:-2].split(b"],[")


def _step_messages(block: StepBlock) -> list[bytes]:
    """The JSON text of each step."""
    columns = [getattr(block, name) for name in STEP_FIELDS] + list(_derived(block).values())
    return [_STEP_TEMPLATE % row
            for row in zip(*(_json_rows(np.ascontiguousarray(c)) for c in columns))]


# The named columns (StepBlock field: topic, schema title, description), each one message per step:
# protobuf of the schema named_proto makes from the names, or JSON {"t": ..., <name>: ...}.
NAMED_TOPICS = {
    "signals": (SIGNALS_TOPIC, "planquad.ControllerSignals",
                "The values a user's controller logs at each physics step (its `signals`)."),
    "states": (STATES_TOPIC, "planquad.ControllerStates",
               "A user's controller's own states (its `states`, integrated by MuJoCo) at each physics "
               "step's start."),
    "aero": (AERO_TOPIC, "planquad.Aerodynamics",
             "The aerodynamics at each physics step's start: the wind at the vehicle (w_X, w_Z m/s, gust_q "
             "rad/s), the airspeed in body axes (airspeed_1, airspeed_3 m/s), the wrench on the vehicle "
             "(force_X, force_Z N world frame, moment_y N m) and the rotor speeds (omega_1, omega_2 rad/s)."),
    "motor": (MOTOR_TOPIC, "planquad.Motors",
              "Motors with a speed at each physics step's start: rotor speeds omega_i and speed commands "
              "omega_cmd_i (rad/s), reaction torques torque_i = k_Q omega_i^2 about each rotor axis and "
              "yaw_torque = torque_1 - torque_2 (N m); with a battery its voltage (V), charge drawn (C) and "
              "current (A)."),
}


def _named_json_schema(names: tuple[str, ...], title: str, description: str) -> bytes:
    return orjson.dumps({
        "$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
        "description": description,
        "type": "object",
        "properties": {"t": {"type": "number", "description": "time at the step's start, s"},
                       **{name: {"type": ["number", "null"]} for name in names}},
        "required": ["t", *names], "additionalProperties": False})


def _step_json_schema() -> bytes:
    def array(shape, doc):
        if not shape:
            return {"type": "number", "description": doc}
        items = {"type": ["number", "null"]}  # null: a non-finite value (JSON has no NaN)
        return {"type": "array", "items": items, "minItems": shape[0], "maxItems": shape[0],
                "description": doc}

    return orjson.dumps({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "planquad.Step",
        "description": "One physics step of a planquad run; values at the step's start time.",
        "type": "object",
        "properties": {name: array(shape, doc)
                       for name, (shape, doc) in {**STEP_FIELDS, **DERIVED_FIELDS}.items()},
        "required": list(STEP_FIELDS) + list(DERIVED_FIELDS),
        "additionalProperties": False,
    })


class RunLogWriter:
    """Writes one run to an MCAP file; a context manager that finishes the file on
    exit, also on exception. Attachments, metadata and /scene go out at open time
    and each `write_block` flushes finished chunks, so a process killed mid-run
    leaves a file `read_log` still reads up to the last finished chunk.

    `reference_path` has shape (k, 2): X, Z points drawn as the reference line.
    signal_names, state_names: a user's controller's signals and states, each written to its
    topic (NAMED_TOPICS) when it names any; motor_names: the motors' columns (Motor.log_names).
    exclusive: create the file with O_EXCL (FileExistsError if the name is taken, by a file or
    a link), as `planquad run` does.
    encoding: the per-step records', "protobuf" (fixed-size planquad.Step messages; the named topics'
    messages of a schema made from their names, planquad.logs.named_proto) or "json" (as every
    release before 0.7.0 wrote them; ENCODINGS).
    """

    def __init__(self, path, *, scenario_name: str, scenario_text: str, model_xml: str,
                 model_mjb: bytes, reference_path: np.ndarray, arm: float,
                 metadata: dict[str, str], chunk_size: int = CHUNK_SIZE,
                 tf_period: float = TF_PERIOD, attachments: dict[str, bytes] | None = None,
                 signal_names: tuple[str, ...] = (), state_names: tuple[str, ...] = (),
                 exclusive: bool = False, aero: bool = False, motor_names: tuple[str, ...] = (),
                 encoding: str = "protobuf"):
        if encoding not in ENCODINGS:
            raise ValueError(f"encoding: expected one of {', '.join(ENCODINGS)}, got {encoding!r}")
        self._encoding = encoding
        reference_path = np.asarray(reference_path, dtype=np.float64)
        if reference_path.ndim != 2 or reference_path.shape[1] != 2:
            raise ValueError(f"reference_path: expected shape (k, 2), got {reference_path.shape}")
        bad = {k: type(v).__name__ for k, v in metadata.items() if not isinstance(v, str)}
        if bad:
            raise TypeError(f"metadata: values must be str, got {bad}; convert them with str()")
        if aero:                    # the aerodynamics' module only where the run has them
            from planquad.sim.aero import RECORD_NAMES
        self._names = {"signals": tuple(signal_names), "states": tuple(state_names),
                       "aero": RECORD_NAMES if aero else (), "motor": tuple(motor_names)}
        self._tf_period_ns = max(1, round(tf_period * 1e9))
        self._last_tf_slot = -1
        if exclusive:   # a new file or nothing: never an existing one, never through a link
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
            self._file = os.fdopen(os.open(os.fspath(path), flags, 0o644), "wb")
        else:
            self._file = open(os.fspath(path), "wb")
        self._closed = False
        try:
            self._open(scenario_name, scenario_text, model_xml, model_mjb, reference_path, arm,
                       metadata, chunk_size, attachments or {})
        except BaseException:
            self._file.close()
            raise

    def _open(self, scenario_name, scenario_text, model_xml, model_mjb, reference_path, arm,
              metadata, chunk_size, attachments):
        self._mcap = BulkWriter(self._file, chunk_size=chunk_size, library=library())
        # Zero times keep the file a pure function of its inputs (determinism).
        for name, media_type, data in (
            ("scenario.yaml", "application/yaml", scenario_text.encode()),
            ("model.xml", "application/xml", model_xml.encode()),
            ("model.mjb", "application/octet-stream", bytes(model_mjb)),
            *((name, "application/octet-stream", bytes(data)) for name, data in attachments.items()),
        ):
            self._mcap.add_attachment(0, 0, name, media_type, data)
        self._mcap.add_metadata(METADATA_NAME, {**metadata, "scenario": scenario_name})
        if self._encoding == "json":
            self._step_id = self._channel(STEP_TOPIC, "planquad.Step", "jsonschema", _step_json_schema(), "json")
        else:
            self._step_id = self._channel(STEP_TOPIC, step_proto.SCHEMA_NAME, "protobuf", step_proto.SCHEMA,
                                          "protobuf")
        self._tf_id = self._channel(TF_TOPIC, foxglove.FRAME_TRANSFORM, "protobuf",
                                    foxglove.schema(foxglove.FRAME_TRANSFORM), "protobuf")
        scene_id = self._channel(SCENE_TOPIC, foxglove.SCENE_UPDATE, "protobuf",
                                 foxglove.schema(foxglove.SCENE_UPDATE), "protobuf")
        self._summary_id = self._channel(SUMMARY_TOPIC, "planquad.Summary", "jsonschema",
                                         b'{"type":"object"}', "json")
        self._named = {}         # field: (channel id, JSON message template or NamedRecord)
        for field, names in self._names.items():     # a user's controller's own, the motors': one message per step
            if not names:
                continue
            topic, title, description = NAMED_TOPICS[field]
            if self._encoding == "json":
                channel = self._channel(topic, title, "jsonschema", _named_json_schema(names, title, description),
                                        "json")
                self._named[field] = (channel, b'{"t":%s' + b"".join(b',"%s":%%s' % n.encode()
                                                                     for n in names) + b"}")
            else:          # the schema made from the names (planquad.logs.named_proto)
                proto = named_proto.record(title, names)
                self._named[field] = (self._channel(topic, title, "protobuf", proto.schema, "protobuf"), proto)
        self._mcap.add_message(scene_id, 0, foxglove.scene_update(reference_path, arm), 0)
        self._last_ns = 0
        self._file.flush()

    def _channel(self, topic, schema_name, schema_encoding, schema, message_encoding) -> int:
        schema_id = self._mcap.register_schema(schema_name, schema_encoding, schema)
        return self._mcap.register_channel(topic, message_encoding, schema_id)

    def write_block(self, block: StepBlock) -> None:
        """One /planquad/step message per step, and one /tf every `tf_period` of log time."""
        self._check_open()
        bad = np.flatnonzero(~(block.t >= 0.0) | ~np.isfinite(block.t))
        if bad.size:
            i = bad[0]
            raise ValueError(f"StepBlock.t[{i}]: expected a finite time >= 0 s, got {block.t[i]}")
        if len(block) == 0:
            return
        ns = np.rint(block.t * 1e9).astype(np.int64)
        if self._encoding == "json":
            self._mcap.add_messages(self._step_id, ns.tolist(), _step_messages(block))
        else:
            records = self._mcap.message_records(self._step_id, ns, step_proto.DTYPE)
            step_proto.fill(records["data"], block, _derived(block))      # in place: no copy
            self._mcap.add_message_records(self._step_id, records)
        for field, (channel, template) in self._named.items():
            values, names = getattr(block, field), self._names[field]
            if values is None or values.shape[1] != len(names):
                raise ValueError(f"StepBlock.{field}: expected shape (n, {len(names)}) for {names}, got "
                                 f"{None if values is None else values.shape}")
            if isinstance(template, named_proto.NamedRecord):
                records = self._mcap.message_records(channel, ns, template.dtype)
                template.fill(records["data"], block.t, values)         # in place: no copy
                self._mcap.add_message_records(channel, records)
                continue
            rows = zip(*(_json_rows(np.ascontiguousarray(c)) for c in [block.t, *values.T]))
            self._mcap.add_messages(channel, ns.tolist(), [template % r for r in rows])
        self._write_tf(block, ns)
        self._last_ns = max(self._last_ns, int(ns[-1]))
        self._file.flush()

    def _write_tf(self, block: StepBlock, ns: np.ndarray) -> None:
        # The 3D view needs no more than ~100 Hz; a transform per physics step would
        # double the logging cost for nothing a viewer shows.
        period = self._tf_period_ns
        due = np.flatnonzero(np.diff(ns // period, prepend=self._last_tf_slot) > 0)
        if not due.size:
            return
        self._last_tf_slot = int(ns[due[-1]] // period)
        times = ns[due].tolist()
        messages = foxglove.frame_transforms(times, block.x[due, 0], block.x[due, 2], block.x[due, 4])
        self._mcap.add_messages(self._tf_id, times, messages)

    def write_summary(self, summary: dict) -> None:
        """The run's metrics and outcome as one JSON message at the last step's log
        time; numpy scalars and arrays are accepted, non-finite floats become null."""
        self._check_open()
        data = orjson.dumps(summary, option=orjson.OPT_SERIALIZE_NUMPY)
        self._mcap.add_message(self._summary_id, self._last_ns, data, self._last_ns)

    def _check_open(self):
        if self._closed:
            raise ValueError("RunLogWriter: the log is closed; open a new writer to write more")

    def close(self) -> None:
        """Finishes the MCAP (indexes, footer) and closes the file; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.finish()
        finally:
            self._file.close()

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
