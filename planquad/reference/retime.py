"""Re-timing a reference: the same path on a slower clock, so that the rotors can fly it.

The re-timed reference is X_r(t) = X_d(s(t)), Z_r(t) = Z_d(s(t)) with a time map s(t),
ds/dt > 0: the path is kept, only the speed along it changes. Its derivatives are the chain
rule (Faà di Bruno) of the reference's derivatives and the map's, so every quantity of the
inversion (eqs. 11, 17, 20) is exact for the composed reference:

    X_r'    = X' s1
    X_r''   = X'' s1^2 + X' s2
    X_r'''  = X''' s1^3 + 3 X'' s1 s2 + X' s3
    X_r'''' = X'''' s1^4 + 6 X''' s1^2 s2 + X'' (3 s2^2 + 4 s1 s3) + X' s4
    X_r^(5) = X^(5) s1^5 + 10 X'''' s1^3 s2 + X''' (15 s1 s2^2 + 10 s1^2 s3)
              + X'' (10 s2 s3 + 5 s1 s4) + X' s5          (sk = d^k s / dt^k)

A TimeMap is either uniform (one rate: s = r t, the reference slowed by k = 1/r: the
thrust's deviation from hover scales with 1/k^2, the torque with 1/k^4) or a rate
ds/dt = sum_j c_j B_j(t), a clamped B-spline of degree 5 on uniform knots over
[0, duration] whose coefficients c_j are all > 0, hence ds/dt > 0 everywhere (the convex
hull of the B-splines) and s of class C^5 (the feedforward needs C^4, lag compensation C^5).

`retime_uniform` finds the smallest slow-down k such that the nominal feedforward keeps the
rotor thrusts (eq. 6) inside the plant's limits with a margin; `retime_varying` starts from
it and lets scipy's SLSQP shorten the duration while reshaping ds/dt, every candidate judged
by the real inversion; both results are verified on the run's half-step grid (the grid
`planquad check` uses) before they are returned. The margin is a fraction of the rotor
range (thrust_max - thrust_min; without thrust_max, of the hover thrust m g / 2 per rotor,
and only thrust_min bounds), kept from each limit; the free-fall margin Zddot + g is held
above the same fraction of g. docs/trajectories.md, "Re-timing".
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from planquad.errors import InfeasibleReference
from planquad.reference.inversion import reference_from_flat
from planquad.reference.protocol import MAX_ORDER, check_order
from planquad.vehicle.mixer import thrust_from_input
from planquad.vehicle.params import Actuator, Vehicle

DEGREE = 5               # of ds/dt: s is C^5
MAX_SLOWDOWN = 1000.0    # the slowest uniform re-timing searched
_P = np.polynomial.polynomial


@functools.lru_cache(maxsize=16)
def _basis_pieces(intervals: int) -> np.ndarray:
    """The clamped uniform B-splines of degree DEGREE on [0, 1] with `intervals` intervals, as
    polynomials in each interval's local tau in [0, 1] (Cox-de Boor on polynomials).

    Shape (intervals, DEGREE + 1, DEGREE + 1): [interval i, basis function i + j, power]."""
    d, n = DEGREE, intervals
    knots = np.concatenate([np.zeros(d), np.arange(n + 1) / n, np.ones(d)])
    out = np.zeros((n, d + 1, d + 1))
    for i in range(n):
        a, b = knots[d + i], knots[d + i + 1]
        u = np.array([a, b - a])                     # u = a + (b - a) tau
        basis = {d + i: np.array([1.0])}
        for p in range(1, d + 1):
            grown = {}
            for j in range(d + i - p, d + i + 1):
                term = np.zeros(1)
                if knots[j + p] > knots[j] and j in basis:
                    term = _P.polyadd(term, _P.polymul(_P.polysub(u, [knots[j]]), basis[j])
                                      / (knots[j + p] - knots[j]))
                if knots[j + p + 1] > knots[j + 1] and j + 1 in basis:
                    term = _P.polyadd(term, _P.polymul(_P.polysub([knots[j + p + 1]], u), basis[j + 1])
                                      / (knots[j + p + 1] - knots[j + 1]))
                grown[j] = term
            basis = grown
        for j in range(d + 1):
            poly = basis[i + j]
            out[i, j, :len(poly)] = poly
    out.flags.writeable = False          # cached: shared by every map of this many intervals
    return out


@dataclasses.dataclass(frozen=True)
class TimeMap:
    """s(t): the reference's time at the re-timed time t, over [0, duration] (s).

    rates: one number r (s = r t), or at least DEGREE + 1 B-spline coefficients of ds/dt
    (degree DEGREE, uniform clamped knots on [0, duration]), each > 0. Outside [0, duration]
    the end pieces' polynomials go on (the check samples one half step beyond each end)."""

    duration: float
    rates: tuple[float, ...]
    _table: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        rates = tuple(float(r) for r in self.rates)
        object.__setattr__(self, "rates", rates)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration: expected a number > 0, got {self.duration!r}")
        if not all(math.isfinite(r) and r > 0 for r in rates):
            raise ValueError("rates: expected numbers > 0 (ds/dt > 0: the path is never flown backwards)")
        if len(rates) != 1 and len(rates) < DEGREE + 1:
            raise ValueError(f"rates: expected 1 (uniform) or at least {DEGREE + 1} B-spline coefficients, "
                             f"got {len(rates)}")
        if len(rates) > 1:
            with np.errstate(over="ignore", invalid="ignore"):
                try:
                    table = self._derivative_table()
                except OverflowError:      # h**k of a float past 1e308 (a duration of 1e308 s)
                    table = np.array([np.inf])
            if not np.isfinite(table).all():
                raise ValueError(f"duration: {self.duration!r} s with {len(rates)} rates: the time map's "
                                 f"polynomials leave the floats; expected a duration a run can fly")
        else:
            table = None
        object.__setattr__(self, "_table", table)

    @property
    def intervals(self) -> int:
        return len(self.rates) - DEGREE

    @property
    def smoothness(self) -> float:
        return math.inf if len(self.rates) == 1 else float(DEGREE)

    def _derivative_table(self) -> np.ndarray:
        """Local-tau coefficients of d^k s / dt^k, k = 0..MAX_ORDER, on each interval.

        Shape (DEGREE + 2, intervals, MAX_ORDER + 1): [power, interval, k]."""
        n, h = self.intervals, self.duration / self.intervals
        c = np.asarray(self.rates)
        windows = c[np.arange(n)[:, None] + np.arange(DEGREE + 1)]          # (n, DEGREE + 1)
        rate = (windows[:, :, None] * _basis_pieces(n)).sum(axis=1)         # ds/dt on each interval
        width = DEGREE + 2
        s = np.zeros((n, width))
        s[:, 1:] = h * rate / np.arange(1, width)       # s = start + h * integral of ds/dt dtau
        s[1:, 0] = np.cumsum(s[:-1].sum(axis=1))        # each interval starts where the last ended
        table = np.zeros((width, n, MAX_ORDER + 1))
        power = np.arange(width)
        for k in range(MAX_ORDER + 1):
            falling = np.array([math.perm(int(j), k) for j in power[k:]], dtype=float)
            table[:width - k, :, k] = (s[:, k:] * (falling / h**k)).T
        return table

    @property
    def span(self) -> float:
        """s(duration): how much of the reference's time the map covers (s)."""
        return float(self.derivatives(np.array(self.duration), 0)[..., 0])

    def derivatives(self, t, order: int) -> np.ndarray:
        """s and its derivatives 0..order at t. Shape np.shape(t) + (order + 1,)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (order + 1,))
        if self._table is None:
            out[..., 0] = self.rates[0] * t
            if order >= 1:
                out[..., 1] = self.rates[0]
            return out
        n = self.intervals
        x = t * (n / self.duration)
        seg = np.clip(np.floor(x), 0, n - 1).astype(int)
        tau = (x - seg)[..., None]
        for power in self._table[::-1, :, :order + 1]:    # Horner in tau, as waypoints.py
            out *= tau
            out += power.take(seg, axis=0)
        return out


def compose(flat: np.ndarray, time: np.ndarray) -> np.ndarray:
    """The flat outputs of X(s(t)) from the reference's derivatives at s(t) and the map's.

    flat (..., 2, order + 1): X^(k), Z^(k) at s(t); time (..., order + 1): s, s1, s2, ...
    Shape (..., 2, order + 1)."""
    order = flat.shape[-1] - 1
    p = [flat[..., k] for k in range(order + 1)]
    s = [time[..., k][..., None] for k in range(order + 1)]
    out = np.empty_like(flat)
    out[..., 0] = p[0]
    if order >= 1:
        out[..., 1] = p[1] * s[1]
    if order >= 2:
        out[..., 2] = p[2] * (s[1] * s[1]) + p[1] * s[2]
    if order >= 3:
        out[..., 3] = p[3] * (s[1] * s[1] * s[1]) + 3.0 * p[2] * (s[1] * s[2]) + p[1] * s[3]
    if order >= 4:
        s1sq = s[1] * s[1]
        out[..., 4] = (p[4] * (s1sq * s1sq) + 6.0 * p[3] * (s1sq * s[2])
                       + p[2] * (3.0 * (s[2] * s[2]) + 4.0 * (s[1] * s[3])) + p[1] * s[4])
    if order >= 5:
        s1sq = s[1] * s[1]
        out[..., 5] = (p[5] * (s1sq * s1sq * s[1]) + 10.0 * p[4] * (s1sq * s[1] * s[2])
                       + p[3] * (15.0 * (s[1] * s[2] * s[2]) + 10.0 * (s1sq * s[3]))
                       + p[2] * (10.0 * (s[2] * s[3]) + 5.0 * (s[1] * s[4])) + p[1] * s[5])
    return out


@dataclasses.dataclass(frozen=True)
class Retimed:
    """A reference flown on a time map: flat(t) = the reference's flat outputs at s(t)."""

    reference: object          # a planquad.reference.protocol.Trajectory
    time_map: TimeMap

    @property
    def smoothness(self) -> float:
        return min(float(getattr(self.reference, "smoothness", math.inf)), self.time_map.smoothness)

    def flat(self, t, order: int = 4) -> np.ndarray:
        """Shape np.shape(t) + (2, order + 1)."""
        check_order(order)
        time = self.time_map.derivatives(t, order)
        return compose(np.asarray(self.reference.flat(time[..., 0], order), dtype=float), time)


