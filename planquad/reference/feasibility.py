"""Is a reference flyable, and by what margin, before any simulation (`planquad check`).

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

from planquad.reference.inversion import reference_from_flat
from planquad.vehicle.mixer import thrust_from_input
from planquad.vehicle.params import Vehicle

BLOCK = 20_000
NEEDED_SMOOTHNESS = 4     # the feedforward u2 needs X_d, Z_d up to their 4th derivative


@dataclasses.dataclass(frozen=True)
class Violation:
    """The first time a reference is not flyable, what fails and by how much.

    `singular`: the inversion itself breaks down there (free fall, |theta| = 90 deg,
    non-finite values), as opposed to a merely unphysical (negative) rotor thrust.
    """

    time: float
    what: str
    value: float
    singular: bool = True

    def message(self) -> str:
        return f"reference not flyable at t = {self.time:.4f} s: {self.what} = {self.value:.6g}"


def _reference(flat: np.ndarray, vehicle: Vehicle, inversion):
    """(x_ref, u_ff) of the paper's inversion, or of `inversion` (a DragAwareInversion)."""
    return reference_from_flat(flat[..., :5], vehicle) if inversion is None else inversion.reference(flat)


def first_violation(t: np.ndarray, flat: np.ndarray, vehicle: Vehicle, *,
                    singular_only: bool = False, inversion=None) -> Violation | None:
    """The earliest of: free fall (Zddot_d + g <= 0), |theta_ref| >= 90 deg, a rotor thrust < 0.

    t shape (n,), flat shape (n, 2, 5) (with `inversion`, the drag-aware feedforward's, (n, 2,
    inversion.order + 1): its thrusts, and where its rotor-drag fixed point fails to converge).
    Thrusts use eq. (6) with the vehicle's arm. `singular_only` leaves the thrust sign out.
    """
    lift = flat[..., 1, 2] + vehicle.gravity
    ok = ~(lift <= 0)
    with np.errstate(all="ignore"):
        x, u = _reference(flat, vehicle, inversion)
        theta_deg = np.degrees(x[:, 4])
        checks = [("Zddot_d + g (free fall needs > 0)", lift <= 0, lift, True),
                  ("|theta_ref| in deg (must stay < 90)", ok & (np.abs(theta_deg) >= 90),
                   np.abs(theta_deg), True)]
        if inversion is not None:
            from planquad.reference.inversion_drag import CONVERGED

            change = inversion.convergence(flat)
            checks.append((f"rotor-drag fixed point's relative change (the drag-aware feedforward needs "
                           f"<= {CONVERGED:g}; the drag is too strong for it)", ok & (change > CONVERGED),
                           change, True))
        checks.append(("non-finite reference" + (" (drag-aware: a rotor thrust < 0 there leaves its speed "
                                                 "sqrt(F/k_T) undefined)") * (inversion is not None),
                       ~np.isfinite(x).all(axis=1) | ~np.isfinite(u).all(axis=1), np.zeros(len(t)), True))
        if not singular_only:
            rotor = thrust_from_input(u, vehicle.arm)
            checks += [(f"rotor {r + 1} feedforward thrust in N (must be >= 0)", ok & (rotor[:, r] < 0),
                        rotor[:, r], False) for r in (0, 1)]
    first = None
    for what, mask, value, singular in checks:
        if mask.any():
            i = int(np.argmax(mask))
            if first is None or t[i] < first.time:
                first = Violation(float(t[i]), what, float(value[i]), singular)
    return first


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


def margin_series(t: np.ndarray, flat: np.ndarray, nominal: Vehicle, *,
                  inversion=None) -> dict[str, np.ndarray]:
    """The checked quantities at times t (n,) from the reference's flat (n, 2, 5) (with
    `inversion`, the drag-aware feedforward's, (n, 2, inversion.order + 1)), each shape (n,)."""
    with np.errstate(all="ignore"):
        x, u = _reference(flat, nominal, inversion)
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


def check(trajectory, nominal: Vehicle, *, duration: float, timestep: float,
          actuator=None, inversion=None) -> Report:
    """Stream the reference over [0, duration] on the half-step grid of `timestep`.

    nominal: the model the feedforward is computed with; actuator: the plant's rotors
    (a planquad.vehicle.params.Actuator, or None), whose thrust limits are checked;
    inversion: the drag-aware feedforward's (planquad.reference.inversion_drag), None: the paper's.
    """
    order = 4 if inversion is None else inversion.order
    needed = NEEDED_SMOOTHNESS if inversion is None else inversion.order
    dt = timestep / 2
    n = int(round(duration / dt)) + 1
    extremes = {key: Extreme(name, unit) for key, name, unit in (
        ("F1", "rotor 1 thrust", "N"), ("F2", "rotor 2 thrust", "N"),
        ("theta", "theta_ref", "rad"), ("thetadot", "thetadot_ref", "rad/s"),
        ("F1dot", "rotor 1 thrust rate", "N/s"), ("F2dot", "rotor 2 thrust rate", "N/s"),
        ("margin", "free-fall margin Zddot_d + g", "m/s^2"))}
    violation = None
    for start in range(0, n, BLOCK):
        # One grid point beyond each end, for central differences of the thrust.
        t = np.arange(start - 1, min(start + BLOCK, n) + 1) * dt
        flat = trajectory.flat(t, order)
        series = margin_series(t, flat, nominal, inversion=inversion)
        for r in ("F1", "F2"):
            series[r + "dot"] = np.gradient(series[r], dt)
        inner = slice(1, -1)
        for key, extreme in extremes.items():
            extreme.update(t[inner], series[key][inner])
        if violation is None:
            found = [v for v in (first_violation(t[inner], flat[inner], nominal, inversion=inversion),
                                 _limit_violation(t[inner], {k: v[inner] for k, v in series.items()},
                                                  actuator)) if v is not None]
            violation = min(found, key=lambda v: v.time) if found else None
    smoothness = getattr(trajectory, "smoothness", math.inf)
    if violation is None and smoothness < needed:
        violation = Violation(0.0, f"smoothness order (the {'drag-aware ' * (inversion is not None)}"
                                   f"feedforward needs {needed})", smoothness, False)
    return Report(list(extremes.values()), smoothness, violation)
