"""A sweep's checkpoint and tables are evidence: believed only once re-simulation agrees.

- `load_checkpoint`: the checkpoint.npz an interrupted sweep left, as untrusted input. Read
  bounded (planquad.experiments.sweep_outputs.read_checkpoint: its size, stored zip members,
  every array's dtype and shape known from its header before its data are read, no pickles);
  tied to this sweep (the SHA-256 of the scenario's text and of every file it names, the
  fingerprint of its spec, shard size and controller); every value in its range (statuses,
  step counts, times, starts within the run, finite states and metrics); then spot-checked:
  a few finished rows chosen at random, and one sample of the shard in flight to the step it
  stopped at, are re-simulated and must match bit for bit.
- `verify_tables`: re-simulates a written table's rows (all, or a seeded random sample) and
  checks results.csv and results.parquet bit for bit, as `replay --verify` does for a log,
  and summary.json against the table.

Every refusal is a CheckpointError (exit 2) or VerifyFailed (exit 1) of one line.
"""

from __future__ import annotations

import dataclasses
import pathlib
import re
import secrets

import numpy as np

from planquad.errors import CheckpointError, OutputError, VerifyFailed
from planquad.experiments.sweep import (
    METRICS,
    SHARD_SIZE,
    SweepCheckpoint,
    check_resumable,
    check_samples,
    fly_rows,
    group_loop,
    sample_groups,
    sample_scenario,
    sweep_fingerprint,
    sweep_inputs,
)
from planquad.experiments.sweep_outputs import CHECKPOINT, Expected, read_checkpoint
from planquad.printable import printable
from planquad.scenario.sweep_spec import SweepSpec

SPOT_ROWS = 3                   # finished rows a resume re-simulates, chosen at random
MAX_REASON = 2000               # characters of a row's reason (the honest ones: a few hundred)
CHECKPOINT_BYTES = 16 << 20     # a checkpoint's size at most: this plus CHECKPOINT_SAMPLE_BYTES a sample
CHECKPOINT_SAMPLE_BYTES = 32 << 10
TABLE_BYTES, TABLE_ROW_BYTES = 1 << 20, 16 << 10    # a table's size at most: this plus a row's
INPUT_FIELDS = ("scenario", "trajectory.file", "model_file", "wind.series.file")
FLOATS = ("rms_position_error", "max_position_error", "rms_X", "rms_Z", "rms_theta", "max_abs_theta",
          "peak_thrust", "diverged_at")
COUNTS = ("saturated_steps", "steps")
TEXT = ("status", "reason")
# The loop's arrays about a sample's verdict and metrics: the ones still comparable once it diverged.
VERDICT = ("diverged_step", "x_diverged", "warned_diverged", "warnings_diverged", "reasons")


@dataclasses.dataclass
class _Sweep:
    """The sweep a checkpoint or table must be of: scenario, spec, its sample table."""

    scenario: object
    spec: SweepSpec
    values: np.ndarray
    shard_size: int
    controller: object = None

    def __post_init__(self):
        self.inputs = sweep_inputs(self.scenario)
        self.fingerprint = sweep_fingerprint(self.scenario, self.spec, self.shard_size, self.controller, self.inputs)
        self.S = len(self.values)
        self.starts = list(range(0, self.S, self.shard_size))
        self._groups: dict[int, tuple[list, list[list[int]]]] = {}
        self._templates: dict[tuple[int, int], tuple[dict, dict]] = {}

    def count(self, first: int) -> int:
        return min(self.shard_size, self.S - first)

    def groups(self, first: int) -> tuple[list, list[list[int]]]:
        """The shard's sample scenarios and groups (positions in the shard)."""
        if first not in self._groups:
            indices = range(first, first + self.count(first))
            self._groups[first] = sample_groups(self.scenario, self.spec.fields, self.values[first:first +
                                                len(indices)], indices)
        return self._groups[first]

    def templates(self, first: int, g: int) -> tuple[dict, dict]:
        """A fresh loop's checkpoint for group g of the shard, and for its first sample alone:
        the arrays a checkpoint of that group must have; the axis where the two differ is the
        sample axis of each."""
        if (first, g) not in self._templates:
            samples, groups = self.groups(first)
            members = [samples[i] for i in groups[g]]
            self._templates[first, g] = (group_loop(members, 1, self.controller).checkpoint(),
                                         group_loop(members[:1], 1, self.controller).checkpoint())
        return self._templates[first, g]

    def steps(self, indices) -> tuple[np.ndarray, np.ndarray]:
        """Each row's steps and timestep (its own when the duration or the timestep is swept)."""
        if not {"duration", "timestep"} & set(self.spec.fields):
            return np.full(len(indices), self.scenario.n_steps), np.full(len(indices), self.scenario.timestep)
        samples = [sample_scenario(self.scenario, self.spec.fields, self.values[k], int(k)) for k in indices]
        return np.array([s.n_steps for s in samples]), np.array([s.timestep for s in samples])


