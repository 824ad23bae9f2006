"""How small can Case B's step record get, with the same fields, for the stock readers? Measured.

    python bench/bench_log_layouts.py [SCENARIO]   (default: scenarios/case_b.yaml)

Flies the scenario once and writes its logs again in several ways, printing the whole file over
its steps (everything: chunks, message indexes, /tf, attachments, summary), B/step:

  A. planquad's log (planquad.Step per step) at zstd levels 1 (planquad's), 3, 9, 19 and chunks
     of 128 KiB (planquad's), 1 MiB, 4 MiB;
  B. the same fields in another order (the reference's duplicates, x_ref[0..3] = flat_X[0..1],
     flat_Z[0..1], next to each other; the constant fields last): the messages only, the schema
     left as it is (its bytes are once per file; this file is for its size, not for reading);
  C. one message per block of steps on a second topic, the fields as packed repeated doubles,
     either a field's values step by step (row-major, as Step) or column by column, at levels 1/3/19:
     no per-step record, no per-step message index entry (16 B a step, uncompressed, in every
     per-step topic);
  D. bounds that no stock reader decodes as doubles: C's columns as the XOR of each value's bits
     with the previous step's (a Gorilla-style predictor, written as packed fixed64), and that
     byte-shuffled (each of the 8 byte planes of a column together), at zstd 19 and lzma (xz -9).

The only record every variant keeps is the step data; for A/B the per-step message records and
their index are those planquad writes. Asserts nothing.
"""

from __future__ import annotations

import lzma
import os
import pathlib
import sys
import tempfile

import numpy as np
import zstandard

import planquad
from planquad.logs import mcap_bulk, step_proto
from planquad.logs.foxglove import _varint  # protobuf's varint, as the log writes it
from planquad.logs.writer import RunLogWriter, _derived

KiB = 1024


def columns_of(steps) -> dict[str, np.ndarray]:
    """The Step fields as planquad writes them, each (n, width)."""
    n, derived = len(steps), _derived(steps)
    return {name: (derived[name] if name in derived else getattr(steps, name)).reshape(n, -1)
            for name in step_proto.FIELDS}


def write_log(path, steps, scenario, *, level=1, chunk=128 * KiB, steps_topic=True, extra=None):
    """The scenario's log as planquad writes it (protobuf), at zstd `level` and `chunk`; without the
    per-step topic where steps_topic is False; `extra` (schema bytes, [(log time, data)]) a second
    topic of block messages."""
    saved = mcap_bulk.COMPRESSION_LEVEL
    mcap_bulk.COMPRESSION_LEVEL = level
    try:
        with RunLogWriter(path, scenario_name=scenario.name, scenario_text=scenario.text, model_xml="<mujoco/>",
                          model_mjb=b"", reference_path=np.zeros((2, 2)), arm=1.0, metadata={},
                          chunk_size=chunk) as log:
            if extra is not None:
                schema, messages = extra
                channel = log._channel("/planquad/step_blocks", "planquad.StepBlock", "protobuf", schema, "protobuf")
            for i in range(0, len(steps), 2000):
                block = steps.slice(i, i + 2000)
                if steps_topic:
                    log.write_block(block)
                else:
                    log._write_tf(block, np.rint(block.t * 1e9).astype(np.int64))
            if extra is not None:
                for t, data in messages:
                    log._mcap.add_message(channel, t, data, t)
            log.write_summary({"outcome": "completed"})
    finally:
        mcap_bulk.COMPRESSION_LEVEL = saved
    return os.path.getsize(path) / len(steps)


def block_schema(names: list[str], wire_type: int) -> bytes:
    """A FileDescriptorSet of message StepBlock { repeated double|fixed64 <name> = i [packed] }."""
    s = step_proto
    fields = b"".join(
        s._sub(2, s._string(1, name) + s._key(3, 0) + s._varint(i) + s._key(4, 0) + s._varint(3)
               + s._key(5, 0) + s._varint(wire_type) + s._sub(8, s._key(2, 0) + b"\x01"))
        for i, name in enumerate(names, start=1))
    file = (s._string(1, "planquad/StepBlock.proto") + s._string(2, "planquad")
            + s._sub(4, s._string(1, "StepBlock") + fields) + s._string(12, "proto2"))
    return s._sub(1, file)


def block_messages(cols: dict[str, np.ndarray], t, per: int, *, by_column: bool, xor: bool = False):
    """[(log time, data)] of one StepBlock message per `per` steps, and the field names."""
    if by_column:
        series = {f"{name}_{j}" if c.shape[1] > 1 else name: c[:, j] for name, c in cols.items()
                  for j in range(c.shape[1])}
    else:
        series = {name: c for name, c in cols.items()}
    names, out = list(series), []
    for start in range(0, len(t), per):
        parts = []
        for i, name in enumerate(names, start=1):
            values = np.ascontiguousarray(series[name][start:start + per])
            raw = values.view(np.uint64)
            if xor:
                raw = raw ^ np.concatenate([np.zeros(1, np.uint64), raw[:-1]])
            data = raw.tobytes()
            parts.append(_varint(i << 3 | 2) + _varint(len(data)) + data)
        out.append((int(round(t[start] * 1e9)), b"".join(parts)))
    return names, out


