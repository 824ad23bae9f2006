"""Rotor drag (the H-force, RotorPy's form) on the planar vehicle: f(x, u) with it, and A, B.

Each rotor i, at body x = r_i (r_1 = −ℓ, r_2 = +ℓ), turning at ω_i = √(max(F_i, 0)/k_T),
feels the force −ω_i (k_d a1 b1 + k_z a3_i b3) at its hub, with the airspeed in body axes
a1 = b1·v_air, a3 = b3·v_air, a3_i = a3 − r_i θ̇ (still air here: v_air = v), b1 =
(cos θ, −sin θ), b3 = (sin θ, cos θ). That is RotorPy 3.0.0's `H = -rotor_speeds *
(rotor_drag_matrix @ local_airspeeds)` (rotorpy/vehicles/multirotor.py) for planar motion
in its x-z plane, rotors at zero height. Summed over the rotors, with Ω = ω_1 + ω_2:

    force   H = −k_d Ω a1 b1 − k_z (Ω a3 − ℓ θ̇ (ω_2 − ω_1)) b3
    moment  M_H = Σ −r_i (H_i·b3) = k_z ℓ (a3 (ω_2 − ω_1) − ℓ θ̇ Ω)    (about +y)

The input stays u = [F_z, M_y] = [F1 + F2, (F1 − F2) ℓ], the rotors' thrust and thrust
moment (eq. 1), so the law's mixer and its C twin are unchanged; the drag is the plant's:

    Ẍ = (sin θ F_z + H_X)/m,  Z̈ = (cos θ F_z + H_Z)/m − g,  θ̈ = (M_y + M_H)/J_y.

`jacobians_with_drag` gives A = ∂f/∂x, B = ∂f/∂u in closed form (tests check them against
the complex step and central differences). ω_i = √(F_i/k_T) has an infinite slope at
F_i = 0: there B is not finite, and a reference that needs F_i ≤ 0 is not flyable anyway.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.vehicle.params import Vehicle, check_positive


@dataclasses.dataclass(frozen=True)
class RotorDrag:
    """Rotor drag coefficients per rotor: k_d (in-plane, along b1) and k_z (along b3), in
    N/(rad/s · m/s) = kg/rad, and the thrust coefficient k_T (N/(rad/s)²) that gives the
    rotor speed from the thrust. The scenario's `aerodynamics: {rotor_drag: [k_d, k_z],
    thrust_coefficient: k_T}`."""

    k_d: float
    k_z: float
    thrust_coefficient: float

    def __post_init__(self):
        for name in ("k_d", "k_z"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise ValueError(f"rotor_drag.{name}: expected a finite number >= 0, got {value!r}")
        check_positive("aerodynamics", thrust_coefficient=self.thrust_coefficient)


def _numbers(a) -> np.ndarray:
    """As float, or complex (a complex step through f, as the tests take)."""
    a = np.asarray(a)
    return a if np.iscomplexobj(a) else a.astype(float, copy=False)


def rotor_speeds(thrust: np.ndarray, drag: RotorDrag) -> np.ndarray:
    """ω_i = √(max(F_i, 0)/k_T) from rotor thrusts (..., 2), in rad/s. Shape (..., 2)."""
    thrust = _numbers(thrust)
    return np.sqrt(np.where(thrust.real > 0, thrust, 0.0) / drag.thrust_coefficient)


def drag_wrench(x: np.ndarray, u: np.ndarray, vehicle: Vehicle, drag: RotorDrag) -> np.ndarray:
    """[H_X, H_Z, M_H]: the rotors' drag force (world frame, N) and moment about +y (N m) at
    states x (..., 6) with inputs u = [F_z, M_y] (..., 2). Shape (..., 3)."""
    x, u = _numbers(x), _numbers(u)
    arm = vehicle.arm
    thrust = np.stack([0.5 * u[..., 0] + 0.5 / arm * u[..., 1], 0.5 * u[..., 0] - 0.5 / arm * u[..., 1]], -1)
    w = rotor_speeds(thrust, drag)
    total, differ = w[..., 0] + w[..., 1], w[..., 1] - w[..., 0]
    s, c = np.sin(x[..., 4]), np.cos(x[..., 4])
    a1 = c * x[..., 1] - s * x[..., 3]
    a3 = s * x[..., 1] + c * x[..., 3]
    along_b1 = -drag.k_d * total * a1
    along_b3 = -drag.k_z * (total * a3 - arm * x[..., 5] * differ)
    out = np.empty(np.broadcast_shapes(x.shape[:-1], u.shape[:-1]) + (3,), dtype=np.result_type(x, u, float))
    out[..., 0] = along_b1 * c + along_b3 * s
    out[..., 1] = -along_b1 * s + along_b3 * c
    out[..., 2] = drag.k_z * arm * (a3 * differ - arm * x[..., 5] * total)
    return out


def state_derivative_with_drag(x: np.ndarray, u: np.ndarray, vehicle: Vehicle, drag: RotorDrag) -> np.ndarray:
    """xdot = f(x, u) of eq. (5) with the rotor drag above. Shape (..., 6)."""
    x, u = _numbers(x), _numbers(u)
    h = drag_wrench(x, u, vehicle, drag)
    theta, force = x[..., 4], u[..., 0]
    xdot = np.empty(h.shape[:-1] + (6,), dtype=h.dtype)
    xdot[..., 0] = x[..., 1]
    xdot[..., 1] = (np.sin(theta) * force + h[..., 0]) / vehicle.mass
    xdot[..., 2] = x[..., 3]
    xdot[..., 3] = (np.cos(theta) * force + h[..., 1]) / vehicle.mass - vehicle.gravity
    xdot[..., 4] = x[..., 5]
    xdot[..., 5] = (u[..., 1] + h[..., 2]) / vehicle.inertia
    return xdot


def jacobians_with_drag(x: np.ndarray, u: np.ndarray, vehicle: Vehicle,
                        drag: RotorDrag) -> tuple[np.ndarray, np.ndarray]:
    """A = ∂f/∂x, shape (..., 6, 6), and B = ∂f/∂u, shape (..., 6, 2), of
    state_derivative_with_drag at (x, u), in closed form (thrusts F_i > 0)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    m, J, arm, k_d, k_z = vehicle.mass, vehicle.inertia, vehicle.arm, drag.k_d, drag.k_z
    F1 = 0.5 * u[..., 0] + 0.5 / arm * u[..., 1]
    F2 = 0.5 * u[..., 0] - 0.5 / arm * u[..., 1]
    w1, w2 = np.sqrt(F1 / drag.thrust_coefficient), np.sqrt(F2 / drag.thrust_coefficient)
    # dω_i/dF_i = ω_i / (2 F_i); F1 = F_z/2 + M/(2ℓ), F2 = F_z/2 − M/(2ℓ).
    dw1, dw2 = w1 / (2 * F1), w2 / (2 * F2)
    dtotal_du = np.stack([0.5 * (dw1 + dw2), 0.5 / arm * (dw1 - dw2)], -1)     # dΩ/d[F_z, M]
    ddiffer_du = np.stack([0.5 * (dw2 - dw1), -0.5 / arm * (dw1 + dw2)], -1)   # d(ω2−ω1)/d[F_z, M]
    total, differ = w1 + w2, w2 - w1
    theta, q, force = x[..., 4], x[..., 5], u[..., 0]
    s, c = np.sin(theta), np.cos(theta)
    vx, vz = x[..., 1], x[..., 3]
    a1, a3 = c * vx - s * vz, s * vx + c * vz
    da1 = {1: c, 3: -s, 4: -a3}            # ∂a1/∂x_j (∂b1/∂θ = −b3)
    da3 = {1: s, 3: c, 4: a1}              # ∂a3/∂x_j (∂b3/∂θ = b1)
    p1 = -k_d * total * a1                 # the force along b1
    p3 = -k_z * (total * a3 - arm * q * differ)   # along b3
    A = np.zeros(lead + (6, 6))
    A[..., 0, 1] = A[..., 2, 3] = A[..., 4, 5] = 1.0
    for j in (1, 3, 4):
        dp1 = -k_d * total * da1[j]
        dp3 = -k_z * total * da3[j]
        A[..., 1, j] = (dp1 * c + dp3 * s) / m
        A[..., 3, j] = (-dp1 * s + dp3 * c) / m
        A[..., 5, j] = k_z * arm * da3[j] * differ / J
    # θ also turns b1, b3 themselves and the thrust:
    # ∂(p1 b1 + p3 b3 + F b3)/∂θ adds p1 ∂b1 + (p3 + F) ∂b3.
    A[..., 1, 4] += (-p1 * s + (p3 + force) * c) / m
    A[..., 3, 4] += (-p1 * c - (p3 + force) * s) / m
    dp3_dq = k_z * arm * differ
    A[..., 1, 5] = dp3_dq * s / m
    A[..., 3, 5] = dp3_dq * c / m
    A[..., 5, 5] = -k_z * arm * arm * total / J
    B = np.zeros(lead + (6, 2))
    for k in (0, 1):
        dp1 = -k_d * a1 * dtotal_du[..., k]
        dp3 = -k_z * (a3 * dtotal_du[..., k] - arm * q * ddiffer_du[..., k])
        B[..., 1, k] = (dp1 * c + dp3 * s) / m
        B[..., 3, k] = (-dp1 * s + dp3 * c) / m
        B[..., 5, k] = k_z * arm * (a3 * ddiffer_du[..., k] - arm * q * dtotal_du[..., k]) / J
    B[..., 1, 0] += s / m
    B[..., 3, 0] += c / m
    B[..., 5, 1] += 1.0 / J
    return A, B
