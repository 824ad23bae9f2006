"""Weights that fit the vehicle: Bryson's rule from the scenario's own scales, softened
below the rotors' bandwidth.

    Q = diag(1/e_p², 0, 1/e_p², 0, 1/e_θ², 0),   R = diag(1/F_max², 1/M_max²)

e_p = 5 % of the reference's size (the larger side of the box its path spans over the
run; at least two arms, for a hover), e_θ = 0.2 rad; the velocities are left to the
LQR's own damping. F_max is the collective thrust the rotors have above hover
(2·thrust_max − m g with rotor limits, else m g), M_max the torque a rotor's margin
gives about the centre (ℓ·(thrust_max − m g/2), else ℓ m g/2). Then, while the design's
fastest closed-loop pole at hover is faster than half the rotors' bandwidth (1/(2 T1),
T1 the plant's rotor lag) or a tenth of the physics rate, R is raised fourfold.

Everything here is a ratio of the scenario's own scales, so a change of units (metres to
centimetres) gives the same closed loop (tests/controllers/test_bryson.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.controllers.riccati import gain_from_riccati, solve_care
from planquad.controllers.weights import LqrWeights
from planquad.errors import DesignError
from planquad.vehicle.dynamics import jacobians
from planquad.vehicle.params import Vehicle

POSITION_FRACTION = 0.05      # e_p as a fraction of the reference's size
ATTITUDE_ERROR = 0.2          # rad
LAG_FRACTION = 0.5            # the fastest pole at most this times 1/T1
STEP_FRACTION = 0.1           # ... and this times the physics rate 1/h
SOFTENING = 4.0               # R's factor per softening step
MAX_SOFTENING = 40


@dataclasses.dataclass(frozen=True)
class DerivedWeights:
    """The weights and where they came from (what `planquad check` prints)."""

    weights: LqrWeights
    size: float                # m, the reference's size
    position_error: float      # e_p, m
    thrust_margin: float       # F_max, N
    torque_margin: float       # M_max, N m
    softened: int              # times R was raised fourfold
    bandwidth: float           # rad/s, the fastest closed-loop pole at hover


def fastest_pole(vehicle: Vehicle, Q: np.ndarray, R: np.ndarray) -> float:
    """|λ|max of A − BK of the hover linearisation with the LQR of Q (6, 6), R (2, 2), rad/s."""
    A, B = jacobians(np.zeros((1, 6)), np.array([[vehicle.mass * vehicle.gravity, 0.0]]), vehicle)
    K = gain_from_riccati(B, solve_care(A, B, Q, R), R)
    return float(np.abs(np.linalg.eigvals(A[0] - B[0] @ K[0])).max())


def derived_weights(trajectory, vehicle: Vehicle, *, duration: float, timestep: float,
                    thrust_max: float | None, lag: float | None,
                    Q: tuple | None = None, R: tuple | None = None) -> DerivedWeights:
    """Bryson's weights for what the scenario leaves out (Q, R given: kept as they are).
    thrust_max: the rotors' upper limit (N, None: none); lag: the rotors' time constant (s)."""
    t = np.linspace(0.0, duration, 1001)
    path = trajectory.flat(t, 0)[..., 0]                          # (n, 2) X_d, Z_d
    span = float(np.max(path.max(axis=0) - path.min(axis=0)))
    size = max(span, 2.0 * vehicle.arm)
    e_p = POSITION_FRACTION * size
    hover = vehicle.mass * vehicle.gravity
    F_max = 2 * thrust_max - hover if thrust_max is not None and 2 * thrust_max > hover else hover
    M_max = vehicle.arm * (thrust_max - hover / 2 if thrust_max is not None and thrust_max > hover / 2
                           else hover / 2)
    with np.errstate(over="ignore", divide="ignore", under="ignore"):    # checked below (arm 1e-320: 1/0)
        inverse = 1.0 / np.square(np.array([e_p, ATTITUDE_ERROR, F_max, M_max], dtype=float))
    Q_diag = np.array(Q if Q is not None else (inverse[0], 0.0, inverse[0], 0.0, inverse[1], 0.0))
    R_diag = np.array(R if R is not None else inverse[2:])
    if not (np.isfinite(Q_diag).all() and np.isfinite(R_diag).all() and (R_diag > 0).all()):
        # Rotor limits or a vehicle so large that 1/F_max² or 1/M_max² leaves the floats (thrust_max
        # 1e308, motors' k_T ω_max² overflowing): no weight to derive from them.
        raise DesignError(f"Q = 1/error², R = 1/margin² leave the floats (position error {e_p:g} m, thrust "
                          f"margin {F_max:g} N, torque margin {M_max:g} N m)")
    limit = min(LAG_FRACTION / lag if lag else np.inf, STEP_FRACTION / timestep)
    softened, bandwidth = 0, fastest_pole(vehicle, np.diag(Q_diag), np.diag(R_diag))
    while R is None and bandwidth > limit and softened < MAX_SOFTENING:
        R_diag = R_diag * SOFTENING
        softened += 1
        bandwidth = fastest_pole(vehicle, np.diag(Q_diag), np.diag(R_diag))
    return DerivedWeights(LqrWeights(Q=tuple(map(float, Q_diag)), R=tuple(map(float, R_diag))), size, e_p,
                          F_max, M_max, softened, bandwidth)