# --- resume: the checkpoint


def load_checkpoint(out_dir, scenario, spec: SweepSpec, *, shard_size: int = SHARD_SIZE, controller=None,
                    spot_rows: int = SPOT_ROWS, nthread: int = 1,
                    rng: np.random.Generator | None = None) -> tuple[SweepCheckpoint, str]:
    """DIR/checkpoint.npz checked to be this sweep's, from these inputs, in range, and spot-
    checked by re-simulation (spot_rows finished rows and one sample in flight, chosen by
    `rng`: by default unpredictably, so a forger cannot know which). (The checkpoint, a line
    saying what was re-simulated.) CheckpointError (exit 2) for anything else."""
    sweep = _Sweep(scenario, spec, check_samples(scenario, spec), shard_size, controller)
    checkpoint = read_checkpoint(pathlib.Path(out_dir), max_bytes=CHECKPOINT_BYTES + CHECKPOINT_SAMPLE_BYTES * sweep.S,
                                 layout=lambda meta: _layout(sweep, meta))
    path = pathlib.Path(out_dir) / CHECKPOINT
    try:
        _check_values(sweep, checkpoint)
        said = _spot_check(sweep, checkpoint, spot_rows, nthread,
                           rng if rng is not None else np.random.default_rng(secrets.randbits(64)))
    except CheckpointError as error:
        raise CheckpointError(f"{path}: {error}") from None
    return checkpoint, said


def _layout(sweep: _Sweep, meta: dict) -> dict[str, Expected]:
    """The arrays a checkpoint with this meta must hold, once the meta is checked: its form,
    then that it is this sweep's from these inputs (naming the first input that changed),
    then its shards."""
    _check_meta_form(meta)
    _check_written_under(meta["written_by"])
    check_resumable(SweepCheckpoint(meta["fingerprint"], {}, {}, meta["inputs"]), sweep.inputs, sweep.fingerprint)
    _check_meta_shards(sweep, meta)
    expected = {}
    for first in meta["finished"]:
        expected.update(_row_arrays(f"rows.{first}", sweep.count(first)))
    for key, shard in meta["interrupted"].items():
        first = int(key)
        samples, groups = sweep.groups(first)
        for g in shard["done"]:
            expected.update(_row_arrays(f"part.{first}.{g}", len(groups[g])))
        if shard["running"] is not None:
            group, _ = sweep.templates(first, shard["running"])
            n_steps = samples[groups[shard["running"]][0]].n_steps
            for name, array in group.items():
                if name == "reasons":
                    want = Expected("U", array.shape, width=MAX_REASON)
                elif name.startswith("law.") and array.ndim and array.shape[0] == 0:    # a queue
                    want = Expected(array.dtype.str, (None, *array.shape[1:]), longest=n_steps)
                else:
                    want = Expected(array.dtype.str, array.shape)
                expected[f"ck.{first}.{name}"] = want
    return expected


def _row_arrays(prefix: str, n: int) -> dict[str, Expected]:
    return {f"{prefix}.{name}": Expected("<f8" if name in FLOATS else "<i8" if name in COUNTS else "U", (n,),
                                         width=16 if name == "status" else MAX_REASON) for name in METRICS}


def _need(ok: bool, what: str) -> None:
    if not ok:
        raise CheckpointError(f"meta: {what}")


def _check_meta_form(meta: dict) -> None:
    need = _need
    need(set(meta) == {"fingerprint", "inputs", "finished", "interrupted", "written_by"},
         "expected the keys fingerprint, inputs, finished, interrupted, written_by (a checkpoint written "
         "before planquad recorded its inputs and its environment cannot be resumed: start again with --force)")
    written = meta["written_by"]
    need(isinstance(written, dict) and 0 < len(written) <= 64 and all(
        isinstance(k, str) and isinstance(v, str) and len(k) <= 64 and len(v) <= 200 for k, v in written.items()),
        "written_by: expected the planquad and environment it was flown under (names and versions)")
    need(isinstance(meta["fingerprint"], str) and re.fullmatch("[0-9a-f]{64}", meta["fingerprint"]) is not None,
         "fingerprint: expected 64 hex digits")
    inputs = meta["inputs"]
    need(isinstance(inputs, dict) and "scenario" in inputs and set(inputs) <= set(INPUT_FIELDS),
         f"inputs: expected the scenario and the files it names ({', '.join(INPUT_FIELDS[1:])})")
    for entry in inputs.values():
        need(isinstance(entry, dict) and set(entry) == {"path", "sha256"} and isinstance(entry["path"], str)
             and len(entry["path"]) <= 4096 and isinstance(entry["sha256"], str)
             and re.fullmatch("[0-9a-f]{64}", entry["sha256"]) is not None,
             "inputs: expected each a path and a SHA-256")


