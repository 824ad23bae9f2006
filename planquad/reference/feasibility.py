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

from planquad.reference.coarse_check import check_coarse, node_stride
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
    with np.errstate(all="ignore"):
        x, u = _reference(flat, vehicle, inversion)
    return _first_violation_of(t, flat, x, u, vehicle, singular_only=singular_only, inversion=inversion)


def _first_violation_of(t, flat, x, u, vehicle: Vehicle, *, singular_only: bool = False,
                        inversion=None, thrust=None) -> Violation | None:
    """first_violation for the inversion's (x, u) of `flat` already computed (the check has them)."""
    lift = flat[..., 1, 2] + vehicle.gravity
    ok = ~(lift <= 0)
    with np.errstate(all="ignore"):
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
            rotor = thrust_from_input(u, vehicle.arm) if thrust is None else thrust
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
    # The period (s) when only the first period was evaluated and the rest proven to repeat it
    # (periodic_proof); the extremes are then the first period's. None: every grid point evaluated.
    period: float | None = None
    # How many grid points were evaluated (the half-step grid has round(duration / dt) + 1, and
    # the coarse check, planquad.reference.coarse_check, also evaluates some just outside it).
    evaluated: int | None = None

    @property
    def flyable(self) -> bool:
        return self.violation is None


def margin_series(t: np.ndarray, flat: np.ndarray, nominal: Vehicle, *,
                  inversion=None) -> dict[str, np.ndarray]:
    """The checked quantities at times t (n,) from the reference's flat (n, 2, 5) (with
    `inversion`, the drag-aware feedforward's, (n, 2, inversion.order + 1)), each shape (n,)."""
    return _series(flat, nominal, inversion)[0]


