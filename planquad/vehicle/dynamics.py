"""The planar quadrotor's equations of motion, eq. (5), and their Jacobians.

State x = [X, Xdot, Z, Zdot, theta, thetadot], input u = [F_z, M_y]. All functions
are vectorised over leading axes: x has shape (..., 6), u shape (..., 2).
The Jacobians correct the paper's eq. (27) (docs/architecture.md, the paper's errata).
"""

from __future__ import annotations

import numpy as np

from planquad.vehicle.params import Vehicle


def state_derivative(x: np.ndarray, u: np.ndarray, vehicle: Vehicle) -> np.ndarray:
    """xdot = f(x, u) of eq. (5). Shape (..., 6)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    theta, force = x[..., 4], u[..., 0]
    xdot = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (6,)))
    xdot[..., 0] = x[..., 1]
    xdot[..., 1] = np.sin(theta) * force / vehicle.mass
    xdot[..., 2] = x[..., 3]
    xdot[..., 3] = np.cos(theta) * force / vehicle.mass - vehicle.gravity
    xdot[..., 4] = x[..., 5]
    xdot[..., 5] = u[..., 1] / vehicle.inertia
    return xdot


def jacobians(x: np.ndarray, u: np.ndarray, vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """A = df/dx, shape (..., 6, 6), and B = df/du, shape (..., 6, 2), at (x, u)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    sin, cos = np.sin(x[..., 4]), np.cos(x[..., 4])
    force_per_mass = u[..., 0] / vehicle.mass
    A = np.zeros(lead + (6, 6))
    A[..., 0, 1] = A[..., 2, 3] = A[..., 4, 5] = 1.0
    A[..., 1, 4] = cos * force_per_mass       # d Xddot / d theta (eq. 27 has a 1 at [1, 1] and the wrong entry)
    A[..., 3, 4] = -sin * force_per_mass      # d Zddot / d theta
    B = np.zeros(lead + (6, 2))
    B[..., 1, 0] = sin / vehicle.mass
    B[..., 3, 0] = cos / vehicle.mass
    B[..., 5, 1] = 1.0 / vehicle.inertia
    return A, B
