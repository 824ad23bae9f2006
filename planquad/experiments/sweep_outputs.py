"""What a sweep leaves in its folder: the table (CSV, Parquet), the summary, logs.

(The folder's figures are drawn by planquad.viz.sweep_figures into the paths named here.)

- results.csv, results.parquet: one row per sample (SweepResult.columns); floats in
  the CSV written with repr, so they read back bit for bit;
- summary.json: the success rate with its definition, percentiles, CVaR, the spec;
- rms_histogram.png; heatmap.png for a grid over two fields, with the failure boundary;
- logs/sample-K.mcap on request: those samples re-run alone as logged runs
  (sampling: step), whose summaries equal their rows.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import math
import os
import pathlib
import stat
import zipfile
from typing import Callable

import numpy as np

from planquad.errors import CheckpointError, OutputError
from planquad.files import made_folder, written_atomically
from planquad.experiments.sweep import ShardInterrupted, SweepCheckpoint, SweepResult, sample_yaml
from planquad.scenario.sweep_spec import SweepSpec


def output_paths(out: pathlib.Path, spec: SweepSpec) -> list[pathlib.Path]:
    names = ["results.csv", "results.parquet", "summary.json", "rms_histogram.png"]
    if len(spec.grid) == 2:
        names.append("heatmap.png")
    return [out / name for name in names]


def check_outputs(out: pathlib.Path, spec: SweepSpec, *, force: bool) -> list[pathlib.Path]:
    """The files the sweep will write; refused before any work if one exists (unless force)."""
    targets = output_paths(out, spec)
    existing = [t for t in targets if t.exists()]
    if existing and not force:
        raise OutputError(f"{existing[0]}: exists; pass --force to overwrite it, or -o another folder")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: not a folder; pass -o a folder")
    made_folder(out)           # before any flight: a folder that cannot be made is refused now
    if (out / "logs").is_symlink():    # where --logs writes: refused before any flight, as below
        made_folder(out / "logs", own=True)
    return targets


def write_tables(result: SweepResult, spec: SweepSpec, out_dir, *, extra: dict | None = None,
                 force: bool = False) -> list[pathlib.Path]:
    """results.csv, results.parquet and summary.json (the first three of output_paths)."""
    out = pathlib.Path(out_dir)
    targets = check_outputs(out, spec, force=force)[:3]
    summary = {**result.summary(), **(extra or {})}
    for target, write in ((targets[0], lambda path: write_csv(result, path)),
                          (targets[1], lambda path: write_parquet(result, path)),
                          (targets[2], lambda path: path.write_text(json.dumps(summary, indent=2) + "\n"))):
        with written_atomically(target) as partial:   # complete files only, whatever interrupts
            write(partial)
    return targets


def write_csv(result: SweepResult, path: pathlib.Path) -> None:
    columns = result.columns
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(list(columns))
        for i in range(len(columns["sample"])):
            writer.writerow([cell_text(columns[name][i]) for name in columns])


def cell_text(value) -> str:
    """A CSV cell: floats by repr (they read back bit for bit), integers, text."""
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (np.integer, int)):
        return str(int(value))
    return str(value)


def write_parquet(result: SweepResult, path: pathlib.Path) -> None:
    """The table as Parquet (Arrow types: float64, int64, string), for pandas, polars, DuckDB."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {name: pa.array(values.tolist() if values.dtype == object else values)
              for name, values in result.columns.items()}
    table = pa.table(arrays, metadata={"planquad.fields": json.dumps(result.fields)})
    pq.write_table(table, path)


