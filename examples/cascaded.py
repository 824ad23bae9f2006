"""A nonlinear cascaded controller, written against planquad's public API only.

The planar analogue of the geometric SE(3) controller of Lee, Leok and McClamroch
(2010): an outer PD loop on position asks for an acceleration, which sets the
thrust vector F = m (a_ref + K_p e_p + K_d e_v + g e_z); the vehicle is then
steered to point its thrust along F by an inner PD loop on the tilt,
M = J (θ̈_ref + k_θ (θ_d − θ) + k_ω (θ̇_ref − θ̇)), with the collective thrust the
projection of F on the body axis. Nothing is linearised and no Riccati equation is
solved: it is a different law from the paper's, flown by the same harness.

    planquad compare scenarios/case_b.yaml -o logs/cmp --controllers paper,examples.cascaded:make
"""

from __future__ import annotations

import numpy as np

from planquad import Command, factory


@factory      # a scenario (and a log of this controller) may name it: docs/api.md, "Trust"
class Cascaded:
    """Position PD → thrust vector → attitude PD on θ. Gains in SI (1/s², 1/s)."""

    signals = ("theta_desired", "thrust_total")

    def __init__(self, scenario, *, kp: float = 4.0, kd: float = 3.0, k_theta: float = 60.0,
                 k_omega: float = 14.0):
        self.params = {"kp": kp, "kd": kd, "k_theta": k_theta, "k_omega": k_omega}
        vehicle = scenario.model                      # the nominal model: what the law believes
        self.mass, self.gravity, self.inertia, self.arm = (vehicle.mass, vehicle.gravity,
                                                           vehicle.inertia, vehicle.arm)

    def __call__(self, t, x, z, reference):
        """x (S, 6) → rotor thrusts (S, 2)."""
        kp, kd, k_theta, k_omega = self.params.values()
        flat = reference.flat                        # (2, 5): X_d, Z_d and derivatives 0..4
        e_pos = flat[:, 0] - x[:, [0, 2]]            # (S, 2)
        e_vel = flat[:, 1] - x[:, [1, 3]]
        accel = flat[:, 2] + kp * e_pos + kd * e_vel  # the acceleration asked for
        force = self.mass * (accel + [0.0, self.gravity])          # thrust vector, world frame
        theta_desired = np.arctan2(force[:, 0], force[:, 1])        # tilt that points the thrust along it
        theta, omega = x[:, 4], x[:, 5]
        thrust = force[:, 0] * np.sin(theta) + force[:, 1] * np.cos(theta)   # along the body axis
        torque = self.inertia * (k_theta * (theta_desired - theta) + k_omega * (reference.x_ref[5] - omega))
        rotors = np.stack([thrust / 2 + torque / (2 * self.arm), thrust / 2 - torque / (2 * self.arm)], axis=1)
        return Command(rotors, signals=np.stack([theta_desired, thrust], axis=1))


@factory
def make(scenario, **params) -> Cascaded:
    """The factory a scenario names: controller: {type: python, factory: "examples.cascaded:make"}."""
    return Cascaded(scenario, **params)
