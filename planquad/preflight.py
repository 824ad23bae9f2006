"""`planquad check`: is a reference flyable, and by what margin, before any simulation.

For the reference and the *nominal* model (what the feedforward is computed with)
on the run's half-step grid, streamed in blocks: the extremes of each rotor's
feedforward thrust, of theta_ref, thetadot_ref and of the thrust rate, the free-fall
margin min(Zddot_d + g), the reference's smoothness order, each with its time; and
a verdict. The rotor limits are the plant's (`plant.actuator.thrust_min/max`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planquad.controller import thrust_from_input
from planquad.inversion import Violation, first_violation, reference_from_flat

BLOCK = 20_000
PLOT_POINTS = 2000
NEEDED_SMOOTHNESS = 4     # the feedforward u2 needs X_d, Z_d up to their 4th derivative


@dataclasses.dataclass
class Extreme:
    """Running min and max of one quantity over time, with where they are reached."""

    name: str
    unit: str
    low: float = math.inf
    t_low: float = math.nan
    high: float = -math.inf
    t_high: float = math.nan

    def update(self, t: np.ndarray, values: np.ndarray) -> None:
        i, j = int(np.argmin(values)), int(np.argmax(values))
        if values[i] < self.low:
            self.low, self.t_low = float(values[i]), float(t[i])
        if values[j] > self.high:
            self.high, self.t_high = float(values[j]), float(t[j])


@dataclasses.dataclass(frozen=True)
class Report:
    extremes: list[Extreme]
    smoothness: float              # continuity order of the reference (inf: analytic)
    violation: Violation | None    # the first reason it is not flyable, None if flyable

    @property
    def flyable(self) -> bool:
        return self.violation is None


def _series(t: np.ndarray, flat: np.ndarray, nominal) -> dict[str, np.ndarray]:
    """The checked quantities at times t (n,) from the reference's flat (n, 2, 5), each shape (n,)."""
    with np.errstate(all="ignore"):
        x, u = reference_from_flat(flat, nominal)
        thrust = thrust_from_input(u, nominal.arm)
    return {"F1": thrust[:, 0], "F2": thrust[:, 1], "theta": x[:, 4], "thetadot": x[:, 5],
            "margin": flat[:, 1, 2] + nominal.gravity}


def _limit_violation(t, series, actuator) -> Violation | None:
    if actuator is None or not actuator.limited:
        return None
    first = None
    for r in ("F1", "F2"):
        for bad, what, bound in ((series[r] > actuator.thrust_max, "above thrust_max", actuator.thrust_max),
                                 (series[r] < actuator.thrust_min, "below thrust_min", actuator.thrust_min)):
            if bad.any():
                i = int(np.argmax(bad))
                if first is None or t[i] < first.time:
                    first = Violation(float(t[i]), f"rotor {r[1]} feedforward thrust in N ({what} = "
                                      f"{bound:g})", float(series[r][i]), singular=False)
    return first


def check(scenario) -> Report:
    """Stream the reference over [0, duration] on the half-step grid."""
    dt = scenario.timestep / 2
    n = int(round(scenario.duration / dt)) + 1
    extremes = {key: Extreme(name, unit) for key, name, unit in (
        ("F1", "rotor 1 thrust", "N"), ("F2", "rotor 2 thrust", "N"),
        ("theta", "theta_ref", "rad"), ("thetadot", "thetadot_ref", "rad/s"),
        ("F1dot", "rotor 1 thrust rate", "N/s"), ("F2dot", "rotor 2 thrust rate", "N/s"),
        ("margin", "free-fall margin Zddot_d + g", "m/s^2"))}
    violation = None
    for start in range(0, n, BLOCK):
        # One grid point beyond each end, for central differences of the thrust.
        t = np.arange(start - 1, min(start + BLOCK, n) + 1) * dt
        flat = scenario.trajectory.flat(t, 4)
        series = _series(t, flat, scenario.model)
        for r in ("F1", "F2"):
            series[r + "dot"] = np.gradient(series[r], dt)
        inner = slice(1, -1)
        for key, extreme in extremes.items():
            extreme.update(t[inner], series[key][inner])
        if violation is None:
            found = [v for v in (first_violation(t[inner], flat[inner], scenario.model),
                                 _limit_violation(t[inner], {k: v[inner] for k, v in series.items()},
                                                  scenario.actuator)) if v is not None]
            violation = min(found, key=lambda v: v.time) if found else None
    smoothness = getattr(scenario.trajectory, "smoothness", math.inf)
    if violation is None and smoothness < NEEDED_SMOOTHNESS:
        violation = Violation(0.0, "smoothness order (the feedforward needs 4)", smoothness, False)
    return Report(list(extremes.values()), smoothness, violation)


def format_report(scenario, report: Report) -> str:
    lines = [f"planquad check: {scenario.name} ({scenario.duration:g} s, nominal model m = "
             f"{scenario.model.mass:g}, g = {scenario.model.gravity:g}, J = {scenario.model.inertia:g}, "
             f"l = {scenario.model.arm:g})",
             f"  {'':30}{'min':>12}{'at t [s]':>10}{'max':>12}{'at t [s]':>10}"]
    for e in report.extremes:
        lines.append(f"  {e.name + ' [' + e.unit + ']':30}{e.low:12.5g}{e.t_low:10.4f}"
                     f"{e.high:12.5g}{e.t_high:10.4f}")
    order = "C-infinity (analytic)" if math.isinf(report.smoothness) else f"C{int(report.smoothness)}"
    lines.append(f"  smoothness: {order} (feedforward needs C4; lag compensation C5)")
    if scenario.actuator is not None and scenario.actuator.limited:
        lines.append(f"  rotor limits: [{scenario.actuator.thrust_min:g}, {scenario.actuator.thrust_max:g}] N")
    lines.append("  verdict: flyable" if report.flyable else
                 f"  verdict: NOT flyable: {report.violation.message()}")
    return "\n".join(lines)


def plot_margins(scenario, path) -> None:
    """The checked quantities over time with their limits, as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    t = np.linspace(0.0, scenario.duration, PLOT_POINTS)
    series = _series(t, scenario.trajectory.flat(t, 4), scenario.model)
    figure = Figure(figsize=(10, 9), dpi=120)
    axes = figure.subplots(4, 1, sharex=True)
    for r, color in (("F1", "tab:red"), ("F2", "tab:blue")):
        axes[0].plot(t, series[r], color=color, label=f"rotor {r[1]}")
        axes[3].plot(t, np.gradient(series[r], t), color=color, label=f"rotor {r[1]}")
    axes[0].axhline(0.0, color="k", lw=0.8, ls="--", label="0 (no pulling)")
    if scenario.actuator is not None and scenario.actuator.limited:
        axes[0].axhline(scenario.actuator.thrust_max, color="k", ls=":", label="thrust_max")
    axes[1].plot(t, np.degrees(series["theta"]), label="theta_ref")
    for bound in (-90, 90):
        axes[1].axhline(bound, color="k", ls="--", lw=0.8)
    axes[2].plot(t, series["margin"], label="Zddot_d + g")
    axes[2].axhline(0.0, color="k", ls="--", lw=0.8, label="free fall")
    for ax, label in zip(axes, ("feedforward thrust [N]", "theta_ref [deg]", "free-fall margin [m/s²]",
                                "thrust rate [N/s]")):
        ax.set_ylabel(label)
        ax.grid(alpha=0.4)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    figure.suptitle(f"planquad check: {scenario.name}")
    figure.tight_layout()
    figure.savefig(path)