def _check_written_under(written: dict) -> None:
    """CheckpointError unless the checkpoint's rows were flown under this planquad and environment
    (versions, CPU kernels: planquad.numerics.environment): a resume elsewhere would finish the
    table with another release's or machine's bits beside them, which the spot check of a few rows
    need not see (a change that moves some rows only: 0.8.0's warning count)."""
    from planquad.experiments.sweep_outputs import written_under

    here = written_under()
    for key in sorted(set(written) | set(here)):
        if written.get(key) != here.get(key):
            raise CheckpointError(
                f"meta: written_by: its rows were flown under {key} {printable(written.get(key, 'unrecorded'), 60)}, "
                f"this is {key} {printable(here.get(key, 'unrecorded'), 60)}; a resume here would finish the table "
                f"with other bits beside them: resume it where it was interrupted, or start again with --force")


def _check_meta_shards(sweep: _Sweep, meta: dict) -> None:
    need = _need
    shards = set(sweep.starts)
    finished = meta["finished"]
    need(isinstance(finished, list) and all(type(f) is int and f in shards for f in finished)
         and len(set(finished)) == len(finished),
         f"finished: expected shard starts of this sweep (0, {sweep.shard_size}, ... below {sweep.S})")
    interrupted = meta["interrupted"]
    need(isinstance(interrupted, dict), "interrupted: expected an object")
    for key, shard in interrupted.items():
        need(re.fullmatch("0|[1-9][0-9]{0,17}", key) is not None and int(key) in shards
             and int(key) not in finished, f"interrupted: {key[:20]!r} is no unfinished shard of this sweep")
        need(isinstance(shard, dict) and set(shard) == {"done", "running"}, f"interrupted.{key}: expected "
             f"done and running")
        done, running = shard["done"], shard["running"]
        n_groups = len(sweep.groups(int(key))[1])
        need(isinstance(done, list) and all(type(g) is int for g in done) and done == list(range(len(done)))
             and len(done) < n_groups, f"interrupted.{key}.done: expected the groups 0, 1, ... flown "
                                       f"before the one in flight (of {n_groups})")
        need(running is None or (type(running) is int and running == len(done)),
             f"interrupted.{key}.running: expected the group after those done ({len(done)}) or null")


def _check_values(sweep: _Sweep, checkpoint: SweepCheckpoint) -> None:
    """Every row in its range; every loop checkpoint within the run, finite where it must be."""
    for first, rows in checkpoint.finished.items():
        _check_rows(sweep, f"rows.{first}", rows, range(first, first + sweep.count(first)))
    for first, shard in checkpoint.interrupted.items():
        samples, groups = sweep.groups(first)
        for g, rows in shard.done.items():
            _check_rows(sweep, f"part.{first}.{g}", rows, [first + i for i in groups[g]])
        if shard.checkpoint is not None:
            _check_loop(sweep, f"ck.{first}", shard.checkpoint, *sweep.templates(first, shard.running),
                        samples[groups[shard.running][0]])


def _check_rows(sweep: _Sweep, prefix: str, rows: dict, indices) -> None:
    def need(ok: np.ndarray, name: str, what: str) -> None:
        bad = np.flatnonzero(~np.asarray(ok, dtype=bool))
        if len(bad):
            value = rows[name][bad[0]]
            raise CheckpointError(f"{prefix}.{name}[{bad[0]}] (sample {indices[bad[0]]}) = "
                                  f"{str(value)[:60]!r}: expected {what}")

    (n, h), status, steps = sweep.steps(indices), rows["status"], rows["steps"]
    ok, diverged = status == "ok", status == "diverged"
    need(ok | diverged, "status", "ok or diverged (a finished shard's rows are flown)")
    need((steps >= 0) & (steps <= n) & (~ok | (steps == n)), "steps",
         "the steps flown: the scenario's (for status ok) or fewer")
    need((rows["saturated_steps"] >= 0) & (rows["saturated_steps"] <= steps), "saturated_steps",
         "0 to the steps flown")
    horizon = n * h * (1 + 1e-9)
    at = rows["diverged_at"]
    need(np.where(ok, np.isnan(at), np.isfinite(at) & (at >= 0) & (at <= horizon)), "diverged_at",
         "NaN for status ok, else a time within the run")
    reason = rows["reason"].astype(str)
    need(np.where(ok, reason == "", reason != ""), "reason", "empty for status ok, else why it diverged")
    for name in FLOATS[:-1]:
        value = rows[name]
        need((steps == 0) | (np.isfinite(value) & ((name == "peak_thrust") | (value >= 0))), name,
             "a finite number (>= 0 for an error)")


