"""Dryden turbulence in the vehicle's vertical plane (MIL-F-8785C §3.7, MIL-HDBK-1797 App. A).

Two gust components, both in the world frame: u along +X (horizontal, the direction of
the mean wind) and w along +Z (up). Each is a stationary Gaussian process with the
Dryden spectrum of the low-altitude model (intensities and scale lengths from the
height, in feet, and the wind speed at 20 ft), seen by the vehicle as the frozen field
carried past it at `airspeed` (Taylor's hypothesis). `Dryden` is a force disturbance:
`at(t)` gives drag * gust velocity, [F_X, F_Z] in N, like the forces in
planquad.sim.disturbances.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import threading

import numpy as np

FOOT = 0.3048                    # m
KNOT = 1852.0 / 3600.0           # m/s
W20 = {"light": 15.0, "moderate": 30.0, "severe": 45.0}   # knots, wind speed at 20 ft
LOW_ALTITUDE_FT = (10.0, 1000.0)  # the low-altitude model's range of validity
MIN_SAMPLE_TIME = 1e-4           # s
MAX_POINTS = 10_000_000          # grid points the cache may hold: 160 MB of [u, w]
CHUNK = 4096                     # grid points generated at a time, on fixed boundaries
SNAP = 1e-9                      # in samples: a time this close to a grid point is on it
FILTER_STEP = (1e-8, 100.0)      # airspeed * sample_time / scale length: the filters' range (measured)


@dataclasses.dataclass(frozen=True)
class Dryden:
    """Dryden turbulence [u, w] (m/s) and the drag force it applies [F_X, F_Z] (N).

    Low-altitude model, h the altitude in feet clamped to 10 ft .. 1000 ft (the model's
    range: below 10 ft the 10 ft values, above 1000 ft the 1000 ft values):
    L_w = h, L_u = h / (0.177 + 0.000823 h)^1.2, σ_w = 0.1 W20,
    σ_u = σ_w / (0.177 + 0.000823 h)^0.4, W20 = 15, 30, 45 kn for light, moderate, severe.
    `intensity` (σ_u, σ_w) and `scale_lengths` (L_u, L_w), in SI, override these.

    The series is generated on the grid k·sample_time by the exact discretisation of
    each component's shaping filter, started in its stationary distribution and driven
    by counter-based (Philox) normal draws, so it depends on the seed only, never on
    which times are asked or in what order. Between grid points it is interpolated
    linearly, which low-passes it above about 1/(2·sample_time) Hz.
    """

    severity: str | None = "light"
    intensity: tuple[float, float] | None = None        # (σ_u, σ_w) m/s
    altitude: float = 10.0                              # m above ground
    scale_lengths: tuple[float, float] | None = None    # (L_u, L_w) m
    airspeed: float = 5.0                               # m/s, carries the frozen field past
    drag: tuple[float, float] = (0.1, 0.1)              # N per m/s, on X and Z
    seed: int = 0
    sample_time: float = 0.002                          # s
    _series: _Series | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self):
        _check(self)
        object.__setattr__(self, "_series", _Series(self))

    # Pickle (and copy) the parameters only: the cache can be large, and it holds a lock.
    def __getstate__(self):
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}

    def __setstate__(self, state):
        for name, value in state.items():
            object.__setattr__(self, name, value)
        self.__post_init__()

    def intensities(self) -> tuple[float, float]:
        """(σ_u, σ_w) in m/s."""
        if self.intensity is not None:
            return float(self.intensity[0]), float(self.intensity[1])
        h = self._height_ft()
        sigma_w = 0.1 * W20[self.severity] * KNOT
        return sigma_w / (0.177 + 0.000823 * h) ** 0.4, sigma_w

    def scales(self) -> tuple[float, float]:
        """(L_u, L_w) in m."""
        if self.scale_lengths is not None:
            return float(self.scale_lengths[0]), float(self.scale_lengths[1])
        h = self._height_ft()
        return h / (0.177 + 0.000823 * h) ** 1.2 * FOOT, h * FOOT

    def psd(self, f: np.ndarray) -> np.ndarray:
        """One-sided PSD per Hz of [u, w] at frequencies f (n,) Hz, (m/s)²/Hz. Shape (n, 2).

        Φ_f(f) = 2π Φ_ω(2π f), Φ_ω the one-sided spectra per rad/s of MIL-F-8785C:
        Φ_u = σ_u² (2 L_u / (π V)) / (1 + (L_u ω / V)²),
        Φ_w = σ_w² (L_w / (π V)) (1 + 3 (L_w ω / V)²) / (1 + (L_w ω / V)²)².
        (MIL-HDBK-1797 writes Φ_w with 2 L_w = h: the same spectrum.) Even in f.
        """
        omega = 2 * math.pi * np.asarray(f, dtype=float)
        (su, sw), (lu, lw), v = self.intensities(), self.scales(), self.airspeed
        xu, xw = (lu * omega / v) ** 2, (lw * omega / v) ** 2
        phi_u = su**2 * (2 * lu / (math.pi * v)) / (1 + xu)
        phi_w = sw**2 * (lw / (math.pi * v)) * (1 + 3 * xw) / (1 + xw) ** 2
        return 2 * math.pi * np.stack([phi_u, phi_w], axis=-1)

    def grid(self, n: int) -> np.ndarray:
        """The generated series [u, w] (m/s) at k·sample_time, k = 0 .. n−1. Shape (n, 2)."""
        if n < 0:
            raise ValueError(f"Dryden: n must be >= 0, got {n!r}")
        return self._series.values(int(n))[:n].copy()

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Gust velocity [u, w] in m/s at times t (n,) ≥ 0 s. Shape (n, 2)."""
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"Dryden: t must be one-dimensional (n,), got shape {t.shape}")
        if len(t) == 0:
            return np.zeros((0, 2))
        if not np.all(np.isfinite(t)) or t.min() < 0:
            raise ValueError("Dryden: t must be finite and >= 0")
        s = t / self.sample_time
        near = np.rint(s)
        s = np.where(np.abs(s - near) <= SNAP, near, s)   # a grid time is its grid point
        k = np.floor(s).astype(np.int64)
        frac = s - k
        upper = k + (frac > 0)   # on a grid point the next one is not needed
        v = self._series.values(int(upper.max()) + 1)
        lo = v[k]
        return lo + frac[:, None] * (v[upper] - lo)

    def air(self, t: np.ndarray) -> np.ndarray:
        """The air's motion [u, w, 0] at times t (n,): a wind source of `wind: turbulence:`
        (planquad.sim.air), whose third column is the rotational gust q_g (none here). Shape (n, 3)."""
        v = self.velocity(t)
        return np.concatenate((v, np.zeros((len(v), 1))), axis=1)

    def at(self, t: np.ndarray) -> np.ndarray:
        """Force [F_X, F_Z] in N at times t (n,): drag * gust velocity. Shape (n, 2)."""
        return self.velocity(t) * np.asarray(self.drag, dtype=float)

    def _height_ft(self) -> float:
        return min(max(self.altitude / FOOT, LOW_ALTITUDE_FT[0]), LOW_ALTITUDE_FT[1])


