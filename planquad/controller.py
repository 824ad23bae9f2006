"""The control law u = u_ff − K (x − x_ref) (eq. 43) and the thrust mixer (eq. 6).

Pure numpy, no MuJoCo: `TrackingLaw` is the reference implementation, a function
of (t, x) for any times. `TrackingLaw.tabulate` evaluates the time-dependent parts
(x_ref, u_ff, K) once on a grid, so that the simulation's callback only looks
them up; tests hold the two to each other.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.inversion import reference_from_flat
from planquad.lqr import GainSchedule
from planquad.params import Vehicle


def mixer(arm: float) -> np.ndarray:
    """The matrix of eq. (6): [F1, F2] = M @ [F_z, M_y]. Shape (2, 2)."""
    return np.array([[0.5, 0.5 / arm], [0.5, -0.5 / arm]])


def thrust_from_input(u: np.ndarray, arm: float) -> np.ndarray:
    """Rotor thrusts [F1, F2] from [F_z, M_y] by eq. (6). Shape (..., 2)."""
    return np.asarray(u) @ mixer(arm).T


def input_from_thrust(thrust: np.ndarray, arm: float) -> np.ndarray:
    """[F_z, M_y] from rotor thrusts by eq. (1). Shape (..., 2)."""
    thrust = np.asarray(thrust)
    return np.stack([thrust[..., 0] + thrust[..., 1], (thrust[..., 0] - thrust[..., 1]) * arm], -1)


@dataclasses.dataclass(frozen=True)
class LawTable:
    """The law's time-dependent parts on the grid t0 + j·dt, j = 0..n−1."""

    t0: float
    dt: float
    t: np.ndarray       # (n,) the grid itself
    flat: np.ndarray    # (n, 2, 5) X_d, Z_d derivatives 0..4
    x_ref: np.ndarray   # (n, 6)
    u_ff: np.ndarray    # (n, 2)
    K: np.ndarray       # (n, 2, 6); zeros for feedforward only


class TrackingLaw:
    """Feedforward from the nominal model's inversion plus (optionally) frozen-time LQR.

    Thrusts use the *nominal* arm: the controller knows only the model it believes.
    """

    def __init__(self, trajectory, nominal: Vehicle, gains: GainSchedule | None):
        self.trajectory = trajectory
        self.nominal = nominal
        self.gains = gains
        self.mix = mixer(nominal.arm)

    def tabulate(self, t0: float, dt: float, n: int) -> LawTable:
        """Evaluate on t0 + j·dt for j = 0..n−1 (computed as (t0/dt + j)·dt, exactly on the grid)."""
        t = (round(t0 / dt) + np.arange(n)) * dt
        flat = self.trajectory.flat(t, 4)
        x_ref, u_ff = reference_from_flat(flat, self.nominal)
        K = self.gains(t) if self.gains is not None else np.zeros((n, 2, 6))
        return LawTable(t0=float(t[0]), dt=dt, t=t, flat=flat, x_ref=x_ref, u_ff=u_ff, K=K)

    def input(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """u(t, x) of eq. (43). t (n,), x (n, 6) → (n, 2)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x_ref, u_ff = reference_from_flat(self.trajectory.flat(t, 4), self.nominal)
        if self.gains is None:
            return u_ff
        K = self.gains(t)
        return u_ff - np.einsum("nij,nj->ni", K, np.asarray(x, dtype=float) - x_ref)

    def thrust(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Rotor thrust commands [F1, F2]. Shape (n, 2)."""
        return self.input(t, x) @ self.mix.T
