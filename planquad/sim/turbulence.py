"""Dryden and von Kármán turbulence in the vehicle's vertical plane (MIL-F-8785C §3.7,
MIL-HDBK-1797 App. A).

Two gust velocities, both in the world frame: u along +X (horizontal, the direction of
the mean wind) and w along +Z (up), and the rotational (pitch-rate) gust q_g. Each is a
stationary Gaussian process with the spectra of the low-altitude model (intensities and
scale lengths from the height, in feet, and the wind speed at 20 ft), seen by the vehicle
as the frozen field carried past it along +X at `airspeed` (Taylor's hypothesis).

Two faces: `Dryden.at(t)` is the legacy force model (drag * gust velocity, [F_X, F_Z] in
N, like the forces in planquad.sim.disturbances; its bits are those of every log written
with `{type: dryden}`), and `air(t)` is the wind source [w_X, w_Z, q_g] the `wind:` block
uses (Dryden and VonKarman alike). q_g is the air's rotation in θ's sense, −∂w_Z/∂X of
the frozen field, so that a rotor at body x = r sees the vertical airspeed a3 − r (θ̇ − q_g):
with the field carried along +X, q_g = (1/V) ∂w_Z/∂t at the vehicle, low-passed by the span.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import threading

import numpy as np

from planquad.sim.turbulence_grid import CHUNK, MAX_POINTS  # noqa: F401 (the cache's sizes, importable here)

FOOT = 0.3048                    # m
KNOT = 1852.0 / 3600.0           # m/s
W20 = {"light": 15.0, "moderate": 30.0, "severe": 45.0}   # knots, wind speed at 20 ft
LOW_ALTITUDE_FT = (10.0, 1000.0)  # the low-altitude model's range of validity
MIN_SAMPLE_TIME = 1e-4           # s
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
    span: float | None = None                           # m, b of q_g's filter (2·arm); air() needs it
    _series: _Series | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False, hash=False)
    _rotation: _Bank | None = dataclasses.field(
        default=None, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self):
        _check(self)
        object.__setattr__(self, "_series", _Series(self))
        if self.span is not None:
            _check_span("Dryden", self.span, self.airspeed, self.sample_time, DRYDEN_SPAN)
            # q_g: its own series, made only when air() asks, from the same draws as w (the
            # spare fourth normal of each grid point): `at` and its bits stay as they were.
            object.__setattr__(self, "_rotation", _Bank(self.seed, self.sample_time, [(0, _dryden_q(self))], 1))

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

    def at(self, t: np.ndarray) -> np.ndarray:
        """Force [F_X, F_Z] in N at times t (n,): drag * gust velocity. Shape (n, 2)."""
        return self.velocity(t) * np.asarray(self.drag, dtype=float)

    def psd_air(self, f: np.ndarray) -> np.ndarray:
        """One-sided PSD per Hz of [u, w, q_g] at f (n,) Hz: (m/s)²/Hz, (rad/s)²/Hz. Shape (n, 3).

        Φ_q(ω) = (ω/V)² / (1 + (4bω/(πV))²) · Φ_w(ω) (MIL-F-8785C, Dryden form), b the span.
        """
        omega = 2 * math.pi * np.asarray(f, dtype=float)
        uw = self.psd(f)
        return np.concatenate([uw, (_span_gain(omega, self.airspeed, _needs_span(self), 4 / math.pi)
                                    * uw[..., 1])[..., None]], axis=-1)

    def rotation(self, t: np.ndarray) -> np.ndarray:
        """The rotational gust q_g in rad/s at times t (n,) ≥ 0 s. Shape (n,)."""
        _needs_span(self)
        return self._rotation.at(t)[:, 0]

    def air(self, t: np.ndarray) -> np.ndarray:
        """The wind source: [w_X, w_Z, q_g] = [u, w, q_g] at times t (n,) ≥ 0 s. Shape (n, 3).

        u and w are `velocity(t)` bit for bit; q_g is generated with w's own draws.
        """
        t = np.asarray(t, dtype=float)
        return np.concatenate([self.velocity(t), self.rotation(t)[:, None]], axis=1)

    def _height_ft(self) -> float:
        return min(max(self.altitude / FOOT, LOW_ALTITUDE_FT[0]), LOW_ALTITUDE_FT[1])


def _needs_span(d) -> float:
    if d.span is None:
        raise ValueError(f"{type(d).__name__}: span (m, the vehicle's arm span 2·arm) is needed for the "
                         f"rotational gust q_g; give span")
    return float(d.span)


def _check(d, name: str = "Dryden", steps: tuple[float, ...] = (1.0,),
           limits: tuple[float, float] = FILTER_STEP) -> None:
    """Refuse parameters the model cannot take, one line naming the field. `steps`: the
    filters' scale lengths as multiples of L (Dryden: L itself), each held to `limits`."""
    def pair(name_, value, positive):
        ok = (isinstance(value, (tuple, list)) and len(value) == 2
              and all(isinstance(x, numbers.Real) and math.isfinite(x) for x in value)
              and all((x > 0) if positive else (x >= 0) for x in value))
        if not ok:
            raise ValueError(f"{name}: {name_} must be two finite numbers {'> 0' if positive else '>= 0'}, "
                             f"got {value!r}")

    def positive(name_, value):
        if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: {name_} must be a finite number > 0, got {value!r}")

    if d.intensity is None and d.severity is None:
        raise ValueError(f"{name}: severity must be one of light, moderate, severe when intensity is not given")
    if d.severity is not None and d.severity not in W20:
        raise ValueError(f"{name}: severity must be one of light, moderate, severe, got {d.severity!r}")
    if d.intensity is not None:
        pair("intensity", d.intensity, positive=False)
    if d.scale_lengths is not None:
        pair("scale_lengths", d.scale_lengths, positive=True)
    if hasattr(d, "drag"):
        pair("drag", d.drag, positive=False)
    positive("altitude", d.altitude)
    positive("airspeed", d.airspeed)
    positive("sample_time", d.sample_time)
    if d.sample_time < MIN_SAMPLE_TIME:
        raise ValueError(f"{name}: sample_time must be >= {MIN_SAMPLE_TIME} s (the cache's memory), "
                         f"got {d.sample_time!r}")
    if isinstance(d.seed, bool) or not isinstance(d.seed, numbers.Integral) or not 0 <= d.seed < 2**128:
        raise ValueError(f"{name}: seed must be an integer in 0 .. 2**128 - 1, got {d.seed!r}")
    for axis, scale in zip(("u", "w"), d.scales()):
        # The shaping filter's pole times the sample time: outside this range its exact
        # discretisation over- or underflows (e^{a dt}) or its covariance is singular.
        for step in (d.airspeed * d.sample_time / (scale * ratio) for ratio in (max(steps), min(steps))):
            if not limits[0] <= step <= limits[1]:
                raise ValueError(f"{name}: airspeed x sample_time / L_{axis} = "
                                 f"{d.airspeed * d.sample_time / scale:.3g} "
                                 f"({d.airspeed:g} m/s x {d.sample_time:g} s / {scale:.4g} m), expected "
                                 f"{limits[0] * max(steps):g} .. {limits[1] * min(steps):g}: the field moves too "
                                 f"{'far' if step > limits[1] else 'little'} per sample for its filter; "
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
        return _realise(phi, _sqrt(q), _sqrt(p), c)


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


class _Grown:
    """A series computed on its grid as far as it is asked (self._grow), under self.lock; `name`
    names it in the limit's message."""

    name = "Dryden"

    def values(self, n: int) -> np.ndarray:
        """The series with at least its first n points computed. Shape (≥ n, columns)."""
        if n > MAX_POINTS:
            raise ValueError(
                f"{self.name}: {n} grid points asked, past the limit of {MAX_POINTS} "
                f"(t < {(MAX_POINTS - 1) * self.sample_time:g} s at sample_time {self.sample_time:g} s); "
                f"use a larger sample_time")
        with self.lock:
            if n > self.n:
                self._grow(n)
            return self.data[:self.n]


class _Series(_Grown):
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
        from planquad.sim.native.iir import lfilter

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
            y, state = lfilter(f.den, g, state)   # scipy.signal.lfilter([1.0], den, ...)'s bits, in C
            self.carry[i] = (ext[len(ext) - (m - 1):], state)
            out[:, i] = y * self.sigma[i]
        return out


# ---------------------------------------------------------------------------------------
# The rotational gust, von Kármán turbulence, and the series bank they share.

DRYDEN_SPAN = 4 / math.pi     # Φ_q's span factor k in 1 + (k b ω / V)²: Dryden form
VON_KARMAN_SPAN = 4 / 3       # ... von Kármán form (MIL-F-8785C)
SPAN_STEP = (1e-8, 1e6)       # sample_time / τ_q, τ_q = k b / V: the q filter's range
VAN_LOAN_STEP = 20.0          # |λ| dt up to which _discretise integrates by Van Loan
VON_KARMAN_A = 1.339          # the von Kármán constant a: Φ ∝ (1 + (a L ω / V)²)^(−5/6)
VON_KARMAN_BAND = (1e-3, 1e4)  # L ω / V: where the approximation below is fitted
# The von Kármán spectra as a sum of independent Dryden processes of scale s_k·L and
# variance w_k·σ² (the same (s_k, w_k) for u and w: von Kármán's w follows from its u by
# isotropy, Φ_w = ½(Φ_u − ω Φ_u'), and so does Dryden's from Dryden's). Fitted once: c_k by
# bounded least squares (scipy lsq_linear, bvls) of Σ_k c_k / (1 + (s_k x)²) against
# (1 + (a x)²)^(−5/6) in relative terms, on 4000 log-spaced x = L ω / V over VON_KARMAN_BAND,
# s_k 12 geometric steps from a to a·1e−4; w_k = c_k / s_k (a Dryden u of scale s L has the
# level 2 s L / (π V)), scaled to Σ w_k = 1 (unit variance; the fit's own was 0.99789). Error
# against the exact spectra over the band: u −0.035 .. +0.045 dB, w (and q) −0.059 .. +0.087 dB
# (tests/sim/test_von_karman.py measures it again from the formulas).
VON_KARMAN_TERMS = (
    (1.339, 0.6331942975681104),
    (0.5796211355370215, 0.25141510165876296),
    (0.2509041529210054, 0.009640237143362668),
    (0.10861041824273912, 0.06399897678861736),
    (0.0470148573211406, 0.010128318316762782),
    (0.020351609400739774, 0.017045073183617615),
    (0.008809725878164839, 0.004821385751461825),
    (0.0038135200278355385, 0.005141620710939042),
    (0.001650781784112926, 0.001585499571235548),
    (0.0007145840270585245, 0.0018489965783791188),
    (0.00030932636684113485, 0.00026267179476281146),
    (0.0001339, 0.000917820933987811),
)
VON_KARMAN_STEP = (1e-8, 1e6)  # airspeed * sample_time / (s_k L): the components' range


def _span_gain(omega: np.ndarray, v: float, span: float, k: float) -> np.ndarray:
    """Φ_q / Φ_w = (ω/V)² / (1 + (k b ω / V)²)."""
    return (omega / v) ** 2 / (1 + (k * span * omega / v) ** 2)


def _check_span(name: str, span, airspeed: float, sample_time: float, k: float) -> None:
    if isinstance(span, bool) or not (isinstance(span, numbers.Real) and math.isfinite(span) and span > 0):
        raise ValueError(f"{name}: span must be a finite number > 0 (m, the vehicle's arm span), got {span!r}")
    step = sample_time * airspeed / (k * span)
    if not SPAN_STEP[0] <= step <= SPAN_STEP[1]:
        raise ValueError(f"{name}: sample_time x airspeed / ({k:.4g} x span) = {step:.3g}, expected "
                         f"{SPAN_STEP[0]:g} .. {SPAN_STEP[1]:g} for q_g's span filter; change span, "
                         f"airspeed or sample_time")


def _discretise(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dx = A x dt + B dW on step dt, exactly: (Φ = e^{A dt}, the step's noise Q, the stationary P).

    Van Loan's integral where |λ| dt ≤ VAN_LOAN_STEP (its e^{−A dt} block stays moderate);
    beyond, where the state forgets within a step (|Φ| < 1e−7), Q = P − Φ P Φᵀ (exact too,
    and there it does not cancel).
    """
    import scipy.linalg

    m = len(a)
    p = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
    p = (p + p.T) / 2
    if np.abs(np.linalg.eigvals(a)).max() * dt <= VAN_LOAN_STEP:
        vl = np.zeros((2 * m, 2 * m))
        vl[:m, :m], vl[:m, m:], vl[m:, m:] = -a, b @ b.T, a.T
        e = scipy.linalg.expm(vl * dt)
        phi = e[m:, m:].T
        q = phi @ e[:m, m:]
    else:
        phi = scipy.linalg.expm(a * dt)
        q = p - phi @ p @ phi.T
    return phi, (q + q.T) / 2, p


def _extend(cov: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """A lower block factor S of cov (m+1, m+1) whose leading (m, m) block is `lead`
    (lead leadᵀ = cov[:m, :m]): the last row is the last state given the first m."""
    m = len(lead)
    g = np.linalg.lstsq(lead, cov[:m, m], rcond=None)[0]
    s = np.zeros_like(cov)
    s[:m, :m], s[m, :m] = lead, g
    s[m, m] = math.sqrt(max(cov[m, m] - g @ g, 0.0))
    return s


def _realise(phi: np.ndarray, step: np.ndarray, start: np.ndarray, c: np.ndarray) -> _Filter:
    """The _Filter of x_k = Φ x_{k−1} + step z_k (x_0 = start z_0), y = C x. Faddeev–LeVerrier:
    det(zI − Φ) = Σ c_j z^(m−j), adj(zI − Φ) = Σ M_j z^(m−1−j)."""
    m = len(phi)
    den, ms, mj = [1.0], [], np.eye(m)
    for j in range(1, m + 1):
        ms.append(mj)
        am = phi @ mj
        den.append(-np.trace(am) / j)
        mj = am + den[-1] * np.eye(m)
    return _Filter(step, start, np.array([c @ mj_ for mj_ in ms]), np.array(den), phi, c)


def _dryden_u(v: float, scale: float, dt: float) -> _Filter:
    """Unit-variance Dryden u of scale length `scale` (first order), exactly discretised."""
    a = v / scale
    phi, q, p = _discretise(np.array([[-a]]), np.array([[math.sqrt(2 * a)]]), dt)
    return _realise(phi, _sqrt(q), _sqrt(p), np.array([1.0]))


def _dryden_w_system(v: float, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the unit-variance Dryden w of scale `scale`: _shaping's, its first state
    times a = V/L, so that |A| ~ a (the companion form's −a² entry makes Van Loan's
    exponential cancel catastrophically once a·dt passes ~10). Legacy state = diag(1/a, 1) x."""
    a = v / scale
    return (np.array([[0.0, a], [-a, -2 * a]]), np.array([[0.0], [1.0]]),
            math.sqrt(scale / v) * a * np.array([1.0, math.sqrt(3)]))


def _q_filter(aw: np.ndarray, bw: np.ndarray, cw: np.ndarray, lead: _Filter, v: float, tau: float,
              dt: float) -> _Filter:
    """q = (s/V) / (1 + τ s) · w, w = C_w x_w, as the state q of the joint system
    τ dq = (C_w (A_w x_w dt + B_w dW)) / V − q dt: exactly discretised, its innovations those
    of `lead` (w's own filter, on the same draws) plus the part of q's they leave out."""
    m = len(aw)
    a = np.zeros((m + 1, m + 1))
    a[:m, :m], a[m, :m], a[m, m] = aw, cw @ aw / (v * tau), -1 / tau
    b = np.vstack([bw, (cw @ bw / (v * tau))[None, :]])
    phi, q, p = _discretise(a, b, dt)
    c = np.zeros(m + 1)
    c[m] = 1.0
    return _realise(phi, _extend(q, lead.step_factor), _extend(p, lead.start_factor), c)


def _dryden_q(d: Dryden) -> list:
    """Dryden's q_g as a bank component: w's filter and draws (columns 1, 2) plus the spare 3."""
    lw = d.scales()[1]
    fw = _shaping(d)[1]
    aw, bw, cw = _dryden_w_system(d.airspeed, lw)
    # w's legacy innovations in the scaled state of _dryden_w_system: rows times (a, 1).
    scale = np.array([[d.airspeed / lw], [1.0]])
    lead = _Filter(scale * fw.step_factor, scale * fw.start_factor, fw.taps, fw.den, fw.transition, fw.output)
    fq = _q_filter(aw, bw, cw, lead, d.airspeed, DRYDEN_SPAN * d.span / d.airspeed, d.sample_time)
    return [(fq, 1, 0, d.intensities()[1])]


def _normals_tagged(seed: int, tag: int, first: int, n: int) -> np.ndarray:
    """Normal draws (n, 4) for grid points first .. first+n−1 of stream `tag`: tag 0 is the
    Dryden's own (_normals), tag j its j-th other, on Philox counters j·2¹⁹² + k."""
    if tag == 0:
        return _normals(seed, first, n)
    bits = np.random.Philox(key=seed, counter=[0, 0, 0, tag])
    bits.advance(first)
    raw = bits.random_raw(4 * n).reshape(n, 2, 2)
    u = ((raw >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53
    r, theta = np.sqrt(-2 * np.log(u[..., 0])), 2 * math.pi * u[..., 1]
    return np.concatenate([r * np.cos(theta), r * np.sin(theta)], axis=1)


def _on_grid(values, sample_time: float, t: np.ndarray, name: str, width: int) -> np.ndarray:
    """Grid values interpolated linearly at times t (n,) ≥ 0 s, as Dryden.velocity does. Shape (n, width)."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"{name}: t must be one-dimensional (n,), got shape {t.shape}")
    if len(t) == 0:
        return np.zeros((0, width))
    if not np.all(np.isfinite(t)) or t.min() < 0:
        raise ValueError(f"{name}: t must be finite and >= 0")
    s = t / sample_time
    near = np.rint(s)
    s = np.where(np.abs(s - near) <= SNAP, near, s)
    k = np.floor(s).astype(np.int64)
    frac = s - k
    upper = k + (frac > 0)
    v = values(int(upper.max()) + 1)
    lo = v[k]
    return lo + frac[:, None] * (v[upper] - lo)


class _Bank(_Grown):
    """A grid series that is a sum of exactly discretised unit-variance filters, each scaled.

    components: [(tag, [(filter, first normal column, output column, gain), ...]), ...]: the
    filters of one tag share its draws (4 per grid point). Grown in chunks of CHUNK points on
    fixed boundaries from index 0, in a fixed order of sums: bit-identical however asked.
    """

    def __init__(self, seed: int, sample_time: float, components: list, width: int, name: str = "Dryden"):
        self.seed, self.sample_time, self.width, self.name = int(seed), sample_time, width, name
        self.parts = [(tag, part) for tag, parts in components for part in parts]
        self.tags = sorted({tag for tag, _ in components})
        self.data = np.zeros((0, width))
        self.n = 0
        self.carry = [(np.zeros((len(f.den) - 2, len(f.den) - 1)), np.zeros(len(f.den) - 1))
                      for _, (f, *_rest) in self.parts]
        self.lock = threading.Lock()


    def at(self, t: np.ndarray) -> np.ndarray:
        return _on_grid(self.values, self.sample_time, t, self.name, self.width)

    def _grow(self, n: int) -> None:
        end = min(-(-n // CHUNK) * CHUNK, MAX_POINTS)
        if end > len(self.data):
            data = np.zeros((min(max(end, 2 * len(self.data)), MAX_POINTS), self.width))
            data[:self.n] = self.data[:self.n]
            self.data = data
        for first in range(self.n, end, CHUNK):
            last = min(first + CHUNK, MAX_POINTS)
            z = {tag: _normals_tagged(self.seed, tag, first, last - first) for tag in self.tags}
            self.data[first:last] = self._chunk(first, z, last - first)
        self.n = end

    def _chunk(self, first: int, z: dict, n: int) -> np.ndarray:
        from planquad.sim.native.iir import lfilter

        out = np.zeros((n, self.width))
        for i, (tag, (f, column, col, gain)) in enumerate(self.parts):
            m = len(f.den) - 1
            zi_ = z[tag][:, column:column + m]
            e = zi_ @ f.step_factor.T
            if first == 0:
                e[0] = f.start_factor @ zi_[0]
            prev, state = self.carry[i]
            ext = np.concatenate([prev, e])
            g = sum(ext[m - 1 - j:len(ext) - j] @ f.taps[j] for j in range(m))
            y, state = lfilter(f.den, g, state)   # scipy.signal.lfilter([1.0], den, ...)'s bits, in C
            self.carry[i] = (ext[len(ext) - (m - 1):], state)
            out[:, col] += gain * y
        return out


@dataclasses.dataclass(frozen=True)
class VonKarman:
    """Von Kármán turbulence [u, w, q_g] (m/s, m/s, rad/s): the wind source `air(t)`.

    The same low-altitude intensities and scale lengths as Dryden (MIL-F-8785C: L_w = h,
    L_u = h / (0.177 + 0.000823 h)^1.2, σ_w = 0.1 W20, σ_u = σ_w / (0.177 + 0.000823 h)^0.4),
    spectra per rad/s (one-sided), a = 1.339:
    Φ_u = σ_u² (2 L_u/(πV)) / (1 + (a L_u ω/V)²)^(5/6),
    Φ_w = σ_w² (L_w/(πV)) (1 + (8/3)(a L_w ω/V)²) / (1 + (a L_w ω/V)²)^(11/6),
    Φ_q = (ω/V)² / (1 + (4bω/(3V))²) · Φ_w, b the span.
    Generated as the sum of 12 independent Dryden processes of scales s_k L (VON_KARMAN_TERMS,
    within 0.08 dB of the exact spectra for L ω / V in 1e−3 .. 1e4, unit variance exactly), each
    exactly discretised on the sample_time grid, started stationary, driven by its own Philox
    stream of the seed, and interpolated linearly between grid points.
    """

    severity: str | None = "light"
    intensity: tuple[float, float] | None = None        # (σ_u, σ_w) m/s
    altitude: float = 10.0                              # m above ground
    scale_lengths: tuple[float, float] | None = None    # (L_u, L_w) m
    airspeed: float = 5.0                               # m/s, carries the frozen field past
    span: float = 2.0                                   # m, b of q_g's filter (2·arm)
    seed: int = 0
    sample_time: float = 0.002                          # s
    _bank: _Bank | None = dataclasses.field(default=None, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self):
        _check(self, "VonKarman", tuple(s for s, _ in VON_KARMAN_TERMS), VON_KARMAN_STEP)
        _check_span("VonKarman", self.span, self.airspeed, self.sample_time, VON_KARMAN_SPAN)
        object.__setattr__(self, "_bank", _Bank(self.seed, self.sample_time, self._components(), 3,
                                                "VonKarman"))

    __getstate__ = Dryden.__getstate__      # the parameters only, as Dryden's
    __setstate__ = Dryden.__setstate__
    intensities = Dryden.intensities
    scales = Dryden.scales
    _height_ft = Dryden._height_ft

    def psd(self, f: np.ndarray) -> np.ndarray:
        """One-sided PSD per Hz of [u, w, q_g], the exact von Kármán spectra. Shape (n, 3)."""
        omega = 2 * math.pi * np.asarray(f, dtype=float)
        (su, sw), (lu, lw), v = self.intensities(), self.scales(), self.airspeed
        xu, xw = (VON_KARMAN_A * lu * omega / v) ** 2, (VON_KARMAN_A * lw * omega / v) ** 2
        phi_u = su**2 * (2 * lu / (math.pi * v)) / (1 + xu) ** (5 / 6)
        phi_w = sw**2 * (lw / (math.pi * v)) * (1 + 8 / 3 * xw) / (1 + xw) ** (11 / 6)
        phi_q = _span_gain(omega, v, self.span, VON_KARMAN_SPAN) * phi_w
        return 2 * math.pi * np.stack([phi_u, phi_w, phi_q], axis=-1)

    def model_psd(self, f: np.ndarray) -> np.ndarray:
        """One-sided PSD per Hz of [u, w, q_g] of the generated process (the 12-term sum). Shape (n, 3)."""
        omega = 2 * math.pi * np.asarray(f, dtype=float)
        (su, sw), (lu, lw), v = self.intensities(), self.scales(), self.airspeed
        phi_u = phi_w = 0.0
        for s, weight in VON_KARMAN_TERMS:
            xu, xw = (s * lu * omega / v) ** 2, (s * lw * omega / v) ** 2
            phi_u = phi_u + weight * su**2 * (2 * s * lu / (math.pi * v)) / (1 + xu)
            phi_w = phi_w + weight * sw**2 * (s * lw / (math.pi * v)) * (1 + 3 * xw) / (1 + xw) ** 2
        phi_q = _span_gain(omega, v, self.span, VON_KARMAN_SPAN) * phi_w
        return 2 * math.pi * np.stack([phi_u, phi_w, phi_q], axis=-1)

    def grid(self, n: int) -> np.ndarray:
        """The generated series [u, w, q_g] at k·sample_time, k = 0 .. n−1. Shape (n, 3)."""
        if n < 0:
            raise ValueError(f"VonKarman: n must be >= 0, got {n!r}")
        return self._bank.values(int(n))[:n].copy()

    def air(self, t: np.ndarray) -> np.ndarray:
        """The wind source: [w_X, w_Z, q_g] = [u, w, q_g] at times t (n,) ≥ 0 s. Shape (n, 3)."""
        return self._bank.at(t)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Gust velocity [u, w] in m/s at times t (n,). Shape (n, 2)."""
        return self.air(t)[:, :2]

    def _components(self) -> list:
        return _von_karman_components(self.intensities(), self.scales(), float(self.airspeed),
                                      float(self.span), float(self.sample_time))


@functools.lru_cache(maxsize=64)
def _von_karman_components(sigma: tuple, scale: tuple, v: float, span: float, dt: float) -> tuple:
    """The bank's components of a VonKarman, by its parameters but the seed (a sweep's samples
    share them): the filters are never written to. Shape of each: (tag, [(filter, column,
    output, gain)] × 3)."""
    (su, sw), (lu, lw) = sigma, scale
    tau = VON_KARMAN_SPAN * span / v
    components = []
    for k, (s, weight) in enumerate(VON_KARMAN_TERMS):
        aw, bw, cw = _dryden_w_system(v, s * lw)
        phi, q, p = _discretise(aw, bw, dt)
        fw = _realise(phi, _sqrt(q), _sqrt(p), cw)
        fq = _q_filter(aw, bw, cw, fw, v, tau, dt)
        g = math.sqrt(weight)
        components.append((k + 1, [(_dryden_u(v, s * lu, dt), 0, 0, g * su), (fw, 1, 1, g * sw),
                                   (fq, 1, 2, g * sw)]))
    return tuple(components)