def _check_loop(sweep: _Sweep, prefix: str, ck: dict, group: dict, single: dict, sample) -> None:
    def need(ok, name: str, what: str) -> None:
        if not np.all(ok):
            raise CheckpointError(f"{prefix}.{name}: expected {what}")

    start, n = int(ck["start"]), sample.n_steps
    need(0 <= start < n, "start", f"a step within the run (0 to {n - 1}), got {start}")
    diverged = ck["diverged_step"]
    need((diverged >= -1) & (diverged <= start), "diverged_step", f"-1 or a step up to {start}")
    alive = diverged < 0
    need((ck["reasons"] == "") == alive, "reasons", "empty exactly for the samples that did not diverge")
    steps = ck["stats.steps"]
    need((steps >= 0) & (steps <= start) & (~alive | (steps == start)), "stats.steps",
         f"the steps flown, {start} for the samples that did not diverge")
    need((ck["stats.saturated"] >= 0) & (ck["stats.saturated"] <= steps), "stats.saturated",
         "0 to the steps flown")
    need(ck["warning"] >= 0, "warning", "counts >= 0")
    need(np.isfinite(ck["gains"]) & (ck["gains"] >= 0), "gains", "finite rotor gains >= 0")
    need(np.isfinite(ck["stats.final"]) | (steps == 0)[:, None], "stats.final", "finite once a step was flown")
    for name, array in ck.items():
        if array.dtype.kind != "f" or name in ("x_diverged", "stats.final"):
            continue
        axis = _sample_axis(group[name], single[name])
        finite = np.isfinite(array)
        if start == 0 and array.shape == group[name].shape:
            # nothing flown yet (a stop in the first block): a fresh loop's own NaN stands (an
            # MPC's previous command, none yet), where that loop holds it
            finite |= np.isnan(array) & np.isnan(group[name])
        if len(alive) == 1:       # a group of one: every array is its sample's
            need(finite | ~alive[0], name, "finite numbers while the sample flies")
        elif axis is None:
            need(finite, name, "finite numbers")
        else:         # the samples still flying: finite (a diverged one may hold NaN)
            need(np.moveaxis(finite, axis, 0)[alive], name, "finite numbers for the samples that did not diverge")


def _sample_axis(group: np.ndarray, single: np.ndarray) -> int | None:
    """The axis of a loop array that runs over the samples: where a group's template and its
    first sample's alone differ (None: a value of the whole group, or a group of one)."""
    differs = [a for a in range(group.ndim) if group.shape[a] != single.shape[a]]
    return differs[0] if differs else None


def _spot_check(sweep: _Sweep, checkpoint: SweepCheckpoint, spot_rows: int, nthread: int,
                rng: np.random.Generator) -> str:
    """Re-simulate spot_rows finished rows and one sample in flight; CheckpointError on a difference."""
    claimed = {}          # sample index -> (where, its row)
    for first, rows in checkpoint.finished.items():
        for i in range(sweep.count(first)):
            claimed[first + i] = (f"rows.{first}", i, rows)
    for first, shard in checkpoint.interrupted.items():
        groups = sweep.groups(first)[1]
        for g, rows in shard.done.items():
            for i, position in enumerate(groups[g]):
                claimed[first + position] = (f"part.{first}.{g}", i, rows)
    chosen = sorted(rng.choice(sorted(claimed), min(spot_rows, len(claimed)), replace=False).tolist()) \
        if claimed else []
    said = []
    if chosen:
        flown = fly_rows(sweep.scenario, sweep.spec.fields, sweep.values[chosen], chosen, nthread,
                         controller=sweep.controller)
        for j, k in enumerate(chosen):
            where, i, rows = claimed[k]
            for name in METRICS:
                if not _same(rows[name][i], flown[name][j]):
                    raise CheckpointError(f"{where}.{name}[{i}] (sample {k}) = {_shown(rows[name][i])}, but "
                                          f"sample {k} re-simulated gives {_shown(flown[name][j])}: not a "
                                          f"checkpoint of this sweep's flights")
        said.append(f"rows {', '.join(map(str, chosen))}")
    for first, shard in checkpoint.interrupted.items():
        if shard.checkpoint is not None:
            said.append(_spot_check_flight(sweep, first, shard, rng))
    return f"re-simulated {' and '.join(said)} bit for bit" if said else "nothing flown to re-simulate"


