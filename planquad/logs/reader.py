"""Reading run logs: every step back as arrays, and one-line errors for files that aren't logs.

`read_log` reads what `RunLogWriter` wrote, also a file cut short by a killed run
(up to its last whole chunk); `open_log` is the commands' way in: the same, with
every failure (missing, not MCAP, corrupt, not a planquad log) one LogError line.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import numpy as np
import orjson
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from planquad.errors import LogError
from planquad.logs.format import MAGIC, METADATA_NAME, SIGNALS_TOPIC, STEP_TOPIC, SUMMARY_TOPIC
from planquad.sim.records import STEP_FIELDS, StepBlock


@dataclasses.dataclass(frozen=True)
class RunLog:
    """A log read back: all steps, the summary (None if the run never wrote one),
    attachments by name, and metadata records by name. A user's controller's logged
    values are `steps.signals` (n, k), named by `signal_names`."""

    steps: StepBlock
    summary: dict | None
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]
    signal_names: tuple[str, ...] = ()

    def signal(self, name: str) -> np.ndarray:
        """One of the controller's logged values over the steps. Shape (n,)."""
        return self.steps.signals[:, self.signal_names.index(name)]


def _records(f, complete: bool):
    """The file's records in order, chunks broken up (the whole chunk, or nothing if
    it is broken). In a file without its end magic (a killed run), reading stops
    at the first record the cut broke."""
    try:
        yield from StreamReader(f).records
    except Exception:  # any decoder can fail on a cut record; only then is it expected
        if complete:
            raise


def read_log(path) -> RunLog:
    """Reads a log written by `RunLogWriter`, also one cut short by a killed run.

    JSON-decodes /planquad/step and /planquad/summary; ignores /tf and /scene.
    """
    with open(os.fspath(path), "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if f.read(len(MAGIC)) != MAGIC:
            raise ValueError(f"{path}: not an MCAP file (its first bytes are not the MCAP magic)")
        f.seek(-len(MAGIC), os.SEEK_END)
        complete = size > 2 * len(MAGIC) and f.read() == MAGIC
        f.seek(0)
        channels: dict[int, str] = {}
        columns: dict[str, list] = {name: [] for name in STEP_FIELDS}
        summary, attachments, metadata = None, {}, {}
        signal_names, signal_rows = None, []
        for record in _records(f, complete):
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                topic = channels[record.channel_id]
                if topic == STEP_TOPIC:
                    step = orjson.loads(record.data)
                    for name, column in columns.items():
                        column.append(step[name])
                elif topic == SUMMARY_TOPIC:
                    summary = orjson.loads(record.data)
                elif topic == SIGNALS_TOPIC:
                    values = orjson.loads(record.data)
                    if signal_names is None:
                        signal_names = tuple(k for k in values if k != "t")
                    signal_rows.append([values[k] for k in signal_names])
            elif isinstance(record, Attachment):
                attachments[record.name] = record.data
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    n = len(columns["t"])
    if signal_names is not None:   # a cut file may end between a step and its signals
        n = min(n, len(signal_rows))
    steps = StepBlock(**{  # None (a non-finite value written as null) reads as NaN
        name: np.array(columns[name][:n], dtype=np.float64).reshape(n, *shape)
        for name, (shape, _) in STEP_FIELDS.items()
    }, signals=None if signal_names is None else np.array(signal_rows[:n], dtype=np.float64).reshape(
        n, len(signal_names)))
    return RunLog(steps=steps, summary=summary, attachments=attachments, metadata=metadata,
                  signal_names=signal_names or ())


def open_log(path, *, need: tuple[str, ...] = ()) -> RunLog:
    """read_log with one-line errors: missing, a folder, not MCAP, corrupt, no planquad
    channels, or lacking an attachment named in `need` (e.g. "model.mjb")."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise LogError(f"{path}: is a directory, expected an MCAP log")
    if not path.is_file():
        raise LogError(f"{path}: no such log file")
    try:
        log = read_log(path)
    except Exception as error:   # the mcap reader raises several types for damaged files
        detail = " ".join(str(error).split()).removeprefix(f"{path}: ") or type(error).__name__
        raise LogError(f"{path}: cannot read the log: {detail}") from None
    if METADATA_NAME not in log.metadata and not len(log.steps) and "scenario.yaml" not in log.attachments:
        raise LogError(f"{path}: not a planquad log (no planquad metadata or /planquad/step messages)")
    for name in need:
        if name not in log.attachments:
            raise LogError(f"{path}: the log has no {name} attachment; re-run the scenario with this "
                           f"planquad to write one")
    return log
