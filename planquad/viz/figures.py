"""Plots of run logs: the paper's Figs. 2–6 drawn from one or more MCAP logs.

Every curve is a logged series, plotted at every step up to 50,000 steps (Agg draws two
20 000-step logs in a few seconds); a longer one is decimated for drawing, keeping each
run of steps' extremes (planquad.viz.decimate: no stride that could hide a thrust spike),
so that a million-step log is drawn in bounded memory. Labels from logs and arguments are
shown as written (planquad.viz.labels: printable, no mathtext).
The one derived series is the feedforward thrust of eq. (6), F = mix(ℓ) u_ff, with
the nominal arm ℓ recovered from the log itself (see `nominal_arm`). Several logs
overlay on the same axes, one colour per log: plant or total input solid,
reference or feedforward dashed.

Figures are `matplotlib.figure.Figure` objects with no pyplot and no GUI backend,
so nothing here needs a display and no global figure state is kept.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from planquad.errors import LogError, PlotError
from planquad.files import written_atomically
from planquad.logs.provenance import nominal_vehicle
from planquad.logs.reader import RunLog, open_log
from planquad.vehicle.mixer import thrust_from_input
from planquad.vehicle.params import Vehicle
from planquad.viz.decimate import drawn
from planquad.viz.labels import drawing, label

DPI = 150
MET_MIN_ERROR = 1e-6   # m: below it the met perturbation gain is not drawn
MIX_TOLERANCE = 1e-9   # relative residual of u2 = ℓ (F1 − F2) above which thrust_cmd is no pure mix
# file stem: the paper's figure and what it shows (the figure's title)
FIGURES = {
    "fig2_reference": "Fig. 2: reference states and reference path in the X–Z plane",
    "fig3_feedforward": "Fig. 3: feedforward inputs and feedforward thrusts",
    "fig4_output": "Figs. 4, 5 (left): output response, plant vs reference",
    "fig5_tracking_error": "Figs. 4, 5 (right): output tracking error e = x − x_ref",
    "fig6_feedback_vs_feedforward": "Fig. 6: total (feedback + feedforward) vs feedforward thrust",
    "fig7_lyapunov_margin": "§4, eq. (40): certified margin κ⁺ vs the perturbation the run met",
}
STATE_LABELS = ("X [m]", "Ẋ [m/s]", "Z [m]", "Ż [m/s]", "θ [rad]", "θ̇ [rad/s]")


@dataclasses.dataclass(frozen=True)
class PlotLog:
    """One log ready to plot: its data, the legend label, and the nominal arm ℓ (m)."""

    path: pathlib.Path
    label: str
    log: RunLog
    arm: float

    @property
    def recovered(self) -> int | None:
        """Steps read from a truncated log (no summary: the run was killed); None if complete."""
        return len(self.log.steps) if self.log.summary is None else None


@dataclasses.dataclass(frozen=True)
class PlotResult:
    """What `plot_logs` did: the PNGs written, in `FIGURES` order, and the logs drawn."""

    written: tuple[pathlib.Path, ...]
    logs: tuple[PlotLog, ...]

    @property
    def notes(self) -> list[str]:
        """One line per truncated log, for the command to print."""
        return [f"{p.path}: truncated log (no summary), recovered {p.recovered} steps"
                for p in self.logs if p.recovered is not None]


def nominal_arm(log: RunLog, source: str) -> float:
    """The arm ℓ the controller mixed with (eq. 6), in m, read from the log's own data.

    The log holds u and thrust_cmd = mix(ℓ) u (eq. 6), so F1 − F2 = u2/ℓ at every
    step: ℓ is the least-squares fit over the steps with F1 ≠ F2 (large moments
    weigh most, where rounding matters least). That is the arm actually used,
    whatever the files say. If no step commanded a moment, or the fit does not
    hold (thrusts that are not a pure mix of u), ℓ is the scenario's nominal arm,
    recorded in the log's metadata (model.arm) by `planquad run`.
    """
    steps = log.steps
    d, m = steps.thrust_cmd[:, 0] - steps.thrust_cmd[:, 1], steps.u[:, 1]
    ok = np.isfinite(d) & np.isfinite(m) & (d != 0.0)
    if ok.any():
        arm = float(np.dot(m[ok], m[ok]) / np.dot(m[ok], d[ok]))
        if np.max(np.abs(m[ok] - arm * d[ok])) <= MIX_TOLERANCE * np.max(np.abs(m[ok])):
            return arm
    return _scenario_arm(log, source)


def _scenario_arm(log: RunLog, source: str) -> float:
    """The nominal arm the run recorded in its metadata (a plot reads no scenario: the text of
    a log from someone else is never parsed, nor any file it names, to draw a figure)."""
    nominal = nominal_vehicle(log)
    if nominal is None:
        raise PlotError(f"{source}: the thrusts do not show the arm and the log's metadata does not "
                        f"give it (model.arm); expected a log written by `planquad run`")
    return nominal.arm


def _read(path: pathlib.Path) -> RunLog:
    try:
        log = open_log(path)
    except LogError as error:
        raise PlotError(str(error)) from None
    if len(log.steps) == 0:
        raise PlotError(f"{path}: no /planquad/step messages; expected a log written by `planquad run`")
    return dataclasses.replace(log, steps=plottable(log.steps))


# Beyond this magnitude matplotlib cannot scale an axis (a span of ±1.7e308 overflows to inf and
# it raises "Axis limits cannot be NaN or Inf"): such values, which only a diverged run or an
# edited log holds, are drawn as gaps, like a non-finite value.
PLOTTABLE = 1e300


def plottable(steps):
    """The steps with every value beyond ±PLOTTABLE (and non-finite) as NaN: what the figures draw."""
    changed = {}
    for field in dataclasses.fields(steps):
        values = getattr(steps, field.name)
        if isinstance(values, np.ndarray) and values.dtype.kind == "f":
            with np.errstate(invalid="ignore"):
                far = ~(np.abs(values) <= PLOTTABLE)
            if far.any():
                changed[field.name] = np.where(far, np.nan, values)
    return dataclasses.replace(steps, **changed) if changed else steps


def load_logs(paths: Sequence[str | os.PathLike], *,
              labels: Sequence[str] | None = None) -> list[PlotLog]:
    """Read every log (all before any plotting, so a bad one fails fast) and label it:
    `labels` if given, else the scenario name, with the file name added where two agree."""
    paths = [pathlib.Path(p) for p in paths]
    if not paths:
        raise PlotError("no logs given; expected one or more MCAP files")
    if labels is not None and len(labels) != len(paths):
        raise PlotError(f"labels: expected one per log ({len(paths)}), got {len(labels)}")
    logs = [_read(p) for p in paths]
    if labels is None:
        names = [label(log.metadata.get("planquad", {}).get("scenario")
                       or (log.summary or {}).get("scenario") or p.stem) for p, log in zip(paths, logs)]
        labels = [f"{n} ({label(p.name)})" if names.count(n) > 1 else n for n, p in zip(names, paths)]
    labels = [label(text, LABEL_LIMIT) for text in labels]
    return [PlotLog(p, text, log, nominal_arm(log, str(p)))
            for p, text, log in zip(paths, labels, logs)]


MARKERS = ("o", "s", "^", "v", "D", "P", "X", "*", "<", ">")
LABEL_LIMIT = 160    # characters of a log's label: its name (80) and file name, or --label


def _thrust_ff(p: PlotLog) -> np.ndarray:
    """Feedforward rotor thrusts [F1, F2] of eq. (6) with the nominal arm, N. Shape (n, 2)."""
    return thrust_from_input(p.log.steps.u_ff, p.arm)


def _status(p: PlotLog) -> str | None:
    """What a reader must know before trusting the curves: a cut or failed run."""
    if p.recovered is not None:
        return f"{p.label}: truncated log, recovered {p.recovered} steps"
    outcome = p.log.summary.get("outcome", "completed")
    if outcome == "completed":
        return None
    s = p.log.steps
    at = f" at t = {s.t[-1] + (s.t[-1] - s.t[-2] if len(s) > 1 else 0.0):.2f} s" if len(s) else ""
    return f"{p.label}: {outcome}{at} (after {len(s)} steps)"


def _plot(ax, x, y, *fmt, **style):
    """ax.plot of the curve (x, y), decimated when long (planquad.viz.decimate: every extreme
    kept); markers stay about where they would be on the whole curve."""
    keep = drawn(x, y)
    if keep is not None:
        n, x, y = len(x), np.asarray(x)[keep], np.asarray(y)[keep]
        if isinstance(style.get("markevery"), tuple):
            start, every = style["markevery"]
            scale = len(keep) / n
            style = {**style, "markevery": (int(start * scale), max(1, int(every * scale)))}
    return ax.plot(x, y, *fmt, **style)


def _figure(name: str, logs: Sequence[PlotLog], size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    notes = [note for note in map(_status, logs) if note]
    fig.suptitle("\n".join([FIGURES[name], *notes]))
    return fig


def _legend(fig: Figure, logs, styles, kinds: Sequence[tuple[str, str]] = ()) -> None:
    """One legend for the figure, outside the axes: an entry per run (its colour and marker) and
    one per line kind (("-", "flown"), ("--", "reference")), however many runs overlap."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=st["color"], marker=st["marker"], lw=2) for st in styles]
    labels = [p.label for p in logs]
    for dash, what in kinds:
        handles.append(Line2D([], [], color="0.3", ls=dash, lw=1.5))
        labels.append(what)
    fig.legend(handles, labels, loc="outside right upper", fontsize="small")


