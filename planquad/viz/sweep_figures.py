"""The figures of a sweep folder: the RMS histogram and, for a 2-field grid, the heatmap."""

from __future__ import annotations

import pathlib

import numpy as np

from planquad.experiments.sweep import SweepResult
from planquad.files import written_atomically
from planquad.scenario.sweep_spec import SweepSpec, field_label
from planquad.viz.labels import drawing, label

FIGURE = {"figsize": (8, 5), "dpi": 120}


def _rate(result: SweepResult) -> str:
    rate = result.summary()["success_rate"]
    return "none flown" if rate is None else f"success rate {rate:.1%}"


def write_figures(result: SweepResult, spec: SweepSpec, paths: list[pathlib.Path], *,
                  mark: tuple[float, float] | None = None) -> list[pathlib.Path]:
    """The histogram at paths[0] and, for a 2-field grid, the heatmap at paths[1] (`mark`: a
    point to star, the scenario's own plant). Returns the paths written."""
    with drawing():      # field names come from the file: no mathtext
        histogram(result, paths[0])
        if len(spec.grid) == 2:
            heatmap(result, spec, paths[1], mark=mark)
            return paths[:2]
    return paths[:1]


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
           title=f"{len(ok)} samples, {_rate(result)}; the {int(ok.sum())} tracked shown")
    ax.grid(alpha=0.4)
    figure.tight_layout()
    with written_atomically(path) as partial:
        figure.savefig(partial, format="png")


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
    ax.set(xlabel=label(field_label(x_name)), ylabel=label(field_label(y_name)),
           title=f"{_rate(result)} of {failed.size} plants"
                 + (" (red line: failure boundary)" if failed.any() else ""))
    figure.tight_layout()
    with written_atomically(path) as partial:
        figure.savefig(partial, format="png")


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