def _spot_check_flight(sweep: _Sweep, first: int, shard, rng: np.random.Generator) -> str:
    """One sample of the group in flight flown alone to the step it stopped at: its part of
    the loop's checkpoint must be what the checkpoint holds."""
    samples, groups = sweep.groups(first)
    members = groups[shard.running]
    ck, start = shard.checkpoint, int(shard.checkpoint["start"])
    group, single = sweep.templates(first, shard.running)
    j = int(rng.integers(len(members)))
    loop = group_loop([samples[members[j]]], 1, sweep.controller)
    loop.run(start, lambda block: None)
    alone = loop.checkpoint()
    still_flying = loop.diverged_step[0] < 0
    for name, value in alone.items():
        if not still_flying and not (name.startswith("stats.") or name in VERDICT):
            continue              # a diverged sample is stepped on in its batch, not alone
        axis = _sample_axis(group[name], single[name])
        held = ck[name] if axis is None else np.take(ck[name], [j], axis=axis)
        if held.shape != value.shape or not _same(held, value):
            raise CheckpointError(f"ck.{first}.{name} of sample {first + members[j]} differs from that sample "
                                  f"re-simulated to step {start}: not a checkpoint of this sweep's flights")
    return f"sample {first + members[j]} to step {start} (in flight)"


def _same(a, b) -> bool:
    """Bit for bit (NaN equal to NaN of the same bits; text by value)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind in "OU" or b.dtype.kind in "OU":
        return a.shape == b.shape and bool(np.all(a.astype(str) == b.astype(str)))
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _shown(value) -> str:
    value = value.item() if isinstance(value, np.generic) else value
    return repr(value)[:80]


# --- verify: the tables


def choose_rows(samples: int, n: int, seed: int) -> list[int]:
    """n of the rows 0..samples−1 drawn without replacement by `seed`, in order."""
    return sorted(np.random.default_rng(seed).choice(samples, min(n, samples), replace=False).tolist())


def verify_tables(out_dir, scenario, spec: SweepSpec, *, rows: list[int] | None = None, nthread: int = 2,
                  controller=None, progress: bool | None = False) -> str:
    """Re-simulate rows (all, or those given) of the sweep in DIR and check results.csv and
    results.parquet (each that exists) bit for bit, every row's sample index and varied values,
    and summary.json against the table. The line "verified: N of M rows re-simulated bit for
    bit ..."; VerifyFailed (exit 1) naming the file, the first row and column that differ."""
    from tqdm import tqdm

    from planquad.experiments.progress import shows_bar

    out = pathlib.Path(out_dir)
    values = check_samples(scenario, spec)
    S, names = len(values), ["sample", *spec.fields, *METRICS]
    tables = _read_tables(out, S)
    summary = _read_summary(out / "summary.json")
    if summary is not None and isinstance(summary.get("inputs"), dict):
        _check_summary_inputs(summary["inputs"], sweep_inputs(scenario))
    for table, columns in tables.items():
        _check_shape(table, columns, names, S)
        _check_inputs(table, columns, spec.fields, values)
    chosen = list(range(S)) if rows is None else sorted(set(rows))
    bar = tqdm(total=len(chosen), unit="sample", desc="verify", disable=not shows_bar(progress),
               bar_format="{l_bar}{bar}| {n:.0f}/{total} [{elapsed}<{remaining}, {rate_fmt}]")
    try:
        flown_rows, unflown = _verify_rows(tables, scenario, spec, values, chosen, nthread, controller, bar)
    finally:
        bar.close()
    said = f"verified: {flown_rows} of {S} rows re-simulated bit for bit ({', '.join(tables)})"
    if unflown:
        said += f"; {unflown} rows not flown (status interrupted or lost: resume the sweep to fly them)"
    if summary is not None:
        _check_summary(summary, tables, spec, scenario)
        said += "; summary.json agrees with the table"
    return said


def _verify_rows(tables: dict, scenario, spec: SweepSpec, values: np.ndarray, chosen: list[int], nthread: int,
                 controller, bar) -> tuple[int, int]:
    """The chosen rows of every table against re-simulation (those claimed flown) or the row
    of a sample not flown, in row order: (rows re-simulated, rows not flown)."""
    flown_rows = unflown = 0
    for at in range(0, len(chosen), SHARD_SIZE):
        chunk = chosen[at:at + SHARD_SIZE]
        claimed_flown = [k for k in chunk if not all(_status(c, k) in ("interrupted", "lost")
                                                      for c in tables.values())]
        flown = fly_rows(scenario, spec.fields, values[claimed_flown], claimed_flown, nthread,
                         controller=controller) if claimed_flown else {}
        position = {k: j for j, k in enumerate(claimed_flown)}
        for k in chunk:
            for table, columns in tables.items():
                if k in position:
                    expected = {name: flown[name][position[k]] for name in METRICS}
                else:
                    expected = _unflown_row(_status(columns, k))
                _compare_row(table, columns, k, expected)
        flown_rows += len(claimed_flown)
        unflown += len(chunk) - len(claimed_flown)
        bar.update(len(chunk))
    return flown_rows, unflown