def _completed(p: PlotLog) -> bool:
    return (p.log.summary or {}).get("outcome", "completed") == "completed" and p.recovered is None


def _clip_diverged(ax, logs, styles, series) -> None:
    """A diverged run must not set the scale: the y-range is that of the runs that completed (or
    of every run before the first divergence); a run leaving it is drawn clipped, with a
    marker and its divergence time at the edge. series(p) → (t, y) per log."""
    completed = [series(p)[1] for p in logs if _completed(p)]
    if not completed or len(completed) == len(logs):
        return
    values = np.concatenate([np.ravel(y) for y in completed])
    values = values[np.isfinite(values)]
    if not len(values):
        return
    low, high = float(values.min()), float(values.max())
    pad = 0.1 * (high - low or abs(high) or 1.0)
    low, high = low - pad, high + pad
    ax.set_ylim(low, high)
    for p, st in zip(logs, styles):
        if _completed(p):
            continue
        t, y = series(p)
        outside = np.flatnonzero((y < low) | (y > high) | ~np.isfinite(y))
        if outside.size:
            k = outside[0]
            edge = high if not (np.isfinite(y[k]) and y[k] < low) else low
            _plot(ax, [t[k]], [edge], marker="X", ms=10, color=st["color"], clip_on=False)
            ax.annotate(f"{p.label}: off the scale from t = {t[k]:.2f} s", (t[k], edge), fontsize="small",
                        color=st["color"], xytext=(4, -12 if edge == high else 4), textcoords="offset points")


