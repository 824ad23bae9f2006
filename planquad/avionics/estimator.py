"""An extended Kalman filter on eq. (5): the state (and the gyro's bias) from the measurements and
the commanded thrust.

Prediction over each physics step h with the input the rotors were commanded (held
over the step, as the engines hold it): the mean by one RK4 step of the nominal
eq. (5), the covariance by P ← F P Fᵀ + Q_d with F = exp(A h) to fourth order (A the
Jacobian at the estimate). The process noise is a white random acceleration of spectral
density q per axis (Ẍ, Z̈: m²/s³, i.e. (m/s²)²/Hz; θ̈: rad²/s³), `process_noise_density`,
discretised with the filter's own step h: per axis Q_d = q [h³/3, h²/2; h²/2, h], so the
tuning means the same at any physics step (a white_force of σ newtons held over steps of h
is q = (σ/m)²·h). Logs of planquad 0.5.0 and earlier (their `process_noise`, σ held per
step: Q_d = σ² [h⁴/4, h³/2; h³/2, h²]) are replayed with that model (`process_noise`).

With a rate channel the state is augmented by the gyro's bias b (rad/s, a random walk of the
channel's `bias_walk` density, prior N(0, gyro_bias_std²)): the rate measures θ̇ + b. There
is no accelerometer channel, so no accelerometer bias. With `model_error: true` it is also
augmented by the model's error: the plant's thrust and torque scales ρ_F, ρ_M and an
unmodelled acceleration a (Ẍ, Z̈ = ρ_F F/m (sin θ, cos θ) − (0, g) + (a_X, a_Z), θ̈ =
ρ_M M/J), slow random walks (`model_error_density`): the estimator's answer to a nominal
model that is wrong (Case B's plant has half its mass: ρ_F = 1.99 with the rotors' gain,
ρ_M = 0.591, a_Z = −0.05 for its gravity) and to the wind's slow force. Updates at the measurements' own
rates (planquad.avionics.sensors), one channel at a time, in the Joseph form. All arrays put
the samples first: x̂ (S, n), P (S, n, n), n = 6, 7, 10 or 11; the products are written out
term by term (no BLAS), the predict's over A's structural non-zeros only (predict_rows: the
terms a structural zero would add, ±0, left out; 0.6.0's filters keep every term) and the gain's and the NEES's solves by a fixed-order LDLᵀ (_solve: a
pivot that is not > 0 gives its component no weight), so a sample's estimate is the same in any
batch and on any CPU, and planquad/sim/native/ekf.c does the same operations in the same order,
bit for bit (tests/avionics/test_ekf_native.py). Logs of planquad 0.6.0 and earlier replay with
numpy's LAPACK solve, which they used (`numpy_solve`, planquad.version.BEFORE_FIXED_SOLVE).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.avionics.sensors import CHANNELS
from planquad.vehicle.dynamics import jacobians, state_derivative
from planquad.vehicle.params import Vehicle


@dataclasses.dataclass(frozen=True)
class EstimatorOptions:
    """The scenario's `estimator:` block."""

    type: str = "kalman"
    # Spectral density of the white acceleration per axis (Ẍ, Z̈: m²/s³; θ̈: rad²/s³).
    process_noise_density: tuple[float, float, float] = (1e-5, 1e-5, 1e-5)
    initial_std: tuple[float, ...] = (0.01,) * 6                  # of x̂(0) − x(0), the state's units
    gyro_bias: bool = True            # estimate the rate channel's bias (where there is one)
    gyro_bias_std: float = 0.01       # rad/s, the prior σ of that bias (its estimate starts at 0)
    # The model's error in the state: the plant's thrust and torque scales ρ_F, ρ_M (its F/m and
    # M/J over the model's; 1: the model) and an unmodelled acceleration a = (a_X, a_Z) (m/s²,
    # world frame: a gravity offset, wind), random walks of density model_error_density
    # [ρ_F, a_X, a_Z, ρ_M] (1/s, m²/s⁵, m²/s⁵, 1/s) from (1, 0, 0, 1) with σ model_error_std.
    model_error: bool = False
    model_error_density: tuple[float, float, float, float] = (1e-6, 1e-5, 1e-5, 1e-6)
    model_error_std: tuple[float, float, float, float] = (0.5, 0.1, 0.1, 0.5)
    # The rotors' first-order lag T1 (s) the prediction puts between command and thrust (the
    # thrust's exact mean over each step); None: thrust = command.
    rotor_time_constant: float | None = None
    # planquad 0.5.0 and earlier: σ (m/s², m/s², rad/s²) of an acceleration held per physics
    # step, in place of the density (and no bias state). Set only for those releases' logs.
    process_noise: tuple[float, float, float] | None = None
    # planquad 0.6.0 and earlier: numpy's LAPACK solve for the gain and the NEES (set only for
    # those releases' logs, planquad.version.BEFORE_FIXED_SOLVE); else the fixed-order LDLᵀ.
    numpy_solve: bool = False