def _read_tables(out: pathlib.Path, S: int) -> dict[str, dict[str, object]]:
    """{file name: {column: cells}}: the CSV's cells as text, the Parquet file's as arrays."""
    from planquad.files import read_regular_file

    limit = TABLE_BYTES + TABLE_ROW_BYTES * S
    tables = {}
    csv_path, parquet_path = out / "results.csv", out / "results.parquet"
    if csv_path.exists() or csv_path.is_symlink():
        import csv
        import io

        try:
            text = read_regular_file(csv_path, limit, what="sweep table").decode()
            lines = list(csv.reader(io.StringIO(text, newline="")))
        except (OSError, UnicodeDecodeError, csv.Error) as error:
            raise OutputError(f"{csv_path}: not a sweep table ({error})") from None
        header, cells = (lines[0], lines[1:]) if lines else ([], [])
        tables["results.csv"] = {"": header, **{name: [row[j] if j < len(row) else None for row in cells]
                                               for j, name in enumerate(header)}, "#": cells}
    if parquet_path.exists() or parquet_path.is_symlink():
        tables["results.parquet"] = _read_parquet(parquet_path, limit, S)
    if not tables:
        raise OutputError(f"{out}: no results.csv or results.parquet to verify (pass -o the sweep's folder)")
    return tables


PARQUET_CODECS = ("SNAPPY", "UNCOMPRESSED")     # pyarrow's default, which write_tables uses; or none


def _read_parquet(path: pathlib.Path, limit: int, S: int) -> dict[str, object]:
    import stat

    import pyarrow
    import pyarrow.parquet as pq

    try:
        info = path.lstat()
        if not stat.S_ISREG(info.st_mode) or info.st_size > limit:
            raise OutputError(f"{path}: expected a regular file of at most {limit} bytes (a sweep table)")
        with open(path, "rb") as f:
            parquet = pq.ParquetFile(f)
            meta = parquet.metadata
            # The sizes in the footer are the writer's word: a forged one claimed 1000 bytes for 300 MB
            # of zstd pages (14 KB; 1 GB of memory). Only what planquad writes (snappy, which inflates
            # at most ~22-fold, or none) is read, and no more rows than the sweep has.
            for i in range(meta.num_row_groups):
                for j in range(meta.row_group(i).num_columns):
                    codec = meta.row_group(i).column(j).compression
                    if codec not in PARQUET_CODECS:
                        raise OutputError(f"{path}: column {meta.row_group(i).column(j).path_in_schema[:60]!r} is "
                                          f"compressed with {codec[:20]}; planquad writes {' or '.join(PARQUET_CODECS)} "
                                          f"(re-run the sweep to write its table)")
            if meta.num_rows > S:
                raise VerifyFailed(f"{path.name}: {meta.num_rows} rows, the sweep has {S} (the same --samples and "
                                   f"--seed as the sweep?)")
            unpacked = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
            if unpacked > limit:
                raise OutputError(f"{path}: {unpacked} bytes once decompressed, more than a table of this "
                                  f"sweep holds ({limit})")
            table = parquet.read()
    except (OSError, ValueError, pyarrow.ArrowException) as error:
        raise OutputError(f"{path}: not a sweep table ({str(error)[:200]})") from None
    columns = {"": table.column_names, "#types": {f.name: str(f.type) for f in table.schema}}
    for name in table.column_names:
        column = table.column(name)
        columns[name] = np.array(column.to_pylist(), dtype=object) if str(column.type) == "string" \
            else column.to_numpy()
    return columns


def _check_shape(table: str, columns: dict, names: list[str], S: int) -> None:
    header = list(columns[""])
    if header != names:
        first = next(j for j in range(max(len(header), len(names)))
                     if j >= len(header) or j >= len(names) or header[j] != names[j])
        got = repr(header[first])[:60] if first < len(header) else "nothing"
        want = names[first] if first < len(names) else "nothing"
        raise VerifyFailed(f"{table}: column {first + 1} is {got}, expected {want}")
    n = len(columns[names[0]])
    if n != S:
        raise VerifyFailed(f"{table}: {n} rows, the sweep has {S} (the same --samples and --seed as the sweep?)")
    if "#" in columns:
        short = next((i for i, row in enumerate(columns["#"]) if len(row) != len(names)), None)
        if short is not None:
            raise VerifyFailed(f"{table}: row {short}: {len(columns['#'][short])} cells, expected {len(names)}")
    if "#types" in columns:
        for name in names:
            want = "string" if name in TEXT else "int64" if name in ("sample", *COUNTS) else "double"
            if columns["#types"][name] != want:
                raise VerifyFailed(f"{table}: column {name} is of type {columns['#types'][name]}, expected {want}")


