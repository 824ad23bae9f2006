"""Paper §3: the reference state and the feedforward input from the flat outputs.

`flat` arrays have shape (..., 2, k+1) (planquad.reference.protocol); the results have
shape (..., 6) for states and (..., 2) for inputs [F_z, M_y]. The derivatives of the
inversion (for gravity adaptation and lag compensation) are complex steps through it.
"""

from __future__ import annotations

import math

import numpy as np

from planquad.vehicle.params import Vehicle


def _lift(flat: np.ndarray, gravity: float) -> np.ndarray:
    """Zddot_d + g, the vertical specific force the thrust must supply. Shape (...)."""
    return flat[..., 1, 2] + gravity


def state_from_flat(flat: np.ndarray, vehicle: Vehicle) -> np.ndarray:
    """x_ref from derivatives 0..3 of (X_d, Z_d): positions directly, theta and thetadot by eq. (20).

    Complex flat outputs are accepted (the complex-step derivative of the feedforward).
    """
    return _state_from_flat(flat, vehicle)[0]


def _state_from_flat(flat: np.ndarray, vehicle: Vehicle):
    """(state_from_flat, tan theta, sec^2 theta): the last two for _input_from_state (the same bits)."""
    flat = np.asarray(flat)
    flat = flat if np.iscomplexobj(flat) else flat.astype(float, copy=False)
    lift = _lift(flat, vehicle.gravity)
    if np.iscomplexobj(flat):   # a complex step (input_rate_from_flat, gravity_sensitivity)
        theta = np.arctan(flat[..., 0, 2] / lift)
    else:
        theta = np.arctan2(flat[..., 0, 2], lift)  # = atan(Xddot / lift) where lift > 0
    a0 = np.tan(theta)
    a1 = 1.0 + a0 * a0                        # sec^2 theta
    x = np.empty(flat.shape[:-2] + (6,), dtype=flat.dtype)
    x[..., 0] = flat[..., 0, 0]
    x[..., 1] = flat[..., 0, 1]
    x[..., 2] = flat[..., 1, 0]
    x[..., 3] = flat[..., 1, 1]
    x[..., 4] = theta
    x[..., 5] = (flat[..., 0, 3] - a0 * flat[..., 1, 3]) / (a1 * lift)
    return x, a0, a1


def input_from_flat(flat: np.ndarray, vehicle: Vehicle) -> np.ndarray:
    """u_ff = [u1 of eq. (11), u2 of eq. (17)] from derivatives 0..4 of (X_d, Z_d)."""
    x = state_from_flat(flat, vehicle)
    return _input_from_state(flat, x[..., 4], x[..., 5], vehicle)


def _input_from_state(flat: np.ndarray, theta, theta_rate, vehicle: Vehicle, tangent=None) -> np.ndarray:
    """Eqs. (11), (16), (17) with theta and thetadot given (as in the inverse system (18)).
    tangent: (tan theta, 1 + tan^2 theta) where the caller has them (_state_from_flat's)."""
    lift = _lift(flat, vehicle.gravity)
    if tangent is None:
        a0 = np.tan(theta)
        a1 = 1.0 + a0 * a0
    else:
        a0, a1 = tangent
    a2 = 2.0 * a0 * a1
    alpha = a2 * theta_rate**2 * lift + 2.0 * a1 * theta_rate * flat[..., 1, 3] + a0 * flat[..., 1, 4]
    beta = a1 * lift / vehicle.inertia
    u = np.empty(np.shape(lift) + (2,), dtype=np.result_type(lift, theta))
    u[..., 0] = vehicle.mass * lift / np.cos(theta)
    u[..., 1] = (flat[..., 0, 4] - alpha) / beta
    return u


def reference_from_flat(flat: np.ndarray, vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """(x_ref, u_ff), shapes (..., 6) and (..., 2), computing eq. (20) once."""
    x, a0, a1 = _state_from_flat(flat, vehicle)
    return x, _input_from_state(flat, x[..., 4], x[..., 5], vehicle, (a0, a1))


def integrate_inverse_system(trajectory, vehicle: Vehicle, t_eval: np.ndarray, *,
                             rtol: float = 1e-12, atol: float = 1e-12) -> np.ndarray:
    """Integrate the inverse system (18) offline from x_ref(0). Shape (len(t_eval), 6).

    Here theta and thetadot are states driven by u_ff(theta, thetadot), not read off
    eq. (20): agreement with `state_from_flat` checks the inversion independently.
    """
    from scipy.integrate import solve_ivp  # heavy import, only this offline check needs it

    def rhs(t, x):
        flat = trajectory.flat(t, 4)
        u = _input_from_state(flat, x[4], x[5], vehicle)
        return [x[1], math.sin(x[4]) * u[0] / vehicle.mass, x[3],
                math.cos(x[4]) * u[0] / vehicle.mass - vehicle.gravity, x[5], u[1] / vehicle.inertia]

    x0 = state_from_flat(trajectory.flat(t_eval[0], 4), vehicle)
    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), x0, method="DOP853", t_eval=t_eval,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"inverse system integration failed: {sol.message}")
    return sol.y.T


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