def _subplots(fig: Figure, rows: int, cols: int, **grid) -> np.ndarray:
    axes = fig.subplots(rows, cols, squeeze=False, **grid).ravel()
    for ax in axes:
        ax.grid(True, alpha=0.4)
    return axes


def _path_axes(ax):
    ax.set(xlabel="X [m]", ylabel="Z [m]", title="X–Z path")
    ax.set_aspect("equal", adjustable="datalim")


def _fig2_reference(logs, styles) -> Figure:
    fig = _figure("fig2_reference", logs, (13, 8))
    grid = fig.add_gridspec(3, 3)     # states in two columns, the path the full height beside
    state_axes = [fig.add_subplot(grid[i // 2, i % 2]) for i in range(6)]
    path_ax = fig.add_subplot(grid[:, 2])
    for ax in fig.axes:
        ax.grid(True, alpha=0.4)
    for p, st in zip(logs, styles):
        s = p.log.steps
        for i, ax in enumerate(state_axes):
            _plot(ax, s.t, s.x_ref[:, i], "--", **st, label=f"{p.label} reference")
        _plot(path_ax, s.x_ref[:, 0], s.x_ref[:, 2], "--", **st, label=f"{p.label} reference")
    for ax, ylabel in zip(state_axes, STATE_LABELS):
        ax.set(xlabel="t [s]", ylabel=ylabel, title=f"reference {ylabel.split()[0]}")
    _path_axes(path_ax)
    _legend(fig, logs, styles, (("--", "reference"),))
    return fig


def _fig3_feedforward(logs, styles) -> Figure:
    fig = _figure("fig3_feedforward", logs, (11, 6.5))
    axes = _subplots(fig, 2, 2)
    for p, st in zip(logs, styles):
        s, f_ff = p.log.steps, _thrust_ff(p)
        for ax, y in zip(axes, (s.u_ff[:, 0], s.u_ff[:, 1], f_ff[:, 0], f_ff[:, 1])):
            _plot(ax, s.t, y, "--", **st, label=f"{p.label} feedforward (ℓ = {p.arm:.6g} m)")
    for ax, (ylabel, title) in zip(axes, (("F_z [N]", "feedforward net force u1,ff"),
                                          ("M_y [N·m]", "feedforward torque u2,ff"),
                                          ("F1 [N]", "feedforward thrust, rotor 1 (eq. 6)"),
                                          ("F2 [N]", "feedforward thrust, rotor 2 (eq. 6)"))):
        ax.set(xlabel="t [s]", ylabel=ylabel, title=title)
    _legend(fig, logs, styles, (("--", "feedforward"),))
    return fig


def _fig4_output(logs, styles) -> Figure:
    fig = _figure("fig4_output", logs, (15, 4.8))
    axes = _subplots(fig, 1, 3, width_ratios=(1.3, 1.3, 1))
    for p, st in zip(logs, styles):
        s = p.log.steps
        plant = ((s.t, s.x[:, 0]), (s.t, s.x[:, 2]), (s.x[:, 0], s.x[:, 2]))
        reference = ((s.t, s.x_ref[:, 0]), (s.t, s.x_ref[:, 2]), (s.x_ref[:, 0], s.x_ref[:, 2]))
        for ax, xy, xy_ref in zip(axes, plant, reference):
            _plot(ax, *xy, "-", **st, label=p.label)
            _plot(ax, *xy_ref, "--", **st, alpha=0.7, label=f"{p.label} reference")
    axes[0].set(xlabel="t [s]", ylabel="X [m]", title="output X")
    axes[1].set(xlabel="t [s]", ylabel="Z [m]", title="output Z")
    _path_axes(axes[2])
    for ax, i in zip(axes[:2], (0, 2)):
        _clip_diverged(ax, logs, styles, lambda p, i=i: (p.log.steps.t, p.log.steps.x[:, i]))
    _legend(fig, logs, styles, (("-", "flown"), ("--", "reference")))
    return fig


def _fig5_tracking_error(logs, styles) -> Figure:
    fig = _figure("fig5_tracking_error", logs, (10, 7.5))
    axes = _subplots(fig, 3, 1, sharex=True)
    for p, st in zip(logs, styles):
        s = p.log.steps
        for ax, i in zip(axes, (0, 2, 4)):
            _plot(ax, s.t, s.x[:, i] - s.x_ref[:, i], **st, label=p.label)
    for ax, ylabel, i in zip(axes, ("e_X [m]", "e_Z [m]", "e_θ [rad]"), (0, 2, 4)):
        ax.set(ylabel=ylabel)
        _clip_diverged(ax, logs, styles, lambda p, i=i: (p.log.steps.t, p.log.steps.x[:, i] - p.log.steps.x_ref[:, i]))
    axes[-1].set(xlabel="t [s]")
    _legend(fig, logs, styles)
    return fig


def _fig6_feedback_vs_feedforward(logs, styles) -> Figure:
    fig = _figure("fig6_feedback_vs_feedforward", logs, (10, 6.5))
    axes = _subplots(fig, 2, 1, sharex=True)
    for p, st in zip(logs, styles):
        s, f_ff = p.log.steps, _thrust_ff(p)
        for k, ax in enumerate(axes):
            _plot(ax, s.t, s.thrust_cmd[:, k], "-", **st, label=f"{p.label} total (commanded)")
            _plot(ax, s.t, f_ff[:, k], "--", **st, alpha=0.7, label=f"{p.label} feedforward")
            ax.set(ylabel=f"F{k + 1} [N]", title=f"rotor {k + 1}")
    axes[-1].set(xlabel="t [s]")
    _legend(fig, logs, styles, (("-", "total (commanded)"), ("--", "feedforward")))
    return fig


def _nominal(p: PlotLog) -> Vehicle:
    """The nominal model of the log's law (its metadata), else the unit vehicle with its arm."""
    return nominal_vehicle(p.log) or Vehicle(1.0, 1.0, 1.0, p.arm)


def _fig7_lyapunov_margin(logs, styles) -> Figure:
    from planquad.controllers.margin import met_perturbation

    fig = _figure("fig7_lyapunov_margin", logs, (10, 5))
    ax = _subplots(fig, 1, 1)[0]
    missing = []
    for p, st in zip(logs, styles):
        s = p.log.steps
        met = np.full(len(s), np.nan)
        if len(s) > 2:
            met = met_perturbation(s.t, s.x, s.x_ref, s.u, s.u_ff, _nominal(p))
            # Where the error is at rounding level (Case A) the ratio says nothing.
            met[np.hypot(*(s.x - s.x_ref)[:, [0, 2]].T) < MET_MIN_ERROR] = np.nan
            _plot(ax, s.t, met, ":", **st, label=f"{p.label} κ met (from the log)")
        if np.isfinite(s.kappa_plus).any():
            _plot(ax, s.t, s.kappa_plus, "-", **st, label=f"{p.label} κ⁺ certified (eq. 40)")
        if len(s) > 2 and not (np.nan_to_num(s.kappa_plus) > 0).any() and not (np.nan_to_num(met) > 0).any():
            missing.append(p.label)       # nothing positive: a log scale has nothing to draw
    if missing:
        ax.text(0.01, 0.01, "not drawn (no positive value on this log scale): " + ", ".join(missing),
                transform=ax.transAxes, fontsize="small", color="0.3")
    ax.set(xlabel="t [s]", ylabel="perturbation gain ‖D‖/‖Δx‖ [1/s]", yscale="log")
    _legend(fig, logs, styles, (("-", "κ⁺ certified (eq. 40)"), (":", "κ met (from the log)")))
    return fig


def build_figures(logs: Sequence[PlotLog]) -> dict[str, Figure]:
    """The five figures, keyed by `FIGURES` stem. Axes, in `fig.axes` order:

    fig2: the six reference states x_ref[:, 0..5] vs t, then the path (X_d, Z_d);
    fig3: u_ff F_z, u_ff M_y, feedforward F1, F2 vs t;
    fig4: X, Z vs t (plant, reference), then the path (plant, reference);
    fig5: e_X, e_Z, e_θ vs t (x − x_ref at indices 0, 2, 4);
    fig6: rotor 1, rotor 2: thrust_cmd (solid) and feedforward thrust (dashed) vs t;
    fig7: κ met (dotted, planquad.margin.met_perturbation) and the logged κ⁺ (solid) vs t.
    Lines are labelled with the log's label; reference and feedforward lines add
    " reference" or " feedforward" and are dashed. Every line holds every step.
    """
    # One colour and one marker per log (markers staggered along the curve); earlier logs drawn
    # wider, so curves that coincide (the same reference in Cases A and B) still show every run.
    n = len(logs)
    styles = []
    for i, p in enumerate(logs):
        every = max(1, len(p.log.steps) // 10)          # ten markers a curve, each run's staggered
        styles.append({"color": f"C{i % 10}", "lw": 1.5 + (n - 1 - i) / max(1, n - 1),
                       "marker": MARKERS[i % len(MARKERS)], "markevery": (i * every // max(1, n), every), "ms": 5})
    return {name: draw(logs, styles) for name, draw in zip(FIGURES, (
        _fig2_reference, _fig3_feedforward, _fig4_output, _fig5_tracking_error,
        _fig6_feedback_vs_feedforward, _fig7_lyapunov_margin))}


def plot_logs(log_paths: Sequence[str | os.PathLike], out_dir: str | os.PathLike, *,
              force: bool = False, labels: Sequence[str] | None = None) -> PlotResult:
    """Write the five figures (`FIGURES`) of the logs, overlaid, as PNGs in out_dir.

    out_dir is created if missing. Nothing is written unless every log reads and
    no PNG would be overwritten (or force is set). Raises PlotError (exit code 2).
    """
    out = pathlib.Path(out_dir)
    if out.exists() and not out.is_dir():
        raise PlotError(f"{out}: exists and is not a directory; give a folder for the PNGs")
    targets = [out / f"{name}.png" for name in FIGURES]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise PlotError(f"{existing[0]}{more}: exists; pass --force to overwrite, or -o another folder")
    logs = load_logs(log_paths, labels=labels)
    try:
        with drawing():
            figures = build_figures(logs)
            out.mkdir(parents=True, exist_ok=True)
            for target, fig in zip(targets, figures.values()):
                with written_atomically(target) as partial:   # a signal mid-way leaves the old figure
                    fig.savefig(partial, dpi=DPI, format="png")
    except OSError as error:
        raise PlotError(f"{error.filename or out}: cannot write the plot ({error.strerror})") from None
    return PlotResult(written=tuple(targets), logs=tuple(logs))