def _check_inputs(table: str, columns: dict, fields: list[str], values: np.ndarray) -> None:
    """Every row's sample index and varied values: the sweep's draw (or grid), bit for bit."""
    expected = {"sample": np.arange(len(values)), **{f: values[:, j] for j, f in enumerate(fields)}}
    for k in range(len(values)):
        _compare_row(table, columns, k, {name: column[k] for name, column in expected.items()},
                     what="the sweep's")


def _status(columns: dict, k: int) -> str:
    return str(columns["status"][k])


def _unflown_row(status: str) -> dict:
    """A row not flown: what the sweep writes for it (NaN metrics, −1 counts)."""
    row = {name: np.nan for name in METRICS}
    row.update({"saturated_steps": -1, "steps": -1, "status": status,
                "reason": "interrupted" if status == "interrupted" else None})     # lost: its shard's error
    return row


def _compare_row(table: str, columns: dict, k: int, expected: dict, *, what: str = "re-simulation") -> None:
    from planquad.experiments.sweep_outputs import cell_text

    for name, want in expected.items():
        got = columns[name][k]
        if want is None:           # any text (a lost shard's reason)
            same = isinstance(got, str) and got.startswith("shard lost: ")
        elif table == "results.csv":
            same = got == cell_text(want)
        else:
            same = _same(np.asarray(got, dtype=np.asarray(want).dtype) if not isinstance(got, str) else got, want) \
                if got is not None else False
        if not same:
            raise VerifyFailed(f"{table}: row {k}, column {name}: the table has {_shown(got)}, {what} "
                               f"{'value is' if what != 're-simulation' else 'gives'} {_shown(want)}")


def _read_summary(path: pathlib.Path) -> dict | None:
    import json

    from planquad.files import read_regular_file

    if not (path.exists() or path.is_symlink()):
        return None
    try:
        summary = json.loads(read_regular_file(path, 1 << 20, what="sweep summary (JSON)"))
    except (OSError, ValueError, RecursionError) as error:
        raise OutputError(f"{path}: not a sweep summary ({str(error)[:200]})") from None
    if not isinstance(summary, dict):
        raise OutputError(f"{path}: not a sweep summary (expected a JSON object)")
    return summary


def recorded_draws(out_dir) -> tuple[int, int | None] | None:
    """The (samples, seed) a Monte Carlo sweep's summary.json says it drew, so that `sweep
    --verify` re-draws what the table holds without --samples/--seed repeated; None where
    there is no summary. Untrusted: a summary that lies makes verify re-simulate other rows,
    which then differ from the table's."""
    summary = _read_summary(pathlib.Path(out_dir) / "summary.json")
    if summary is None:
        return None
    samples, seed = summary.get("samples"), summary.get("seed")
    if not (type(samples) is int and 1 <= samples <= 1_000_000 and (seed is None or type(seed) is int)):
        raise OutputError(f"{pathlib.Path(out_dir) / 'summary.json'}: its samples and seed are not a sweep's "
                          f"(got {str(samples)[:20]}, {str(seed)[:20]}); pass --samples and --seed")
    # Before drawing them (a million samples are ~23 min of checks here): the table must hold that many.
    for name, rows in _table_rows(pathlib.Path(out_dir), samples).items():
        if rows != samples:
            raise VerifyFailed(f"summary.json: {samples} samples, but {name} holds {rows} rows: the summary is not "
                               f"this table's (or pass --samples and --seed)")
    return samples, seed


def _table_rows(out: pathlib.Path, S: int) -> dict[str, int]:
    """{table: its rows} of the tables in `out`, counted without reading a cell: the CSV's lines
    (read within the size limit of S rows), the Parquet file's footer."""
    import csv
    import io
    import stat

    from planquad.files import read_regular_file

    limit, rows = TABLE_BYTES + TABLE_ROW_BYTES * S, {}
    csv_path, parquet_path = out / "results.csv", out / "results.parquet"
    if csv_path.exists() or csv_path.is_symlink():
        try:
            text = read_regular_file(csv_path, limit, what="sweep table").decode()
            rows["results.csv"] = max(sum(1 for _ in csv.reader(io.StringIO(text, newline=""))) - 1, 0)
        except (OSError, UnicodeDecodeError, csv.Error) as error:
            raise OutputError(f"{csv_path}: not a sweep table ({error})") from None
    if parquet_path.exists() or parquet_path.is_symlink():
        import pyarrow
        import pyarrow.parquet as pq

        try:
            if not stat.S_ISREG(parquet_path.lstat().st_mode):
                raise OutputError(f"{parquet_path}: expected a regular file (a sweep table)")
            with open(parquet_path, "rb") as f:
                rows["results.parquet"] = pq.ParquetFile(f).metadata.num_rows
        except (OSError, ValueError, pyarrow.ArrowException) as error:
            raise OutputError(f"{parquet_path}: not a sweep table ({str(error)[:200]})") from None
    return rows


