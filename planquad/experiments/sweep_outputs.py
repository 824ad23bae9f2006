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

import csv
import json
import pathlib

import numpy as np

from planquad.errors import OutputError
from planquad.files import written_atomically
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
    return targets


def write_tables(result: SweepResult, spec: SweepSpec, out_dir, *, extra: dict | None = None,
                 force: bool = False) -> list[pathlib.Path]:
    """results.csv, results.parquet and summary.json (the first three of output_paths)."""
    out = pathlib.Path(out_dir)
    targets = check_outputs(out, spec, force=force)[:3]
    out.mkdir(parents=True, exist_ok=True)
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
            writer.writerow([_cell(columns[name][i]) for name in columns])


def _cell(value) -> str:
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
    from planquad.experiments.run import run_loaded
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import MODEL_PATH, default_vehicle

    chosen = np.flatnonzero(result.columns["status"] == "diverged") if which == "failures" \
        else np.flatnonzero(np.isin(result.columns["status"], ("ok", "diverged")))
    folder = pathlib.Path(out_dir) / "logs"
    folder.mkdir(parents=True, exist_ok=True)
    defaults = default_vehicle(scenario.model_file or MODEL_PATH)
    written = []
    for k in chosen:
        text = sample_yaml(scenario, result.fields, result.values[k], int(k))
        sample = parse_scenario(text, source=f"sample-{k}.yaml", defaults=defaults, trust=scenario.trust)
        run = run_loaded(sample, log_path=folder / f"sample-{k}.mcap", overwrite=force, fly_unflyable=True)
        written.append(run.log_path)
        if run.outcome.status == "interrupted":     # one signal stops them all
            break
    return written


CHECKPOINT = "checkpoint.npz"


def write_checkpoint(checkpoint: SweepCheckpoint, out_dir: pathlib.Path) -> pathlib.Path:
    """An interrupted sweep's checkpoint as one npz (plain arrays, no pickles), atomically."""
    arrays, meta = {}, {"fingerprint": checkpoint.fingerprint, "finished": sorted(checkpoint.finished),
                        "interrupted": {}}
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


def _columns(prefix: str, rows: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    # Text columns (status, reason) as unicode arrays: npz without pickles; read back as they were.
    return {f"{prefix}.{name}": values.astype(str) if values.dtype == object else values
            for name, values in rows.items()}


def read_checkpoint(out_dir: pathlib.Path) -> SweepCheckpoint:
    """The checkpoint an interrupted `planquad sweep -o DIR` left in DIR (OutputError if none)."""
    path = pathlib.Path(out_dir) / CHECKPOINT
    if not path.is_file():
        raise OutputError(f"{path}: no checkpoint to resume (a sweep leaves one when it is interrupted)")
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays.pop("meta")))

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
                           interrupted)