def _check(d: Dryden) -> None:
    def pair(name, value, positive):
        ok = (isinstance(value, (tuple, list)) and len(value) == 2
              and all(isinstance(x, numbers.Real) and math.isfinite(x) for x in value)
              and all((x > 0) if positive else (x >= 0) for x in value))
        if not ok:
            raise ValueError(f"Dryden: {name} must be two finite numbers {'> 0' if positive else '>= 0'}, "
                             f"got {value!r}")

    def positive(name, value):
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise ValueError(f"Dryden: {name} must be a finite number > 0, got {value!r}")

    if d.intensity is None and d.severity is None:
        raise ValueError("Dryden: severity must be one of light, moderate, severe when intensity is not given")
    if d.severity is not None and d.severity not in W20:
        raise ValueError(f"Dryden: severity must be one of light, moderate, severe, got {d.severity!r}")
    if d.intensity is not None:
        pair("intensity", d.intensity, positive=False)
    if d.scale_lengths is not None:
        pair("scale_lengths", d.scale_lengths, positive=True)
    pair("drag", d.drag, positive=False)
    positive("altitude", d.altitude)
    positive("airspeed", d.airspeed)
    positive("sample_time", d.sample_time)
    if d.sample_time < MIN_SAMPLE_TIME:
        raise ValueError(f"Dryden: sample_time must be >= {MIN_SAMPLE_TIME} s (the cache's memory), "
                         f"got {d.sample_time!r}")
    if isinstance(d.seed, bool) or not isinstance(d.seed, numbers.Integral) or not 0 <= d.seed < 2**128:
        raise ValueError(f"Dryden: seed must be an integer in 0 .. 2**128 - 1, got {d.seed!r}")
    for name, scale in zip(("u", "w"), d.scales()):
        # The shaping filter's pole times the sample time: outside this range its exact
        # discretisation over- or underflows (e^{a dt}) or its covariance is singular.
        step = d.airspeed * d.sample_time / scale
        if not FILTER_STEP[0] <= step <= FILTER_STEP[1]:
            raise ValueError(f"Dryden: airspeed x sample_time / L_{name} = {step:.3g} "
                             f"({d.airspeed:g} m/s x {d.sample_time:g} s / {scale:.4g} m), expected "
                             f"{FILTER_STEP[0]:g} .. {FILTER_STEP[1]:g}: the field moves too "
                             f"{'far' if step > FILTER_STEP[1] else 'little'} per sample for its filter; "
                             f"change airspeed, sample_time or scale_lengths")