def _check_summary_inputs(recorded: dict, inputs: dict) -> None:
    for field, now in inputs.items():
        then = recorded.get(field)
        if not isinstance(then, dict) or then.get("sha256") != now["sha256"]:
            named = "the scenario" if field == "scenario" else field
            raise VerifyFailed(f"summary.json: {named} {now['path']} is not the one the table was made from "
                               f"(its SHA-256 differs from the one recorded): the table cannot be this "
                               f"scenario's")


def _check_summary(summary: dict, tables: dict, spec: SweepSpec, scenario) -> None:
    """summary.json's figures are the table's, and its spec the sweep's."""
    import json

    from planquad.experiments.sweep import SweepResult

    columns = _typed_columns(tables, spec.fields)
    derived = json.loads(json.dumps(SweepResult(spec.fields, columns).summary()))
    # What `planquad sweep` adds (write_tables' extra): all of it or none (a table written from
    # Python without it), each the sweep's; the engine the machine's, a name; nothing else.
    added = [key for key in CLI_SUMMARY if key in summary]
    if added and len(added) != len(CLI_SUMMARY):
        missing = next(key for key in CLI_SUMMARY if key not in summary)
        raise VerifyFailed(f"summary.json: {missing} is missing, which `planquad sweep` writes beside "
                           f"{', '.join(added[:3])}")
    unknown = sorted(key for key in summary if key not in derived and key not in CLI_SUMMARY)
    if unknown:
        raise VerifyFailed(f"summary.json: {printable(unknown[0], 60)} is no field a sweep writes")
    if added:
        from planquad.experiments.run import lyapunov_margin

        derived.update({"fields": spec.fields, "seed": spec.seed, "grid": bool(spec.grid), "scenario": scenario.name,
                        "sampling": "step",
                        "lyapunov_margin": json.loads(json.dumps(lyapunov_margin(scenario, scenario.duration)))})
        engine = summary["engine"]
        if not (isinstance(engine, str) and 0 < len(engine) <= 200 and engine.isprintable()):
            raise VerifyFailed(f"summary.json: engine is {printable(engine, 60)}, expected the name of what flew "
                               f"it (local, LocalCluster(N), a scheduler's address, mjx (device))")
        if not isinstance(summary["inputs"], dict) or set(summary["inputs"]) != set(sweep_inputs(scenario)):
            raise VerifyFailed("summary.json: inputs are not the scenario and the files it names")
    for key, want in derived.items():
        if key not in summary or not _same_json(summary[key], want):
            got = summary.get(key, "nothing")
            raise VerifyFailed(f"summary.json: {key} is {str(got)[:80]}, the table gives {str(want)[:80]}")


# What `planquad sweep` writes into summary.json beside the table's figures (cli.app's `extra`).
CLI_SUMMARY = ("scenario", "fields", "seed", "grid", "engine", "sampling", "inputs", "lyapunov_margin")


def _same_json(a, b) -> bool:
    """Equal JSON values of one type each (a bool is no number; floats by their bits, NaN equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_json(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_json(x, y) for x, y in zip(a, b))
    if type(a) is float and type(b) is float:
        return bool(np.isnan(a) and np.isnan(b)) or np.float64(a).tobytes() == np.float64(b).tobytes()
    return type(a) is type(b) and a == b


def _typed_columns(tables: dict, fields: list[str]) -> dict[str, np.ndarray]:
    """The table's columns as the sweep holds them (the Parquet file's, else the CSV's parsed)."""
    if "results.parquet" in tables:
        columns = tables["results.parquet"]
        return {name: columns[name] for name in ["sample", *fields, *METRICS]}
    cells = tables["results.csv"]
    typed = {}
    for name in ["sample", *fields, *METRICS]:
        kind = object if name in TEXT else np.int64 if name in ("sample", *COUNTS) else float
        try:
            typed[name] = np.array([kind(c) if kind is not object else c for c in cells[name]], dtype=kind)
        except ValueError:
            raise VerifyFailed(f"results.csv: column {name} holds a cell that is no number") from None
    return typed