def _series(flat, nominal: Vehicle, inversion):
    """(margin_series, x, u, thrust): the inversion evaluated once for both the series and the violations."""
    with np.errstate(all="ignore"):
        x, u = _reference(flat, nominal, inversion)
        thrust = thrust_from_input(u, nominal.arm)
    series = {"F1": thrust[:, 0], "F2": thrust[:, 1], "theta": x[:, 4], "thetadot": x[:, 5],
              "margin": flat[:, 1, 2] + nominal.gravity}
    return series, x, u, thrust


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
          actuator=None, inversion=None, verdict_only: bool = False) -> Report:
    """Stream the reference over [0, duration] on the half-step grid of `timestep`.

    nominal: the model the feedforward is computed with; actuator: the plant's rotors
    (a planquad.vehicle.params.Actuator, or None), whose thrust limits are checked;
    inversion: the drag-aware feedforward's (planquad.reference.inversion_drag), None: the paper's.

    A periodic reference (`repeats_every`, planquad.reference.shapes) flown for at least two
    periods is evaluated over its first period only when `periodic_proof` shows that no later
    grid point can violate a bound; otherwise the check goes on over the whole grid, as for
    any other reference, so it finds the same first violation either way. A reference with a
    `time_scale()` not flown that long is evaluated on a coarse grid refined where a bound or an
    extreme can lie between its points (planquad.reference.coarse_check): the same report.
    verdict_only: the coarse grid is refined for the bounds alone (`planquad run`'s pre-flight
    refusal): the same violation, but the extremes are then those of the points evaluated.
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
    period = _checkable_period(trajectory, inversion, duration, dt)
    first_period = n if period is None else min(n, int(math.ceil(period / dt)) + 1)
    jerk = Extreme("Zdddot_d", "m/s^3")       # the free-fall margin's rate, for the periodic proof
    stride = node_stride(trajectory, inversion, dt) if first_period == n else None
    violation = False
    if stride is not None:        # the coarse grid, refined where a bound or extreme can be reached
        def first_violation(t, flat, x, u, thrust, series):
            found = [v for v in (_first_violation_of(t, flat, x, u, nominal, thrust=thrust),
                                 _limit_violation(t, series, actuator)) if v is not None]
            return min(found, key=lambda v: v.time) if found else None

        violation, evaluated = check_coarse(
            trajectory, actuator, dt, n, stride, extremes, evaluate=lambda flat: _series(flat, nominal, None),
            first_violation=first_violation, exact_extremes=not verdict_only)
    if violation is False:        # every grid point (or the first period)
        extremes = {key: Extreme(e.name, e.unit) for key, e in extremes.items()}
        violation = _stream(trajectory, nominal, actuator, inversion, order, dt, 0, first_period,
                            extremes, jerk)
        evaluated = first_period
    proven = None
    if first_period < n:
        if violation is None and periodic_proof(extremes, jerk, actuator, dt=dt, duration=duration):
            proven = period
        else:
            violation = _stream(trajectory, nominal, actuator, inversion, order, dt, first_period, n,
                                extremes, jerk, violation)
            evaluated = n
    smoothness = getattr(trajectory, "smoothness", math.inf)
    if violation is None and smoothness < needed:
        violation = Violation(0.0, f"smoothness order (the {'drag-aware ' * (inversion is not None)}"
                                   f"feedforward needs {needed})", smoothness, False)
    return Report(list(extremes.values()), smoothness, violation, proven, evaluated)


def _stream(trajectory, nominal, actuator, inversion, order, dt, begin, end, extremes, jerk,
            violation=None) -> Violation | None:
    """Grid points begin..end-1 in blocks of BLOCK: the extremes updated, the first violation
    (the one given if already found)."""
    for start in range(begin, end, BLOCK):
        # One grid point beyond each end, for central differences of the thrust.
        t = np.arange(start - 1, min(start + BLOCK, end) + 1) * dt
        flat = trajectory.flat(t, order)
        series, x, u, thrust = _series(flat, nominal, inversion)
        for r in ("F1", "F2"):
            series[r + "dot"] = np.gradient(series[r], dt)
        inner = slice(1, -1)
        for key, extreme in extremes.items():
            extreme.update(t[inner], series[key][inner])
        jerk.update(t[inner], flat[inner, 1, 3])
        if violation is None:
            found = [v for v in (_first_violation_of(t[inner], flat[inner], x[inner], u[inner], nominal,
                                                     inversion=inversion, thrust=thrust[inner]),
                                 _limit_violation(t[inner], {k: v[inner] for k, v in series.items()},
                                                  actuator)) if v is not None]
            violation = min(found, key=lambda v: v.time) if found else None
    return violation


# A period is checked alone only when its grid resolves it this finely: the proof's rates are
# sampled ones, within a fraction (about pi/PERIOD_POINTS) of the true bounds at that resolution.
PERIOD_POINTS = 1000
RATE_SAFETY = 2.0        # the sampled rates' bound is doubled in the proof


def _checkable_period(trajectory, inversion, duration: float, dt: float) -> float | None:
    """The reference's period when the periodic shortcut applies (the paper's inversion, at
    least two periods flown, each resolved by PERIOD_POINTS grid points), else None."""
    repeats = getattr(trajectory, "repeats_every", None)
    period = repeats() if inversion is None and callable(repeats) else None
    if period is None or not (math.isfinite(period) and period >= PERIOD_POINTS * dt
                              and duration >= 2 * period):
        return None
    return float(period)


def periodic_proof(extremes: dict[str, Extreme], jerk: Extreme, actuator, *, dt: float,
                   duration: float) -> bool:
    """Whether no grid point after the first period can violate a bound, from the first's.

    Every later grid time's phase lies within dt/2 of a first-period grid point (their grid
    covers [0, period] at spacing dt), up to the phase's rounding at the run's end (a few ulps of
    `duration`). A checked quantity q then differs from its value there by at most
    max|dq/dt| (dt/2 + rounding): each bound must hold with RATE_SAFETY times that to spare,
    with the rates the first period's sampled ones (the thrust's central differences, thetadot,
    Zdddot_d). A reference that passes closer to a bound is checked at every grid point.
    """
    reach = dt / 2 + 8 * np.finfo(float).eps * duration

    def slack(rate: Extreme) -> float:
        rates = (abs(rate.low), abs(rate.high))
        return RATE_SAFETY * max(rates) * reach if all(map(math.isfinite, rates)) else math.inf

    margin, theta = extremes["margin"], extremes["theta"]
    holds = [margin.low - slack(jerk) > 0,
             math.degrees(max(abs(theta.low), abs(theta.high)) + slack(extremes["thetadot"])) < 90]
    limited = actuator is not None and actuator.limited
    for r in ("F1", "F2"):
        thrust, room = extremes[r], slack(extremes[r + "dot"])
        holds.append(thrust.low - room >= (actuator.thrust_min if limited else 0.0))
        if limited:
            holds.append(thrust.high + room <= actuator.thrust_max)
    return all(holds)