# --- the rotor band and the margins

@dataclasses.dataclass(frozen=True)
class Band:
    """What the nominal feedforward must keep: each rotor thrust in [low, high] N, and
    Zddot + g >= lift_min. scale: what the margin is a fraction of (N)."""

    low: float
    high: float
    scale: float
    thrust_min: float
    thrust_max: float
    lift_min: float
    gravity: float

    @classmethod
    def of(cls, nominal: Vehicle, actuator: Actuator | None, margin: float) -> "Band":
        if not (math.isfinite(margin) and 0 <= margin < 0.5):
            raise ValueError(f"margin: expected a fraction of the rotor range from 0 to below 0.5, got {margin!r}")
        limited = actuator is not None and actuator.limited
        thrust_min = actuator.thrust_min if limited else 0.0     # unlimited rotors: >= 0, as the check
        thrust_max = actuator.thrust_max if limited else math.inf
        scale = thrust_max - thrust_min if limited else nominal.mass * nominal.gravity / 2
        return cls(thrust_min + margin * scale, thrust_max - margin * scale, scale, thrust_min, thrust_max,
                   margin * nominal.gravity, nominal.gravity)

    def slack(self, flat: np.ndarray, nominal: Vehicle) -> np.ndarray:
        """How far inside the band each sample is, in units of `scale` (< 0: outside), for rotor 1
        below and above, rotor 2 below and above, and the free fall (in units of g).
        flat (n, 2, 5) -> shape (5, n); non-finite values (a singular inversion) are -1e3."""
        with np.errstate(all="ignore"):
            _, u = reference_from_flat(flat, nominal)
            thrust = thrust_from_input(u, nominal.arm)
            lift = flat[:, 1, 2] + nominal.gravity
            high = (self.high - thrust) / self.scale if math.isfinite(self.high) else np.ones_like(thrust)
            out = np.stack([(thrust[:, 0] - self.low) / self.scale, high[:, 0],
                            (thrust[:, 1] - self.low) / self.scale, high[:, 1],
                            (lift - self.lift_min) / self.gravity])
        out[~np.isfinite(out)] = -1e3
        return out


