"""An extended Kalman filter on eq. (5): the state from the measurements and the commanded thrust.

Prediction over each physics step h with the input the rotors were commanded (held
over the step, as the engines hold it): the mean by one RK4 step of the nominal
eq. (5), the covariance by P ← F P Fᵀ + Q_d with F = exp(A h) to fourth order (A the
Jacobian at the estimate). The process noise is a random acceleration held over each
step, σ = process_noise per axis (Ẍ, Z̈, θ̈), so per axis Q_d = σ² [h⁴/4, h³/2; h³/2, h²]
(what a white_force disturbance of σ·m newtons does to the plant). Updates at the
measurements' own rates (planquad.avionics.sensors), one channel at a time, in the
Joseph form. All arrays put the samples first: x̂ (S, 6), P (S, 6, 6); the products are
written out term by term (no BLAS), so a sample's estimate is the same in any batch.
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
    process_noise: tuple[float, float, float] = (0.1, 0.1, 0.1)   # m/s², m/s², rad/s² held per step
    initial_std: tuple[float, ...] = (0.01,) * 6                  # of x̂(0) − x(0), the state's units


class ExtendedKalmanFilter:
    """x̂ and P of S samples, from x̂(0) (S, 6) with P(0) = diag(initial_std²)."""

    def __init__(self, options: EstimatorOptions, nominal: Vehicle, timestep: float, x0: np.ndarray,
                 measurement_std: dict[str, np.ndarray]):
        """measurement_std: {channel: σ (c, S)} the filter's R for each channel."""
        self.nominal, self.h = nominal, timestep
        self.x = np.array(x0, dtype=float)
        S = len(self.x)
        self.P = np.broadcast_to(np.diag(np.square(options.initial_std)), (S, 6, 6)).copy()
        h, q = timestep, np.square(np.asarray(options.process_noise, dtype=float))
        block = np.array([[h**4 / 4, h**3 / 2], [h**3 / 2, h**2]])
        self.Qd = np.zeros((6, 6))
        for axis, variance in enumerate(q):
            self.Qd[2 * axis:2 * axis + 2, 2 * axis:2 * axis + 2] = variance * block
        self.R = {name: np.square(std).T for name, std in measurement_std.items()}     # (S, c)

    def predict(self, u: np.ndarray) -> None:
        """Over one step with the input u (S, 2) [F, M] held."""
        x, h, v = self.x, self.h, self.nominal
        k1 = state_derivative(x, u, v)
        k2 = state_derivative(x + 0.5 * h * k1, u, v)
        k3 = state_derivative(x + 0.5 * h * k2, u, v)
        k4 = state_derivative(x + h * k3, u, v)
        A, _ = jacobians(x, u, v)
        Ah = A * h
        A2 = _matmul(Ah, Ah)
        F = np.eye(6) + Ah + A2 / 2 + _matmul(A2, Ah) / 6 + _matmul(A2, A2) / 24
        self.x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.P = _matmul(_matmul(F, self.P), np.swapaxes(F, 1, 2)) + self.Qd

    def update(self, name: str, z: np.ndarray) -> None:
        """With channel `name`'s measurement z (c, S): Joseph-form update of the rows it measures."""
        rows = list(CHANNELS[name])
        z = z.T                                                   # (S, c)
        Ph = self.P[:, :, rows]                                   # P Hᵀ (S, 6, c)
        innovation_cov = Ph[:, rows, :] + self.R[name][:, :, None] * np.eye(len(rows))
        gain = np.linalg.solve(innovation_cov, np.swapaxes(Ph, 1, 2))       # (S, c, 6) = (K)ᵀ
        gain = np.swapaxes(gain, 1, 2)                                       # K (S, 6, c)
        innovation = z - self.x[:, rows]
        self.x = self.x + _matmul(gain, innovation[:, :, None])[:, :, 0]
        H = np.zeros((len(rows), 6))
        H[np.arange(len(rows)), rows] = 1.0
        I_KH = np.eye(6) - _matmul(gain, H)
        self.P = (_matmul(_matmul(I_KH, self.P), np.swapaxes(I_KH, 1, 2))
                  + _matmul(_matmul(gain, self.R[name][:, :, None] * np.eye(len(rows))), np.swapaxes(gain, 1, 2)))

    def nees(self, x_true: np.ndarray) -> np.ndarray:
        """(x − x̂)ᵀ P⁻¹ (x − x̂) per sample, x_true (S, 6) → (S,)."""
        e = x_true - self.x
        return np.einsum("si,si->s", e, np.linalg.solve(self.P, e[:, :, None])[:, :, 0])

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
