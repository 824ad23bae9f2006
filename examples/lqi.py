"""An LQI controller written from scratch against planquad's public API only.

Designed here, not by planquad: the linearisation of the planar quadrotor about hover
(θ = 0, F = m g) augmented with the integrals of the X and Z errors, and one LQR gain
for the whole flight from the continuous algebraic Riccati equation (scipy). It
flies the scenario's reference with the paper's feedforward u_ff (the Reference
planquad hands every controller) and corrects with

    u = u_ff − K_x (x − x_ref) − K_i [∫e_X, ∫e_Z]

The two integrals are the controller's own states: it declares them, returns their
rates, and MuJoCo integrates them with the plant (RK4 in the continuous engine,
held per step with `controller.sampling: step`). They are also its logged signals.

    controller: {type: python, factory: "examples.lqi:make", params: {q_integral: 200}}
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are

from planquad import Command, factory


@factory      # a scenario (and a log of this controller) may name it: docs/api.md, "Trust"
class LQI:
    """One LQI gain about hover, K (2, 8) = R⁻¹ Bᵀ P of the integral-augmented hover model."""

    states = ("integral_e_x", "integral_e_z")
    signals = ("integral_e_x", "integral_e_z")

    def __init__(self, scenario, *, q: float = 10.0, r: float = 1.0, q_integral: float = 100.0):
        self.params = {"q": q, "r": r, "q_integral": q_integral}
        m, g, J, arm = (scenario.model.mass, scenario.model.gravity, scenario.model.inertia,
                        scenario.model.arm)
        A = np.zeros((8, 8))
        A[0, 1] = A[2, 3] = A[4, 5] = 1.0      # positions and angle integrate their rates
        A[1, 4] = g                            # d Ẍ / d θ at hover: tilting accelerates sideways
        A[6, 0] = A[7, 2] = 1.0                # the integrals of e_X and e_Z
        B = np.zeros((8, 2))
        B[3, 0], B[5, 1] = 1.0 / m, 1.0 / J
        Q = np.diag([q] * 6 + [q_integral] * 2)
        R = np.diag([r, r])
        P = solve_continuous_are(A, B, Q, R)
        self.K = np.linalg.solve(R, B.T @ P)   # (2, 8)
        self.mix = np.array([[0.5, 0.5 / arm], [0.5, -0.5 / arm]])

    def __call__(self, t, x, z, reference):
        """x (S, 6), z (S, 2) → rotor thrusts (S, 2), the integrals' rates (S, 2)."""
        e = x - reference.x_ref                               # (S, 6)
        u = reference.u_ff - e @ self.K[:, :6].T - z @ self.K[:, 6:].T
        return Command(u @ self.mix.T, state_rates=e[:, [0, 2]], signals=z)


@factory
def make(scenario, **params) -> LQI:
    """The factory a scenario names: controller: {type: python, factory: "examples.lqi:make"}."""
    return LQI(scenario, **params)