@dataclasses.dataclass(frozen=True)
class Margin:
    """The worst rotor margin of a reference: min over samples and rotors of the distance to the
    nearer limit, as a fraction of the band's scale (< 0: a limit is crossed), where and what."""

    rotor: float       # fraction of the scale
    newtons: float     # the same in N
    time: float        # s, where it is reached
    thrust: float      # N, the rotor thrust there
    lift: float        # min of (Zddot + g) / g

    def __str__(self) -> str:
        return (f"{self.rotor:+.3f} of the range ({self.newtons:+.4g} N, thrust {self.thrust:.4g} N at "
                f"t = {self.time:.4f} s)")


def margin_of(trajectory, nominal: Vehicle, band: Band, t: np.ndarray) -> Margin:
    """The worst rotor margin of `trajectory` at times t (n,), with a zero margin's band."""
    flat = trajectory.flat(t, 4)
    with np.errstate(all="ignore"):
        _, u = reference_from_flat(flat, nominal)
        thrust = thrust_from_input(u, nominal.arm)
        distance = np.minimum(thrust - band.thrust_min, band.thrust_max - thrust)
    distance[~np.isfinite(distance)] = -np.inf
    i, rotor = np.unravel_index(int(np.argmin(distance)), distance.shape)
    lift = (flat[:, 1, 2] + nominal.gravity) / nominal.gravity
    return Margin(float(distance[i, rotor] / band.scale), float(distance[i, rotor]), float(t[i]),
                  float(thrust[i, rotor]), float(np.min(lift)))


