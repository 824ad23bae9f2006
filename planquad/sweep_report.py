"""What a sweep leaves in its folder: the table (CSV, Parquet), the summary, the figures, logs.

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
from planquad.sweep import SweepResult, SweepSpec, sample_yaml

FIGURE = {"figsize": (8, 5), "dpi": 120}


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


def write_outputs(result: SweepResult, spec: SweepSpec, out_dir, *, extra: dict | None = None,
                  mark: tuple[float, float] | None = None, force: bool = False) -> list[pathlib.Path]:
    """Every file of the folder's list (output_paths) from the result; `mark`: a point of the
    heatmap to star (the scenario's own plant)."""
    out = pathlib.Path(out_dir)
    targets = check_outputs(out, spec, force=force)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(result, targets[0])
    write_parquet(result, targets[1])
    summary = {**result.summary(), **(extra or {})}
    targets[2].write_text(json.dumps(summary, indent=2) + "\n")
    histogram(result, targets[3])
    if len(spec.grid) == 2:
        heatmap(result, spec, targets[4], mark=mark)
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


def _figure():
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(**FIGURE)
    return figure, figure.subplots()


def histogram(result: SweepResult, path: pathlib.Path) -> None:
    figure, ax = _figure()
    ok = result.ok
    rms = result.columns["rms_position_error"][ok]
    ax.hist(rms, bins=min(50, max(5, int(len(rms) ** 0.5))), color="C0")
    ax.set(xlabel="RMS position error [m]", ylabel="samples",
           title=f"{len(ok)} samples, success rate {result.summary()['success_rate']:.1%}")
    ax.grid(alpha=0.4)
    figure.tight_layout()
    figure.savefig(path)


def heatmap(result: SweepResult, spec: SweepSpec, path: pathlib.Path, *,
            mark: tuple[float, float] | None = None) -> None:
    """RMS position error over a 2-field grid (log colour), failed cells grey, and the failure
    boundary: the cell edges between a tracked and a diverged plant."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap, LogNorm
    from matplotlib.patches import Patch

    (x_name, x_values), (y_name, y_values) = spec.grid
    shape = (len(x_values), len(y_values))          # itertools.product order: first field outer
    x_order, y_order = np.argsort(x_values), np.argsort(y_values)     # cells drawn in value order
    rms = result.columns["rms_position_error"].reshape(shape)[np.ix_(x_order, y_order)].T  # (ny, nx)
    failed = (~result.ok).reshape(shape)[np.ix_(x_order, y_order)].T
    figure, ax = _figure()
    x, y = np.asarray(x_values)[x_order], np.asarray(y_values)[y_order]
    log = [v.min() > 0 and v.max() / v.min() > 20 for v in (x, y)]      # a log-spaced grid
    x_edges, y_edges = _edges(x, log[0]), _edges(y, log[1])
    shown = np.where(failed, np.nan, rms)
    positive = shown[np.isfinite(shown) & (shown > 0)]
    spread = len(positive) and positive.max() > positive.min()
    norm = LogNorm(positive.min(), positive.max()) if spread else None
    mesh = ax.pcolormesh(x_edges, y_edges, shown, cmap="viridis", norm=norm)
    figure.colorbar(mesh, ax=ax, label="RMS position error [m]")
    if failed.any():
        ax.pcolormesh(x_edges, y_edges, np.where(failed, 1.0, np.nan), cmap=ListedColormap(["0.82"]))
        ax.add_collection(LineCollection(_boundary(failed, x_edges, y_edges), colors="crimson",
                                         linewidths=2.5))
    handles = [Patch(color="0.82", label="diverged")] if failed.any() else []
    if mark is not None:
        handles.append(ax.scatter(*mark, marker="*", s=220, color="white", edgecolors="black",
                                  zorder=3, label="the scenario's plant"))
    if handles:
        ax.legend(handles=handles, loc="upper right")
    if log[0]:
        ax.set_xscale("log")
    if log[1]:
        ax.set_yscale("log")
    ax.set(xlabel=x_name, ylabel=y_name,
           title=f"{result.summary()['success_rate']:.1%} of {failed.size} plants tracked"
                 + (" (red line: failure boundary)" if failed.any() else ""))
    figure.tight_layout()
    figure.savefig(path)


def _edges(centres: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around sorted grid values: midpoints (geometric on a log axis). Shape (n+1,)."""
    c = np.log(centres) if log else centres.astype(float)
    if len(c) == 1:
        inner, step = c, 0.5 if log else max(abs(c[0]) * 0.1, 0.5)
        edges = np.array([c[0] - step, c[0] + step])
    else:
        inner = (c[1:] + c[:-1]) / 2
        edges = np.concatenate(([2 * c[0] - inner[0]], inner, [2 * c[-1] - inner[-1]]))
    return np.exp(edges) if log else edges


def _boundary(failed: np.ndarray, x_edges: np.ndarray, y_edges: np.ndarray) -> list:
    """Segments [(x0, y0), (x1, y1)] on the edges between cells that differ in `failed` (ny, nx)."""
    segments = []
    ny, nx = failed.shape
    for i, j in zip(*np.nonzero(failed[:, 1:] != failed[:, :-1])):     # vertical edges
        segments.append([(x_edges[j + 1], y_edges[i]), (x_edges[j + 1], y_edges[i + 1])])
    for i, j in zip(*np.nonzero(failed[1:] != failed[:-1])):           # horizontal edges
        segments.append([(x_edges[j], y_edges[i + 1]), (x_edges[j + 1], y_edges[i + 1])])
    return segments


def write_sample_logs(scenario, result: SweepResult, which: str, out_dir: pathlib.Path, *,
                      force: bool = False) -> list[pathlib.Path]:
    """Re-run samples alone with logging: which = "failures" (diverged rows) or "all"."""
    from planquad.plant import MODEL_PATH, default_vehicle
    from planquad.run import run_loaded
    from planquad.scenario import parse_scenario

    chosen = np.flatnonzero(result.columns["status"] == "diverged") if which == "failures" \
        else np.flatnonzero(np.isin(result.columns["status"], ("ok", "diverged")))
    folder = pathlib.Path(out_dir) / "logs"
    folder.mkdir(parents=True, exist_ok=True)
    defaults = default_vehicle(scenario.model_file or MODEL_PATH)
    written = []
    for k in chosen:
        text = sample_yaml(scenario, result.fields, result.values[k], int(k))
        sample = parse_scenario(text, source=f"sample-{k}.yaml", defaults=defaults)
        run = run_loaded(sample, log_path=folder / f"sample-{k}.mcap", overwrite=force, fly_unflyable=True)
        written.append(run.log_path)
    return written