def read_table(path: pathlib.Path) -> dict[str, np.ndarray]:
    """A results.parquet back as columns."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    return {name: np.array(table.column(name).to_pylist(), dtype=object)
            if table.schema.field(name).type == "string" else table.column(name).to_numpy()
            for name in table.column_names}


def write_sample_logs(scenario, result: SweepResult, which: str, out_dir: pathlib.Path, *,
                      force: bool = False) -> list[pathlib.Path]:
    """Re-run samples alone with logging: which = "failures" (diverged rows) or "all"."""
    from planquad.experiments import signals
    from planquad.experiments.run import run_loaded
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import MODEL_PATH, default_vehicle

    chosen = np.flatnonzero(result.columns["status"] == "diverged") if which == "failures" \
        else np.flatnonzero(np.isin(result.columns["status"], ("ok", "diverged")))
    folder = made_folder(pathlib.Path(out_dir) / "logs", own=True)
    defaults = default_vehicle(scenario.model_file or MODEL_PATH)
    written, signalled = [], signals.since()
    for k in chosen:
        text = sample_yaml(scenario, result.fields, result.values[k], int(k))
        sample = parse_scenario(text, source=f"sample-{k}.yaml", defaults=defaults, trust=scenario.trust,
                                path=scenario.path)      # the files it names: the scenario's
        run = run_loaded(sample, log_path=folder / f"sample-{k}.mcap", overwrite=force, fly_unflyable=True)
        written.append(run.log_path)
        if run.outcome.status == "interrupted" or signalled():     # one signal stops them all
            break
    return written


CHECKPOINT = "checkpoint.npz"


def write_checkpoint(checkpoint: SweepCheckpoint, out_dir: pathlib.Path) -> pathlib.Path:
    """An interrupted sweep's checkpoint as one npz (plain arrays, no pickles, stored
    uncompressed), atomically; its meta records the SHA-256 of every input (sweep_inputs)."""
    arrays, meta = {}, {"fingerprint": checkpoint.fingerprint, "inputs": checkpoint.inputs,
                        "finished": sorted(checkpoint.finished), "interrupted": {},
                        "written_by": written_under()}
    for first, rows in checkpoint.finished.items():
        arrays.update(_columns(f"rows.{first}", rows))
    for first, shard in checkpoint.interrupted.items():
        meta["interrupted"][str(first)] = {"done": sorted(shard.done), "running": shard.running}
        for g, rows in shard.done.items():
            arrays.update(_columns(f"part.{first}.{g}", rows))
        for name, value in (shard.checkpoint or {}).items():
            arrays[f"ck.{first}.{name}"] = np.asarray(value)
    arrays["meta"] = np.array(json.dumps(meta))
    target = pathlib.Path(out_dir) / CHECKPOINT
    with written_atomically(target) as partial:
        with open(partial, "wb") as f:
            np.savez(f, **arrays)
    return target


def written_under() -> dict[str, str]:
    """The planquad and the environment a checkpoint's rows were flown under (its versions and
    numerics: planquad.numerics.environment): a resume under others would mix two runs' bits."""
    from planquad.numerics import environment
    from planquad.version import __version__

    return {"planquad": __version__, **environment()}


def _columns(prefix: str, rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    # Text columns (status, reason) as unicode arrays: npz without pickles; read back as they were.
    return {f"{prefix}.{name}": values.astype(str) if values.dtype == object else values
            for name, values in rows.items()}


@dataclasses.dataclass(frozen=True)
class Expected:
    """What one array of a checkpoint must be: its dtype (a numpy dtype string such as "<f8";
    "U": text of at most `width` characters) and shape (an axis None: any length up to
    `longest`)."""

    dtype: str
    shape: tuple
    width: int = 0
    longest: int = 0


def read_checkpoint(out_dir: pathlib.Path, *, max_bytes: int,
                    layout: Callable[[dict], dict[str, Expected]]) -> SweepCheckpoint:
    """The checkpoint an interrupted `planquad sweep -o DIR` left in DIR, read as untrusted input.

    A regular file of at most max_bytes; a zip whose members are all stored (no compression:
    nothing decompresses beyond the file's own size), each an .npy array whose header is
    checked before its data are read: never a pickle, and exactly the dtype and shape
    `layout(meta)` expects (meta: the JSON the checkpoint carries, which layout checks; it
    raises CheckpointError for a meta of another sweep). So reading costs at most about
    twice the file's size in memory. Anything else is a CheckpointError naming the file
    (OutputError if there is none)."""
    path = pathlib.Path(out_dir) / CHECKPOINT
    if not os.path.lexists(path):
        raise OutputError(f"{path}: no checkpoint to resume (a sweep leaves one when it is interrupted)")
    try:     # never through a link, never blocking on a FIFO
        file = open(os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK), "rb")
    except OSError as error:
        raise CheckpointError(f"{path}: cannot be read ({error.strerror}); a checkpoint is the regular "
                              f"file a sweep writes") from None
    with file:
        info = os.fstat(file.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise CheckpointError(f"{path}: not a regular file (a FIFO, a device, a folder); a checkpoint "
                                  f"is the file a sweep writes")
        if info.st_size > max_bytes:
            raise CheckpointError(f"{path}: {info.st_size} bytes, more than a checkpoint of this sweep can "
                                  f"hold ({max_bytes})")
        with _as_checkpoint_error(path):
            archive = zipfile.ZipFile(file)
        arrays, meta = _read_checkpoint_archive(path, archive, info.st_size, layout)
    return _assemble(arrays, meta)


def _read_checkpoint_archive(path: pathlib.Path, archive: zipfile.ZipFile, size: int, layout):
    with archive:
        with _as_checkpoint_error(path):
            by_name, meta = _read_meta(archive, size)
        with _as_checkpoint_error(path, zip_errors=False):
            expected = layout(meta)
        with _as_checkpoint_error(path):
            return _read_arrays(archive, by_name, expected), meta


@contextlib.contextmanager
def _as_checkpoint_error(path: pathlib.Path, *, zip_errors: bool = True):
    """Whatever a malformed file raises while it is read, as one CheckpointError naming it."""
    try:
        yield
    except CheckpointError as error:
        raise CheckpointError(f"{path}: {error}") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, KeyError,
            NotImplementedError, RecursionError, UnicodeError) as error:
        if not zip_errors:
            raise
        raise CheckpointError(f"{path}: not a checkpoint planquad wrote ({type(error).__name__}: "
                              f"{str(error)[:200]!r})") from None


