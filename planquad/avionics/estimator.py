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
is no accelerometer channel, so no accelerometer bias. Updates at the measurements' own
rates (planquad.avionics.sensors), one channel at a time, in the Joseph form. All arrays put
the samples first: x̂ (S, n), P (S, n, n), n = 6 or 7; the products are written out term by
term (no BLAS), so a sample's estimate is the same in any batch.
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
    # planquad 0.5.0 and earlier: σ (m/s², m/s², rad/s²) of an acceleration held per physics
    # step, in place of the density (and no bias state). Set only for those releases' logs.
    process_noise: tuple[float, float, float] | None = None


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
    """x̂ and P of S samples, from x̂(0) (S, 6) with P(0) = diag(initial_std²) (and the gyro bias
    at 0 with σ gyro_bias_std, where `gyro_walk` is given)."""

    def __init__(self, options: EstimatorOptions, nominal: Vehicle, timestep: float, x0: np.ndarray,
                 measurement_std: dict[str, np.ndarray], *, gyro_walk: np.ndarray | None = None):
        """measurement_std: {channel: σ (c, S)} the filter's R for each channel; gyro_walk (S,):
        the rate channel's bias walk (rad/s/√s) where the bias is estimated, else None."""
        self.nominal, self.h = nominal, timestep
        S = len(x0)
        self.bias = gyro_walk is not None
        n = 7 if self.bias else 6
        self.x = np.zeros((S, n))
        self.x[:, :6] = x0
        std = list(options.initial_std) + ([options.gyro_bias_std] if self.bias else [])
        self.P = np.broadcast_to(np.diag(np.square(std)), (S, n, n)).copy()
        Qd = discrete_process_noise(options, timestep)
        if self.bias:          # the walk's variance over a step, per sample
            self.Qd = np.zeros((S, 7, 7))
            self.Qd[:, :6, :6] = Qd
            self.Qd[:, 6, 6] = np.square(np.asarray(gyro_walk, dtype=float)) * timestep
        else:
            self.Qd = Qd
        self.R = {name: np.square(std).T for name, std in measurement_std.items()}     # (S, c)

    def predict(self, u: np.ndarray) -> None:
        """Over one step with the input u (S, 2) [F, M] held."""
        x, h, v = self.x[:, :6], self.h, self.nominal
        k1 = state_derivative(x, u, v)
        k2 = state_derivative(x + 0.5 * h * k1, u, v)
        k3 = state_derivative(x + 0.5 * h * k2, u, v)
        k4 = state_derivative(x + h * k3, u, v)
        A, _ = jacobians(x, u, v)
        Ah = A * h
        A2 = _matmul(Ah, Ah)
        F = np.eye(6) + Ah + A2 / 2 + _matmul(A2, Ah) / 6 + _matmul(A2, A2) / 24
        mean = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if self.bias:          # the bias walks: its mean stays, F is 1 on it
            F7 = np.zeros((len(x), 7, 7))
            F7[:, :6, :6], F7[:, 6, 6] = F, 1.0
            F = F7
            self.x = np.concatenate((mean, self.x[:, 6:]), axis=1)
        else:
            self.x = mean
        self.P = _matmul(_matmul(F, self.P), np.swapaxes(F, 1, 2)) + self.Qd

    def update(self, name: str, z: np.ndarray) -> None:
        """With channel `name`'s measurement z (c, S): Joseph-form update of the rows it measures."""
        rows = list(CHANNELS[name])
        n = self.x.shape[1]
        z = z.T                                                   # (S, c)
        H = np.zeros((len(rows), n))
        H[np.arange(len(rows)), rows] = 1.0
        if self.bias and name == "rate":          # the gyro reads θ̇ + b
            H[0, 6] = 1.0
            Ph = self.P[:, :, 5:6] + self.P[:, :, 6:7]                         # P Hᵀ (S, 7, 1)
            innovation_cov = Ph[:, 5:6, :] + Ph[:, 6:7, :] + self.R[name][:, :, None]
            innovation = z - (self.x[:, 5:6] + self.x[:, 6:7])
        else:
            Ph = self.P[:, :, rows]                                   # P Hᵀ (S, n, c)
            innovation_cov = Ph[:, rows, :] + self.R[name][:, :, None] * np.eye(len(rows))
            innovation = z - self.x[:, rows]
        gain = np.linalg.solve(innovation_cov, np.swapaxes(Ph, 1, 2))       # (S, c, n) = (K)ᵀ
        gain = np.swapaxes(gain, 1, 2)                                       # K (S, n, c)
        self.x = self.x + _matmul(gain, innovation[:, :, None])[:, :, 0]
        I_KH = np.eye(n) - _matmul(gain, H)
        self.P = (_matmul(_matmul(I_KH, self.P), np.swapaxes(I_KH, 1, 2))
                  + _matmul(_matmul(gain, self.R[name][:, :, None] * np.eye(len(rows))), np.swapaxes(gain, 1, 2)))

    def nees(self, x_true: np.ndarray) -> np.ndarray:
        """(x − x̂)ᵀ P⁻¹ (x − x̂) of the vehicle's state (P's 6 × 6 block) per sample, x_true (S, 6) → (S,)."""
        e = x_true - self.x[:, :6]
        return np.einsum("si,si->s", e, np.linalg.solve(self.P[:, :6, :6], e[:, :, None])[:, :, 0])

    def state(self) -> dict[str, np.ndarray]:
        return {"x": self.x.copy(), "P": self.P.copy()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self.x, self.P = state["x"].copy(), state["P"].copy()


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for stacks of matrices (..., n, k) @ (..., k, m), the sums written out term by term
    in a fixed order. Not numpy's matmul: it hands some stacks to BLAS and not others by their
    size and strides (a batch of one is contiguous where six are not), and BLAS kernels round
    differently, so a sample's estimate, and its sweep row, would depend on its batch."""
    out = a[..., :, 0, None] * b[..., None, 0, :]
    for j in range(1, a.shape[-1]):
        out = out + a[..., :, j, None] * b[..., None, j, :]
    return out