def shuffled_bound(cols: dict[str, np.ndarray]) -> dict[str, float]:
    """Bytes a step of the columns XOR-predicted and byte-shuffled, compressed whole (a bound for
    generic compressors on these values: no stock reader decodes it)."""
    planes = []
    for c in cols.values():
        for j in range(c.shape[1]):
            raw = np.ascontiguousarray(c[:, j]).view(np.uint64)
            x = raw ^ np.concatenate([np.zeros(1, np.uint64), raw[:-1]])
            planes.append(x.view(np.uint8).reshape(-1, 8).T.copy())
    data = np.concatenate(planes, axis=None).tobytes()
    n = len(next(iter(cols.values())))
    return {"zstd 19": len(zstandard.ZstdCompressor(level=19).compress(data)) / n,
            "xz -9": len(lzma.compress(data, preset=9)) / n}


def main(path: str) -> None:
    scenario = planquad.load_scenario(path)
    steps = planquad.fly(scenario, progress=False).steps
    n, folder = len(steps), pathlib.Path(tempfile.mkdtemp(prefix="planquad-layouts-"))
    cols = columns_of(steps)
    print(f"{path}: {n} steps; the step record's data: {step_proto.SIZE} B/step before compression")
    print("A. planquad.Step per step, zstd level x chunk size (whole file, B/step):")
    for level in (1, 3, 9, 19):
        row = [write_log(folder / "a.mcap", steps, scenario, level=level, chunk=chunk)
               for chunk in (128 * KiB, 1024 * KiB, 4096 * KiB)]
        print(f"  level {level:2}: " + "   ".join(f"{c}: {b:6.1f}" for c, b in zip(("128 KiB", "1 MiB", "4 MiB"), row)))
    base = write_log(folder / "none.mcap", steps, scenario, steps_topic=False)
    print(f"  (the file without /planquad/step: {base:.1f} B/step: /tf, attachments, summary)")

    # B: reorder the Step fields (a schema of the same fields in another order: the file's own)
    order = ["t", "x", "position_error", "u", "thrust_cmd", "thrust", "x_ref", "flat_X", "flat_Z", "u_ff",
             "kappa_plus", "saturated"]
    saved = dict(step_proto.FIELDS)
    try:
        step_proto.FIELDS.clear()
        step_proto.FIELDS.update({k: saved[k] for k in order})
        step_proto.DTYPE, step_proto.FRAMING = step_proto._message_dtype(), {}
        for number, name in enumerate(order, start=1):
            step_proto.FRAMING[f"key_{name}"] = number << 3 | (2 if saved[name] else 1)
            if saved[name]:
                step_proto.FRAMING[f"length_{name}"] = 8 * int(np.prod(saved[name]))
        reordered = {level: write_log(folder / "b.mcap", steps, scenario, level=level) for level in (1, 19)}
    finally:
        step_proto.FIELDS.clear()
        step_proto.FIELDS.update(saved)
        step_proto.DTYPE = step_proto._message_dtype()
        step_proto.FRAMING = {}
        for number, (name, shape) in enumerate(saved.items(), start=1):
            step_proto.FRAMING[f"key_{name}"] = number << 3 | (2 if shape else 1)
            if shape:
                step_proto.FRAMING[f"length_{name}"] = 8 * int(np.prod(shape))
    print("B. the same Step, fields reordered (" + ", ".join(order) + "), 128 KiB: "
          + ", ".join(f"level {k}: {v:.1f}" for k, v in reordered.items()))

    print("C. one StepBlock message per block on a second topic, instead of /planquad/step (B/step):")
    for per in (380, 2000):
        for by_column in (False, True):
            names, messages = block_messages(cols, steps.t, per, by_column=by_column)
            schema = block_schema(names, 1)       # TYPE_DOUBLE
            row = {level: write_log(folder / "c.mcap", steps, scenario, level=level, steps_topic=False,
                                    extra=(schema, messages), chunk=max(128 * KiB, 2 * len(messages[0][1])))
                   for level in (1, 3, 19)}
            print(f"  {per:5} steps a message, {'by column' if by_column else 'row-major':9}: "
                  + "   ".join(f"level {k}: {v:6.1f}" for k, v in row.items()))
    print("D. bounds (no stock reader decodes these as the doubles):")
    names, messages = block_messages(cols, steps.t, 2000, by_column=True, xor=True)
    xored = {level: write_log(folder / "d.mcap", steps, scenario, level=level, steps_topic=False,
                              extra=(block_schema(names, 6), messages), chunk=1024 * KiB) for level in (3, 19)}
    print("  StepBlock by column, XOR with the previous step (fixed64), 2000 steps a message: "
          + ", ".join(f"level {k}: {v:.1f}" for k, v in xored.items()))
    bound = shuffled_bound(cols)
    print("  the columns XOR-predicted and byte-shuffled, the data alone: "
          + ", ".join(f"{k}: {v:.1f}" for k, v in bound.items()) + f"  (+ {base:.1f} for the rest of the file)")
    entropy = 0.0
    for c in cols.values():
        for j in range(c.shape[1]):
            raw = np.ascontiguousarray(c[:, j]).view(np.uint64)
            x = raw ^ np.concatenate([np.zeros(1, np.uint64), raw[:-1]])
            nz = x[x != 0]
            # the bits from the highest set bit of the XOR down: what a predictor must store
            entropy += float(np.sum(np.floor(np.log2(nz.astype(np.float64))) + 1)) / n / 8 if nz.size else 0.0
    print(f"  the XOR residuals' significant bits alone (no leading zeros): {entropy:.1f} B/step")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "scenarios/case_b.yaml")
