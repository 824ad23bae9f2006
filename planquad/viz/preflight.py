"""The pre-flight figure (`planquad check --plot`): the checked quantities over time with their limits."""

from __future__ import annotations

import numpy as np

from planquad.files import written_atomically
from planquad.reference.feasibility import margin_series
from planquad.viz.labels import drawing, label

PLOT_POINTS = 2000


def plot_margins(scenario, path, violation=None):
    """The checked quantities over time with their limits, as a PNG; `violation` (the report's
    first, planquad.reference.feasibility.Violation) marked on every panel, in the terminal's units.
    Returns the matplotlib Figure written."""
    import matplotlib
    matplotlib.use("Agg")

    with drawing():          # the scenario's name in the title: no mathtext
        return _plot_margins(scenario, path, violation)


def _plot_margins(scenario, path, violation):
    from matplotlib.figure import Figure

    t = np.linspace(0.0, scenario.duration, PLOT_POINTS)
    from planquad.experiments.assemble import feedforward_inversion   # the drag-aware one, if chosen

    inversion = feedforward_inversion(scenario)
    order = 4 if inversion is None else inversion.order
    series = margin_series(t, scenario.trajectory.flat(t, order), scenario.model, inversion=inversion)
    figure = Figure(figsize=(10, 9), dpi=120)
    axes = figure.subplots(4, 1, sharex=True)
    for r, color in (("F1", "tab:red"), ("F2", "tab:blue")):
        axes[0].plot(t, series[r], color=color, label=f"rotor {r[1]}")
        axes[3].plot(t, np.gradient(series[r], t), color=color, label=f"rotor {r[1]}")
    axes[0].axhline(0.0, color="k", lw=0.8, ls="--", label="0 (no pulling)")
    if scenario.actuator is not None and scenario.actuator.limited:
        axes[0].axhline(scenario.actuator.thrust_max, color="k", ls=":", label="thrust_max")
    axes[1].plot(t, series["theta"], label="theta_ref")
    for bound in (-np.pi / 2, np.pi / 2):
        axes[1].axhline(bound, color="k", ls="--", lw=0.8)
    axes[2].plot(t, series["margin"], label="Zddot_d + g")
    axes[2].axhline(0.0, color="k", ls="--", lw=0.8, label="free fall")
    if violation is not None:     # where the report says the reference first fails
        for ax in axes:
            ax.axvline(violation.time, color="crimson", lw=1.5, label=f"first violation, t = {violation.time:.4f} s")
        axes[0].annotate(violation.message(), (violation.time, 1.0), xycoords=("data", "axes fraction"),
                         xytext=(4, -14), textcoords="offset points", color="crimson", fontsize=8)
    for ax, ylabel in zip(axes, ("feedforward thrust [N]", "theta_ref [rad]", "free-fall margin [m/s²]",
                                "thrust rate [N/s]")):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.4)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    figure.suptitle(f"planquad check: {label(scenario.name)}")
    figure.tight_layout()
    with written_atomically(path) as partial:
        figure.savefig(partial, format="png")
    return figure