@dataclasses.dataclass(frozen=True)
class _Filter:
    """One unit-variance component, exactly discretised: x_k = Φ x_{k−1} + Q½ z_k, y_k = C x_k.

    Realised for speed as y = [Σ_j C M_j e_{k−j}] / det(I − Φ q⁻¹) (lfilter), e_k the
    state innovation (Q½ z_k, or P½ z_0 at k = 0): the same recursion, from x_{−1} = 0.
    """

    step_factor: np.ndarray    # (m, m) Cholesky factor of the one-step process noise
    start_factor: np.ndarray   # (m, m) Cholesky factor of the stationary covariance
    taps: np.ndarray           # (m, m) row j: C M_j, M_j of adj(I − Φ q⁻¹) = Σ_j M_j q⁻ʲ
    den: np.ndarray            # (m + 1,) det(I − Φ q⁻¹) in powers of q⁻¹
    transition: np.ndarray     # (m, m) Φ = expm(A dt), kept for checks
    output: np.ndarray         # (m,) C

    @staticmethod
    def exact(a: np.ndarray, b: np.ndarray, c: np.ndarray, dt: float) -> _Filter:
        """Discretise dx = A x dt + B dW (W a standard Wiener process), y = C x, on step dt."""
        import scipy.linalg      # here, not at import: `planquad run` starts without scipy

        m = len(a)
        # Van Loan: expm([[−A, BBᵀ], [0, Aᵀ]] dt) = [[·, Φ⁻¹Q], [0, Φᵀ]].
        vl = np.zeros((2 * m, 2 * m))
        vl[:m, :m], vl[:m, m:], vl[m:, m:] = -a, b @ b.T, a.T
        e = scipy.linalg.expm(vl * dt)
        phi = e[m:, m:].T
        q = phi @ e[:m, m:]
        q = (q + q.T) / 2
        p = scipy.linalg.solve_discrete_lyapunov(phi, q)
        p = (p + p.T) / 2
        # Faddeev–LeVerrier: det(zI − Φ) = Σ c_j z^(m−j), adj(zI − Φ) = Σ M_j z^(m−1−j).
        den, ms, mj = [1.0], [], np.eye(m)
        for j in range(1, m + 1):
            ms.append(mj)
            am = phi @ mj
            den.append(-np.trace(am) / j)
            mj = am + den[-1] * np.eye(m)
        return _Filter(_sqrt(q), _sqrt(p), np.array([c @ mj_ for mj_ in ms]), np.array(den), phi, c)


def _sqrt(q: np.ndarray) -> np.ndarray:
    """A factor L of the covariance q, L Lᵀ = q: Cholesky, or symmetric if q is (near) singular."""
    try:
        return np.linalg.cholesky(q)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(q)
        return v * np.sqrt(np.clip(w, 0, None))


