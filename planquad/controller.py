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
    kappa: np.ndarray   # (n,) eq. (40)'s margin κ⁺ of the frozen-time design; NaN otherwise
    dx_ref_dg: np.ndarray | None = None   # (n, 6) ∂x_ref/∂g  } with adaptation: the reference
    du_ff_dg: np.ndarray | None = None    # (n, 2) ∂u_ff/∂g   } for the estimated gravity,
    p_zdot: np.ndarray | None = None      # (n, 6) P[3, :6]   } and its adaptation's driver


class ConstantGain:
    """One gain for all times (the textbook hover-point LQR). K shape (2, 6)."""

    def __init__(self, K: np.ndarray):
        self.K = np.asarray(K, dtype=float)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.K, (len(t), *self.K.shape)).copy()


@dataclasses.dataclass(frozen=True)
class Adaptation:
    """Adaptation gains of the thrust scale ρ̂, the gravity offset δĝ and the torque scale σ̂."""

    rates: tuple[float, float, float] = (2.0, 0.1, 2.0)
    rho_bounds: tuple[float, float] = (0.1, 10.0)


class TrackingLaw:
    """u = u_ff(t) − K(t) (x − x_ref(t)), thrusts by eq. (6) with the *nominal* arm.

    feedforward "inversion": the paper's x_ref and u_ff (eqs. 11, 17, 20);
    "hover": the textbook baseline, x_ref = [X_d, Ẋ_d, Z_d, Ż_d, 0, 0], u_ff = [m g, 0].
    lag (an Actuator, optional): invert the nominal rotor lag T2/(T1 s + 1) in the
    command, F_cmd = (F + T1·Ḟ_ff)/T2 per rotor: the feedforward gains T1·u̇_ff and the
    whole input is divided by T2 (the mixer is linear, so this holds per rotor).
    gains: any K(t) callable (frozen-time, finite-horizon, constant) or None.
    """

    def __init__(self, trajectory, nominal: Vehicle, gains, *, feedforward: str = "inversion",
                 lag=None, adaptation: Adaptation | None = None, r: tuple[float, float] = (1.0, 1.0)):
        if feedforward not in ("inversion", "hover"):
            raise ValueError(f"feedforward: expected inversion or hover, got {feedforward!r}")
        self.trajectory = trajectory
        self.nominal = nominal
        self.gains = gains
        self.feedforward = feedforward
        self.lag = lag
        self.adaptation = adaptation   # applied in the callbacks, which hold its states
        self.r = r                     # R's diagonal: bᵢᵀP = R_ii·K[i] for the adaptation
        self.mix = mixer(nominal.arm)

    def reference(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(flat (n, 2, 5), x_ref (n, 6), u_ff (n, 2)) as the law applies them, lag compensation included."""
        flat = self.trajectory.flat(t, 5 if self.lag is not None else 4)
        if self.feedforward == "hover":
            x_ref = np.zeros(t.shape + (6,))
            x_ref[:, [0, 1, 2, 3]] = flat[:, [0, 0, 1, 1], [0, 1, 0, 1]]
            u_ff = np.zeros(t.shape + (2,))
            u_ff[:, 0] = self.nominal.mass * self.nominal.gravity
        else:
            x_ref, u_ff = reference_from_flat(flat[..., :5], self.nominal)
            if self.lag is not None:
                u_ff = (u_ff + self.lag.time_constant * input_rate_from_flat(flat, self.nominal)) / self.lag.gain
        return flat[..., :5], x_ref, u_ff

    def _gains(self, t: np.ndarray) -> np.ndarray:
        """K(t), (n, 2, 6), or (n, 2, 8) with integral action (columns 7, 8 act on ∫e_X, ∫e_Z)."""
        if self.gains is None:
            return np.zeros((len(t), 2, 6))
        K = self.gains(t)
        return K / self.lag.gain if self.lag is not None else K

    def tabulate(self, t0: float, dt: float, n: int, *, per_step: int = 2) -> LawTable:
        """Evaluate on t0 + j·dt for j = 0..n−1 (computed as (t0/dt + j)·dt, exactly on the grid).

        per_step: grid points per physics step (2: RK4's half steps, 1: the step grid);
        κ⁺, logged once per step, is evaluated at the step starts only.
        """
        t = (round(t0 / dt) + np.arange(n)) * dt
        flat, x_ref, u_ff = self.reference(t)
        kappa_plus = getattr(self.gains, "kappa_plus", None)
        kappa = (kappa_plus(t[::per_step]).repeat(per_step)[:n] if kappa_plus
                 else np.full(n, np.nan))
        adapt = {}
        if self.adaptation is not None:
            dx, du = gravity_sensitivity(flat, self.nominal)
            adapt = {"dx_ref_dg": dx, "du_ff_dg": du, "p_zdot": self.gains.zdot_row(t)}
        return LawTable(t0=float(t[0]), dt=dt, t=t, flat=flat, x_ref=x_ref, u_ff=u_ff,
                        K=self._gains(t), kappa=kappa, **adapt)

    def input(self, t: np.ndarray, x: np.ndarray, integral: np.ndarray | None = None) -> np.ndarray:
        """u(t, x) of eq. (43). t (n,), x (n, 6), integral (n, 2) [∫e_X, ∫e_Z] (zero if None) → (n, 2)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        _, x_ref, u_ff = self.reference(t)
        if self.gains is None:
            return u_ff
        K = self._gains(t)
        e = np.asarray(x, dtype=float) - x_ref
        if K.shape[-1] == 8:
            e = np.concatenate([e, np.zeros((len(t), 2)) if integral is None else integral], axis=1)
        return u_ff - np.einsum("nij,nj->ni", K, e)

    def thrust(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Rotor thrust commands [F1, F2]. Shape (n, 2)."""
        return self.input(t, x) @ self.mix.T

    def initial_filter_state(self, x0: np.ndarray) -> np.ndarray:
        """Rotor lag states at t = 0 for x0 (6,): the steady state of the first command, or
        with lag compensation the state that already delivers the uncompensated thrust. (2,)."""
        if self.lag is None:
            return self.thrust(0.0, x0[None])[0]
        plain = TrackingLaw(self.trajectory, self.nominal, self.gains, feedforward=self.feedforward)
        return plain.thrust(0.0, x0[None])[0] / self.lag.gain


COMPLEX_STEP = 1e-30


def gravity_sensitivity(flat: np.ndarray, vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """(∂x_ref/∂g (..., 6), ∂u_ff/∂g (..., 2)) by the complex step: g enters only as Zddot_d + g."""
    shifted = np.asarray(flat[..., :5], dtype=complex)
    shifted[..., 1, 2] += 1j * COMPLEX_STEP
    x, u = reference_from_flat(shifted, vehicle)
    return x.imag / COMPLEX_STEP, u.imag / COMPLEX_STEP


def input_rate_from_flat(flat: np.ndarray, vehicle: Vehicle) -> np.ndarray:
    """u̇_ff, exact to rounding, by the complex step: flat (..., 2, 6) with derivatives 0..5 → (..., 2).

    Each derivative k is perturbed by i·h times derivative k+1, so the imaginary part of
    u_ff(flat + i h flat') / h is d u_ff/dt (no subtraction, hence no cancellation).
    """
    flat = np.asarray(flat, dtype=float)
    if flat.shape[-1] < 6:
        raise ValueError("lag compensation needs the reference's 5th derivative (order 5)")
    shifted = flat[..., :5] + 1j * COMPLEX_STEP * flat[..., 1:6]
    return reference_from_flat(shifted, vehicle)[1].imag / COMPLEX_STEP