def _read_meta(archive: zipfile.ZipFile, size: int) -> tuple[dict[str, zipfile.ZipInfo], dict]:
    """The archive's members by name, checked (stored, unique, within the file), and its meta."""
    members = archive.infolist()
    names = [m.filename for m in members]
    if len(set(names)) != len(names):
        raise CheckpointError("a member appears twice")
    if sum(m.file_size for m in members) > size:
        raise CheckpointError("its members claim more bytes than the file holds")
    for member in members:
        if member.compress_type != zipfile.ZIP_STORED or member.flag_bits & 0x1:
            raise CheckpointError(f"member {member.filename[:80]!r} is compressed or encrypted; planquad "
                                  f"writes checkpoints stored (np.savez)")
    by_name = {m.filename: m for m in members}
    if "meta.npy" not in by_name:
        raise CheckpointError("no meta.npy: not a checkpoint planquad wrote")
    text = _read_array(archive, by_name["meta.npy"], "meta", Expected("U", (), width=size // 4 + 1))
    try:
        meta = json.loads(str(text))
    except ValueError as error:
        raise CheckpointError(f"meta: not JSON ({error})") from None
    if not isinstance(meta, dict):
        raise CheckpointError("meta: expected a JSON object")
    return by_name, meta


def _read_arrays(archive: zipfile.ZipFile, by_name: dict[str, zipfile.ZipInfo],
                 expected: dict[str, Expected]) -> dict[str, np.ndarray]:
    names = list(by_name)
    found = {name[:-len(".npy")] for name in names if name.endswith(".npy")} - {"meta"}
    if len(found) + 1 != len(names):
        raise CheckpointError(f"member {next(n for n in names if not n.endswith('.npy'))[:80]!r}: not an array")
    missing, extra = sorted(set(expected) - found), sorted(found - set(expected))
    if missing:
        raise CheckpointError(f"array {missing[0]} is missing ({len(missing)} in all)")
    if extra:
        raise CheckpointError(f"array {extra[0][:80]!r} is not one a checkpoint of this sweep has")
    return {name: _read_array(archive, by_name[name + ".npy"], name, expected[name]) for name in expected}


def _read_array(archive: zipfile.ZipFile, member: zipfile.ZipInfo, name: str, expected: Expected) -> np.ndarray:
    """One member as an array, its header checked against `expected` before its data are read."""
    from numpy.lib import format as npy

    with archive.open(member) as f:
        version = npy.read_magic(f)
        if version not in ((1, 0), (2, 0)):
            raise CheckpointError(f"{name}: .npy format version {version}, expected 1.0 or 2.0")
        read_header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
        shape, fortran, dtype = read_header(f, max_header_size=4096)
        if dtype.hasobject:
            raise CheckpointError(f"{name}: holds Python objects (a pickle); a checkpoint holds plain arrays")
        _check_header(name, shape, fortran, dtype, expected)
        count = math.prod(shape)
        nbytes = count * dtype.itemsize
        if member.file_size != f.tell() + nbytes:
            raise CheckpointError(f"{name}: {member.file_size} bytes, its header says {f.tell() + nbytes}")
        data = f.read(nbytes)
        if len(data) != nbytes:
            raise CheckpointError(f"{name}: cut short")
    return np.frombuffer(data, dtype=dtype, count=count).reshape(shape).copy()


def _check_header(name: str, shape: tuple, fortran: bool, dtype: np.dtype, expected: Expected) -> None:
    if expected.dtype == "U":
        right = dtype.kind == "U" and dtype.str[0] in "<|" and dtype.itemsize // 4 <= expected.width
        wanted = f"text of at most {expected.width} characters"
    else:
        right, wanted = dtype.str == expected.dtype, expected.dtype
    if not right:
        raise CheckpointError(f"{name}: dtype {dtype.str}, expected {wanted}")
    fits = len(shape) == len(expected.shape) and all(
        n == want if want is not None else 0 <= n <= expected.longest for n, want in zip(shape, expected.shape))
    if not fits or (fortran and len(shape) > 1):
        wanted = tuple("any" if n is None else n for n in expected.shape)
        raise CheckpointError(f"{name}: shape {shape}{' (Fortran order)' if fortran else ''}, expected "
                              f"{wanted}".replace("'any'", "any"))


def _assemble(arrays: dict[str, np.ndarray], meta: dict) -> SweepCheckpoint:
    """The SweepCheckpoint of checked arrays and meta."""
    def columns(prefix: str) -> dict[str, np.ndarray]:
        out = {}
        for key, values in arrays.items():
            if key.startswith(prefix + "."):
                name = key[len(prefix) + 1:]
                out[name] = values.astype(object) if name == "reason" else values
        return out

    interrupted = {}
    for first, shard in meta["interrupted"].items():
        ck = {key.split(".", 2)[2]: value for key, value in arrays.items() if key.startswith(f"ck.{first}.")}
        interrupted[int(first)] = ShardInterrupted({g: columns(f"part.{first}.{g}") for g in shard["done"]},
                                                   shard["running"], ck or None)
    return SweepCheckpoint(meta["fingerprint"], {first: columns(f"rows.{first}") for first in meta["finished"]},
                           interrupted, meta["inputs"])