def half_step_grid(duration: float, timestep: float) -> np.ndarray:
    """The grid `planquad check` samples: every half step from 0 to duration. Shape (n,)."""
    dt = timestep / 2
    return np.arange(int(round(duration / dt)) + 1) * dt


def _require_hover(nominal: Vehicle, band: Band, margin: float) -> None:
    """Slowing down tends to hover, m g / 2 per rotor: a band without it cannot be reached."""
    hover = nominal.mass * nominal.gravity / 2
    if band.low < hover < band.high:
        return
    fix = (f"raise thrust_max to above {(hover - margin * band.thrust_min) / (1 - margin):.4g} N"
           if hover >= band.high else f"lower thrust_min to below {hover - margin * band.scale:.4g} N")
    raise InfeasibleReference(
        f"no re-timing can make this reference flyable: slowed down it tends to hover, where the nominal "
        f"feedforward asks m g / 2 = {hover:.4g} N of each rotor, outside [{band.low:.4g}, {band.high:.4g}] N "
        f"(thrust limits [{band.thrust_min:g}, {band.thrust_max:g}] N less the margin {margin:g} of the "
        f"range); {fix}, lower the margin, or give model.mass and model.gravity the vehicle's own values")


@dataclasses.dataclass(frozen=True)
class Retiming:
    """A re-timed reference: its map, the run it needs and the margins it keeps."""

    kind: str              # "uniform" | "varying"
    time_map: TimeMap
    span: float            # s, the original run's duration (the reference time covered)
    duration: float        # s, the re-timed run's duration (a whole number of timesteps)
    before: Margin         # of the original reference, on the original run's grid
    after: Margin          # of the re-timed one, on the re-timed run's grid

    @property
    def ratio(self) -> float:
        """How much longer the re-timed run is (duration / span)."""
        return self.duration / self.span


def _whole_steps(duration: float, timestep: float) -> float:
    return math.ceil(duration / timestep - 1e-9) * timestep


def _verified(kind, trajectory, rates_of, duration, *, span, nominal, band, timestep, before, margin,
              longest: float = math.inf, tries: int = 24) -> Retiming | None:
    """The map `rates_of(duration)` for a whole-step duration >= `duration` (and <= `longest`)
    whose margin on the half-step grid is at least `margin`, lengthening by 0.1 %, 0.2 %, 0.4 %,
    ... at a time; None where none is found."""
    step = 1e-3
    duration = _whole_steps(duration, timestep)
    for _ in range(tries):
        if duration > longest:
            return None
        time_map = TimeMap(duration, rates_of(duration))
        grid = half_step_grid(duration, timestep)
        retimed = Retimed(trajectory, time_map)
        after = margin_of(retimed, nominal, band, grid)
        slack = band.slack(retimed.flat(grid, 4), nominal)
        if after.rotor >= margin and slack[4].min() >= 0:
            return Retiming(kind, time_map, span, duration, before, after)
        duration, step = _whole_steps(duration * (1 + step), timestep), 2 * step
    return None


def _path_samples(span: float, timestep: float, limit: int = 200_001) -> np.ndarray:
    return np.linspace(0.0, span, min(limit, int(round(span / (timestep / 2))) + 1))