def discrete_process_noise(options: EstimatorOptions, h: float) -> np.ndarray:
    """Q_d (6, 6) over one step h: the density's exact integral (white acceleration), or the
    legacy held acceleration's."""
    if options.process_noise is not None:
        q, block = np.square(np.asarray(options.process_noise, dtype=float)), np.array(
            [[h**4 / 4, h**3 / 2], [h**3 / 2, h**2]])
    else:
        q, block = np.asarray(options.process_noise_density, dtype=float), np.array(
            [[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
    Qd = np.zeros((6, 6))
    for axis, variance in enumerate(q):
        Qd[2 * axis:2 * axis + 2, 2 * axis:2 * axis + 2] = variance * block
    return Qd


class ExtendedKalmanFilter:
    """x̂ and P of S samples, from x̂(0) (S, 6) with P(0) = diag(initial_std²); the gyro bias (where
    `gyro_walk` is given) and the unmodelled accelerations (where options.acceleration is) start
    at 0 with σ gyro_bias_std and acceleration_std. State: [x (6), b (gyro), a_X, a_Z, a_θ]."""

    def __init__(self, options: EstimatorOptions, nominal: Vehicle, timestep: float, x0: np.ndarray,
                 measurement_std: dict[str, np.ndarray], *, gyro_walk: np.ndarray | None = None):
        """measurement_std: {channel: σ (c, S)} the filter's R for each channel; gyro_walk (S,):
        the rate channel's bias walk (rad/s/√s) where the bias is estimated, else None."""
        self.nominal, self.h = nominal, timestep
        self.fixed = not options.numpy_solve
        # planquad 0.6.0 and earlier (numpy_solve, BEFORE_FIXED_SOLVE) formed F and F P Fᵀ with
        # every product over the full n × n, A's structural zeros included; their logs keep that.
        self.full_products = bool(options.numpy_solve)
        S, h = len(x0), timestep
        self.bias = gyro_walk is not None
        self.gyro = 6 if self.bias else None                          # the bias's index
        self.accel = (6 + self.bias) if options.model_error else None   # ρ_F's (a_X, a_Z, ρ_M: + 1, 2, 3)
        n = 6 + self.bias + 4 * (self.accel is not None)
        self.x = np.zeros((S, n))
        self.x[:, :6] = x0
        if self.accel is not None:
            self.x[:, self.accel], self.x[:, self.accel + 3] = 1.0, 1.0      # the model's own scales
        std = list(options.initial_std) + ([options.gyro_bias_std] if self.bias else []) + (
            list(options.model_error_std) if self.accel is not None else [])
        self.P = np.broadcast_to(np.diag(np.square(std)), (S, n, n)).copy()
        Qd = discrete_process_noise(options, timestep)
        if n == 6:
            self.Qd = Qd
        else:
            self.Qd = np.zeros((S, n, n))
            self.Qd[:, :6, :6] = Qd
            if self.bias:          # the walk's variance over a step, per sample
                self.Qd[:, 6, 6] = np.square(np.asarray(gyro_walk, dtype=float)) * h
            if self.accel is not None:       # random walks: q·h a step (their O(h²) effect on
                for i, q in enumerate(options.model_error_density):      # the velocities neglected)
                    self.Qd[:, self.accel + i, self.accel + i] = q * h
        self.R = {name: np.square(std).T for name, std in measurement_std.items()}     # (S, c)
        self.rows = predict_rows(n, self.gyro, self.accel)

    def predict(self, u: np.ndarray) -> None:
        """Over one step with the input u (S, 2) [F, M] held (with the model error's estimate: the
        plant's F/m and M/J are ρ_F and ρ_M times the model's, plus the acceleration a)."""
        x, h, v = self.x[:, :6], self.h, self.nominal
        a = self.accel
        if a is None:
            def f(state):
                return state_derivative(state, u, v)
        else:
            given = u
            u = np.stack((self.x[:, a] * given[:, 0], self.x[:, a + 3] * given[:, 1]), axis=1)
            push = np.zeros_like(x)
            push[:, 1], push[:, 3] = self.x[:, a + 1], self.x[:, a + 2]

            def f(state):
                return state_derivative(state, u, v) + push
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        n = self.x.shape[1]
        Ah = self.jacobian(x, u, given if a is not None else u) * h
        mean = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.x = mean if n == 6 else np.concatenate((mean, self.x[:, 6:]), axis=1)
        if self.full_products:       # 0.6.0 and earlier: every term, zeros included
            A2 = _matmul(Ah, Ah)
            F = np.eye(n) + Ah + A2 / 2 + _matmul(A2, Ah) / 6 + _matmul(A2, A2) / 24
            self.P = _matmul(_matmul(F, self.P), np.swapaxes(F, 1, 2)) + self.Qd
            return
        rows_A, rows_A2, rows_F = self.rows
        A2 = _matmul_rows(Ah, Ah, rows_A)
        F = np.eye(n) + Ah + A2 / 2 + _matmul_rows(A2, Ah, rows_A2) / 6 + _matmul_rows(A2, A2, rows_A2) / 24
        self.P = _matmul_rows_t(_matmul_rows(F, self.P, rows_F), F, rows_F) + self.Qd

    def jacobian(self, x: np.ndarray, u: np.ndarray, given: np.ndarray) -> np.ndarray:
        """A (S, n, n) at the vehicle's state x (S, 6) with the input u (S, 2) (the model error's
        scales applied) and the input as given (S, 2): eq. (5)'s Jacobian, augmented."""
        A, B = jacobians(x, u, self.nominal)
        n, a = self.x.shape[1], self.accel
        if n == 6:
            return A
        A_n = np.zeros((len(x), n, n))       # b, ρ_F, a, ρ_M hold their means
        A_n[:, :6, :6] = A
        if a is not None:   # ∂f/∂ρ_F = B[:, 0] F, ∂f/∂a = e_Ẋ, e_Ż, ∂f/∂ρ_M = B[:, 1] M
            A_n[:, :6, a] = B[:, :, 0] * given[:, 0, None]
            A_n[:, 1, a + 1], A_n[:, 3, a + 2] = 1.0, 1.0
            A_n[:, :6, a + 3] = B[:, :, 1] * given[:, 1, None]
        return A_n

    def update(self, name: str, z: np.ndarray) -> None:
        """With channel `name`'s measurement z (c, S): Joseph-form update of the rows it measures."""
        rows = list(CHANNELS[name])
        n = self.x.shape[1]
        z = z.T                                                   # (S, c)
        H = np.zeros((len(rows), n))
        H[np.arange(len(rows)), rows] = 1.0
        if self.bias and name == "rate":          # the gyro reads θ̇ + b
            b = self.gyro
            H[0, b] = 1.0
            Ph = self.P[:, :, 5:6] + self.P[:, :, b:b + 1]                      # P Hᵀ (S, n, 1)
            innovation_cov = Ph[:, 5:6, :] + Ph[:, b:b + 1, :] + self.R[name][:, :, None]
            innovation = z - (self.x[:, 5:6] + self.x[:, b:b + 1])
        else:
            Ph = self.P[:, :, rows]                                   # P Hᵀ (S, n, c)
            innovation_cov = Ph[:, rows, :] + self.R[name][:, :, None] * np.eye(len(rows))
            innovation = z - self.x[:, rows]
        gain = _solve(innovation_cov, np.swapaxes(Ph, 1, 2), fixed=self.fixed)   # (S, c, n) = (K)ᵀ
        gain = np.swapaxes(gain, 1, 2)                                       # K (S, n, c)
        self.x = self.x + _matmul(gain, innovation[:, :, None])[:, :, 0]
        I_KH = np.eye(n) - _matmul(gain, H)
        self.P = (_matmul(_matmul(I_KH, self.P), np.swapaxes(I_KH, 1, 2))
                  + _matmul(_matmul(gain, self.R[name][:, :, None] * np.eye(len(rows))), np.swapaxes(gain, 1, 2)))

    def nees(self, x_true: np.ndarray) -> np.ndarray:
        """(x − x̂)ᵀ P⁻¹ (x − x̂) of the vehicle's state (P's 6 × 6 block) per sample, x_true (S, 6) → (S,)."""
        e = x_true - self.x[:, :6]
        return _quadratic(self.P[:, :6, :6], e, fixed=self.fixed)

    def state(self) -> dict[str, np.ndarray]:
        return {"x": self.x.copy(), "P": self.P.copy()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self.x, self.P = state["x"].copy(), state["P"].copy()


def _solve(a: np.ndarray, b: np.ndarray, *, fixed: bool = True) -> np.ndarray:
    """a⁻¹ b for stacks a (S, k, k), b (S, k, m) → (S, k, m). fixed: the LDLᵀ factorisation written
    out (_ldl, _forward; the C twin planquad_ekf_solve does the same operations in the same order),
    the same bits on any CPU and in any batch. Otherwise (the filters of planquad 0.6.0 and
    earlier, planquad.version.BEFORE_FIXED_SOLVE) numpy's LAPACK solve, which no C twin can
    match; where a sample's matrix is singular (a sensor of zero noise or an initial σ whose
    square underflows collapses P, or H P Hᵀ + R, to rank-deficient) its pseudo-inverse's, so
    that an exactly known component gets no gain (and adds nothing to the NEES) rather than
    stopping the run with numpy's LinAlgError."""
    if fixed and a.shape[-1] == 1:        # one channel row: b / a where a > 0 (the same operations)
        return np.divide(b, a, out=np.zeros(np.broadcast_shapes(a.shape, b.shape)), where=a > 0.0)
    if fixed:
        L, d, good = _ldl(a)
        y = _forward(L, b)
        x = _scaled(y, d, good)
        for i in range(a.shape[-1] - 1, 0, -1):     # back substitution with Lᵀ, the last row first
            x[:, :i] = x[:, :i] - L[:, i, :i, None] * x[:, i, None, :]
        return x
    try:
        return np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        out = np.empty(np.broadcast_shapes(a.shape[:-2], b.shape[:-2]) + (a.shape[-1], b.shape[-1]))
        for s in range(len(out)):
            try:
                out[s] = np.linalg.solve(a[s], b[s])
            except np.linalg.LinAlgError:
                out[s] = np.linalg.pinv(a[s]) @ b[s] if np.isfinite(a[s]).all() else np.nan
        return out


def _quadratic(a: np.ndarray, e: np.ndarray, *, fixed: bool = True) -> np.ndarray:
    """eᵀ a⁻¹ e for stacks a (S, k, k), e (S, k) → (S,). fixed: Σ_j y_j (y_j / d_j) from j = 0 with
    y = L⁻¹ e (a = L D Lᵀ, _ldl), a pivot that is not > 0 adding nothing; else numpy's (_solve)."""
    if not fixed:
        return np.einsum("si,si->s", e, _solve(a, e[:, :, None], fixed=False)[:, :, 0])
    L, d, good = _ldl(a)
    y = _forward(L, e[:, :, None])
    z = _scaled(y, d, good)
    total = y[:, 0, 0] * z[:, 0, 0]
    for j in range(1, a.shape[-1]):
        total = total + y[:, j, 0] * z[:, j, 0]
    return total


def _ldl(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """a = L D Lᵀ for a stack a (S, k, k) of symmetric matrices, from its lower triangle (P is
    symmetric only to rounding: the upper one is not read). Each entry's sum runs from its first
    term, c_rj = a_rj − L_r0 c_j0 − L_r1 c_j1 − … (r ≥ j), d_j = c_jj, L_rj = c_rj / d_j:
    computed here by updating the trailing block after each column (the same subtractions in
    the same order per entry as the C's column-by-column sums, planquad_ekf_solve).
    The rule for a pivot d_j that is not > 0 (zero: an exactly known component; negative: one
    that rounding made so; NaN): its component gets no weight, its column of L (and of c) is 0
    and 1/d_j is taken as 0 (_scaled), which for a positive semi-definite a whose zero pivot's
    row is zero is the pseudo-inverse's answer. Returns L (S, k, k) with a zero diagonal, d (S, k)
    and d > 0 (S, k)."""
    S, k = a.shape[0], a.shape[-1]
    T = np.array(a, dtype=float)               # its lower triangle becomes c, column by column
    L = np.zeros((S, k, k))
    d = np.diagonal(T, axis1=1, axis2=2).copy()
    good = np.empty((S, k), dtype=bool)
    for j in range(k):
        d[:, j] = T[:, j, j]
        np.greater(d[:, j], 0.0, out=good[:, j])
        if j + 1 == k:
            break
        keep = good[:, j, None]
        column = np.where(keep, T[:, j + 1:, j], 0.0)                    # c, 0 where it has no weight
        np.divide(T[:, j + 1:, j], d[:, j, None], out=L[:, j + 1:, j], where=keep)
        T[:, j + 1:, j + 1:] = T[:, j + 1:, j + 1:] - L[:, j + 1:, j, None] * column[:, None, :]
    return L, d, good


def _forward(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """y = L⁻¹ b (unit lower triangular L (S, k, k), b (S, k, m)): y_r = b_r − Σ_{i<r} L_ri y_i,
    the sum from i = 0."""
    y = np.array(b, dtype=float)
    for i in range(L.shape[-1] - 1):
        y[:, i + 1:] = y[:, i + 1:] - L[:, i + 1:, i, None] * y[:, i, None, :]
    return y


def _scaled(y: np.ndarray, d: np.ndarray, good: np.ndarray) -> np.ndarray:
    """D⁻¹ y (S, k, m): y_j / d_j, and 0 where the pivot gives no weight."""
    return np.divide(y, d[:, :, None], out=np.zeros_like(y), where=good[:, :, None])


def jacobian_structure(n: int, gyro: int | None, accel: int | None) -> np.ndarray:
    """Where the filter's A (n, n) (predict's: eq. (5)'s Jacobian, augmented) can be non-zero, for
    any state and input: Ẋ, Ż, θ̇ in rows 0, 2, 4; ∂Ẍ/∂θ, ∂Z̈/∂θ; with the model error ∂Ẍ, ∂Z̈/∂ρ_F,
    ∂Ẍ/∂a_X, ∂Z̈/∂a_Z and ∂θ̈/∂ρ_M. The gyro's bias and the model error's rows are zero (they hold
    their means); the bias's column too (it is not in f). Shape (n, n), bool."""
    del gyro                     # the bias adds a row and a column of zeros
    s = np.zeros((n, n), dtype=bool)
    s[0, 1] = s[2, 3] = s[4, 5] = s[1, 4] = s[3, 4] = True
    if accel is not None:
        s[1, accel] = s[3, accel] = s[1, accel + 1] = s[3, accel + 2] = s[5, accel + 3] = True
    return s


def predict_rows(n: int, gyro: int | None, accel: int | None) -> tuple[tuple[tuple[int, ...], ...], ...]:
    """The columns each row of A, A² and F = I + Ah + (Ah)²/2 + (Ah)³/6 + (Ah)⁴/24 can be non-zero
    in (ascending; jacobian_structure and its boolean powers): (rows_A, rows_A2, rows_F), each n
    tuples. predict sums only over these (_matmul_rows), as planquad_ekf_predict does."""
    a = jacobian_structure(n, gyro, accel).astype(np.int64)
    a2 = (a @ a) > 0
    a3, a4 = (a2.astype(np.int64) @ a) > 0, (a2.astype(np.int64) @ a2) > 0
    f = np.eye(n, dtype=bool) | (a > 0) | a2 | a3 | a4

    def rows(m):
        return tuple(tuple(int(j) for j in np.flatnonzero(r)) for r in m)
    return rows(a > 0), rows(a2), rows(f)


def _matmul_rows(a: np.ndarray, b: np.ndarray, rows) -> np.ndarray:
    """a @ b for stacks (S, n, k) @ (S, k, m) where a's row i is zero outside the columns rows[i]
    (ascending): out_ij = Σ_{l ∈ rows[i]} a_il b_lj from its first term, the terms of a's
    structural zeros left out (_matmul's sum but for terms ±0 · b_lj: the same value where b is
    finite, up to the sign of a zero total). A row with no columns is +0."""
    out = np.zeros(a.shape[:-1] + b.shape[-1:])
    for i, columns in enumerate(rows):
        if not columns:
            continue
        row = a[:, i, columns[0], None] * b[:, columns[0], :]
        for l in columns[1:]:
            row = row + a[:, i, l, None] * b[:, l, :]
        out[:, i, :] = row
    return out


def _matmul_rows_t(a: np.ndarray, b: np.ndarray, rows) -> np.ndarray:
    """a @ bᵀ for stacks (S, n, k), (S, m, k) where b's row j is zero outside rows[j]: out_ij =
    Σ_{l ∈ rows[j]} a_il b_jl from its first term (_matmul(a, bᵀ) less the terms of b's structural
    zeros, as _matmul_rows)."""
    out = np.zeros(a.shape[:-1] + b.shape[-2:-1])
    for j, columns in enumerate(rows):
        if not columns:
            continue
        column = a[:, :, columns[0]] * b[:, j, columns[0], None]
        for l in columns[1:]:
            column = column + a[:, :, l] * b[:, j, l, None]
        out[:, :, j] = column
    return out


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for stacks of matrices (..., n, k) @ (..., k, m), the sums written out term by term
    in a fixed order. Not numpy's matmul: it hands some stacks to BLAS and not others by their
    size and strides (a batch of one is contiguous where six are not), and BLAS kernels round
    differently, so a sample's estimate, and its sweep row, would depend on its batch."""
    out = a[..., :, 0, None] * b[..., None, 0, :]
    for j in range(1, a.shape[-1]):
        out = out + a[..., :, j, None] * b[..., None, j, :]
    return out
