"""The one mixer: rotor thrusts [F1, F2] and the body input [F_z, M_y] (eqs. 1 and 6).

Rotor 1 sits at body x = -arm, rotor 2 at +arm, both pushing along body +z, so
F_z = F1 + F2 and M_y = (F1 - F2) arm (eq. 1), and its inverse (eq. 6)
F1 = F_z/2 + M_y/(2 arm), F2 = F_z/2 - M_y/(2 arm).
"""

from __future__ import annotations

import numpy as np


def mixer(arm: float) -> np.ndarray:
    """The matrix of eq. (6): [F1, F2] = M @ [F_z, M_y]. Shape (2, 2)."""
    return np.array([[0.5, 0.5 / arm], [0.5, -0.5 / arm]])


def thrust_from_input(u: np.ndarray, arm: float) -> np.ndarray:
    """Rotor thrusts [F1, F2] from [F_z, M_y] by eq. (6), elementwise (no BLAS). Shape (..., 2).

    Written out term by term, as the control law and its C twin compute it, so that
    every caller gets the same bits: F_i = M[i, 0] F_z + M[i, 1] M_y.
    """
    u = np.asarray(u, dtype=float)
    M = mixer(arm)
    thrust = np.empty(u.shape[:-1] + (2,))     # filled column by column (np.stack's cost, not its work)
    thrust[..., 0] = M[0, 0] * u[..., 0] + M[0, 1] * u[..., 1]
    thrust[..., 1] = M[1, 0] * u[..., 0] + M[1, 1] * u[..., 1]
    return thrust


def input_from_thrust(thrust: np.ndarray, arm: float) -> np.ndarray:
    """[F_z, M_y] from rotor thrusts by eq. (1). Shape (..., 2)."""
    thrust = np.asarray(thrust)
    return np.stack([thrust[..., 0] + thrust[..., 1], (thrust[..., 0] - thrust[..., 1]) * arm], -1)