def retime_uniform(trajectory, nominal: Vehicle, actuator: Actuator | None, *, span: float,
                   timestep: float, margin: float = 0.1) -> Retiming:
    """The smallest slow-down k >= 1 (s = t / k) that keeps the band with `margin`.

    span: the run's duration (s); the re-timed run lasts k span, rounded up to whole steps.
    InfeasibleReference where no k up to MAX_SLOWDOWN does."""
    band = Band.of(nominal, actuator, margin)
    before = margin_of(trajectory, nominal, band, half_step_grid(span, timestep))
    _require_hover(nominal, band, margin)
    flat = trajectory.flat(_path_samples(span, timestep), 4)
    powers = np.arange(5)

    def fits(k: float) -> bool:
        return bool(band.slack(flat * k ** -powers, nominal).min() >= 0)

    low, high = 1.0, 1.0
    if not fits(1.0):
        while not fits(high):
            low, high = high, high * 2
            if high > MAX_SLOWDOWN:
                raise InfeasibleReference(f"no uniform re-timing up to {MAX_SLOWDOWN:g}x slower keeps the rotors "
                                          f"within their limits with margin {margin:g}")
        for _ in range(60):                    # bisection to 1e-9 relative
            mid = math.sqrt(low * high)
            low, high = (low, mid) if fits(mid) else (mid, high)
            if high / low - 1 < 1e-9:
                break
    found = _verified("uniform", trajectory, lambda duration: (span / duration,), high * span, span=span,
                      nominal=nominal, band=band, timestep=timestep, before=before, margin=margin)
    if found is None:
        raise InfeasibleReference(f"the uniform re-timing {high:.6g}x found on the path's samples fails on the "
                                  f"run's grid; lower the margin")
    return found


def retime_varying(trajectory, nominal: Vehicle, actuator: Actuator | None, *, span: float, timestep: float,
                   margin: float = 0.1, intervals: int = 24, samples: int = 800,
                   start: Retiming | None = None, iterations: int = 60) -> Retiming:
    """A time-varying map: ds/dt a B-spline with `intervals` uniform intervals, shaped by SLSQP
    (scipy) to the shortest duration whose feedforward keeps the band at `samples` times,
    starting from the uniform re-timing `start` (found if None), then verified on the run's
    grid. Returns the uniform one where it does no better."""
    from scipy.optimize import minimize   # only re-timing pays for scipy's import

    uniform = start if start is not None else retime_uniform(trajectory, nominal, actuator, span=span,
                                                             timestep=timestep, margin=margin)
    # The samples are held to a slightly wider margin, so that the run's grid between them holds.
    band = Band.of(nominal, actuator, min(margin + 0.002, 0.499))
    count = intervals + DEGREE
    pieces = _basis_pieces(intervals)
    # integral over u in [0, 1] of each B-spline: ds/dt = (span / T) sum c_j B_j(t / T) covers span
    # when sum_j c_j area_j = 1.
    area = np.zeros(count)
    for i in range(intervals):
        area[i:i + DEGREE + 1] += (pieces[i] / np.arange(1, DEGREE + 2)).sum(axis=1) / intervals
    u = np.linspace(0.0, 1.0, samples)
    base = uniform.duration

    def retimed(z):
        duration = z[-1] * base
        return Retimed(trajectory, TimeMap(duration, tuple(span / duration * z[:-1]))), duration

    def slack(z):
        trajectory_z, duration = retimed(z)
        return band.slack(trajectory_z.flat(u * duration, 4), nominal).ravel()

    z0 = np.append(np.ones(count), 1.0)
    result = minimize(lambda z: z[-1], z0, jac=lambda z: np.append(np.zeros(count), 1.0), method="SLSQP",
                      bounds=[(0.02, 50.0)] * count + [(0.05, 1.0)],
                      constraints=[{"type": "eq", "fun": lambda z: area @ z[:-1] - 1.0,
                                    "jac": lambda z: np.append(area, 0.0)},
                                   {"type": "ineq", "fun": slack}],
                      options={"maxiter": iterations, "ftol": 1e-6})
    z = result.x
    # SLSQP can end outside the band (a failed line search): such an end is not used.
    if not np.all(np.isfinite(z)) or z[-1] >= 1.0 or slack(z).min() < -1e-3:
        return uniform
    shape = z[:-1] / (area @ z[:-1])          # the equality held exactly
    # Between the samples the band may be left by a little: blend towards the uniform map (a
    # convex combination keeps every coefficient > 0 and the span) until the run's grid holds it.
    # Lengthening alone is no cure: the optimum balances terms of s1..s4 that scale differently.
    for blend in (0.0, 0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75):
        mixed = (1 - blend) * shape + blend
        duration = (1 - blend) * z[-1] * base + blend * base
        found = _verified("varying", trajectory, lambda d, mixed=mixed: tuple(span / d * mixed), duration,
                          span=span, nominal=nominal, band=Band.of(nominal, actuator, margin), timestep=timestep,
                          before=uniform.before, margin=margin, longest=uniform.duration, tries=4)
        if found is not None and found.duration < uniform.duration:
            return found
    return uniform