def _shaping(d: Dryden) -> tuple[_Filter, _Filter]:
    """The unit-variance shaping filters of u (first order) and w (second order)."""
    (lu, lw), v, dt = d.scales(), d.airspeed, d.sample_time
    # u: dx = −(V/L) x dt + √(2V/L) dW has variance 1 and the one-sided spectrum
    # |H|²/π = (2L/(πV)) / (1 + (Lω/V)²).
    au = v / lu
    fu = _Filter.exact(np.array([[-au]]), np.array([[math.sqrt(2 * au)]]), np.array([1.0]), dt)
    # w: H(s) = √(L/V) (1 + √3 (L/V) s) / (1 + (L/V) s)², |H|²/π the Dryden Φ_w with σ = 1;
    # controllable canonical form in a = V/L.
    aw = v / lw
    fw = _Filter.exact(np.array([[0.0, 1.0], [-aw * aw, -2 * aw]]), np.array([[0.0], [1.0]]),
                       math.sqrt(lw / v) * np.array([aw * aw, math.sqrt(3) * aw]), dt)
    return fu, fw


def _normals(seed: int, first: int, n: int) -> np.ndarray:
    """Standard normal draws for grid points first .. first+n−1. Shape (n, 4).

    One Philox counter step per grid point (4 raw words = 2 Box-Muller pairs, both the
    cosine and the sine), so draw k depends on the seed and k only.
    """
    bits = np.random.Philox(key=seed)
    bits.advance(first)
    raw = bits.random_raw(4 * n).reshape(n, 2, 2)
    u = ((raw >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53   # in (0, 1)
    r, theta = np.sqrt(-2 * np.log(u[..., 0])), 2 * math.pi * u[..., 1]
    return np.concatenate([r * np.cos(theta), r * np.sin(theta)], axis=1)


class _Series:
    """The grid series of one Dryden, generated from index 0 in order and kept.

    It grows in chunks of CHUNK points on fixed boundaries, so every value is computed
    by the same operations whatever the calls that made it grow: bit-identical.
    """

    def __init__(self, d: Dryden):
        self.seed, self.sample_time = int(d.seed), d.sample_time
        self.sigma = np.asarray(d.intensities(), dtype=float)
        self.filters = _shaping(d)
        self.data = np.zeros((0, 2))
        self.n = 0
        # Carried between chunks, per filter: the last m−1 innovations and lfilter's state.
        self.carry = [(np.zeros((len(f.den) - 2, len(f.den) - 1)), np.zeros(len(f.den) - 1))
                      for f in self.filters]
        self.lock = threading.Lock()

    def values(self, n: int) -> np.ndarray:
        """The series with at least its first n points computed. Shape (≥ n, 2)."""
        if n > MAX_POINTS:
            raise ValueError(
                f"Dryden: {n} grid points asked, past the limit of {MAX_POINTS} "
                f"(t < {(MAX_POINTS - 1) * self.sample_time:g} s at sample_time {self.sample_time:g} s); "
                f"use a larger sample_time")
        with self.lock:
            if n > self.n:
                self._grow(n)
            return self.data[:self.n]

    def _grow(self, n: int) -> None:
        end = min(-(-n // CHUNK) * CHUNK, MAX_POINTS)
        if end > len(self.data):
            data = np.zeros((min(max(end, 2 * len(self.data)), MAX_POINTS), 2))
            data[:self.n] = self.data[:self.n]
            self.data = data
        for first in range(self.n, end, CHUNK):
            last = min(first + CHUNK, MAX_POINTS)
            z = _normals(self.seed, first, last - first)
            self.data[first:last] = self._chunk(first, z)
        self.n = end

    def _chunk(self, first: int, z: np.ndarray) -> np.ndarray:
        import scipy.signal

        out = np.empty((len(z), 2))
        used = 0
        for i, f in enumerate(self.filters):
            m = len(f.den) - 1
            zi_ = z[:, used:used + m]
            used += m
            e = zi_ @ f.step_factor.T
            if first == 0:
                e[0] = f.start_factor @ zi_[0]   # x_0 from the stationary distribution
            prev, state = self.carry[i]
            ext = np.concatenate([prev, e])      # innovations from k = first − (m−1)
            g = sum(ext[m - 1 - j:len(ext) - j] @ f.taps[j] for j in range(m))
            y, state = scipy.signal.lfilter([1.0], f.den, g, zi=state)
            self.carry[i] = (ext[len(ext) - (m - 1):], state)
            out[:, i] = y * self.sigma[i]
        return out
