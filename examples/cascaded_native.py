"""examples/cascaded.py written the compiled way: the same law, at native speed.

The law is one function for one vehicle on scalars (`kernel`), that planquad compiles
with numba and calls from C inside MuJoCo's control callback (continuous runs) and
between `Batch.step` calls (sweeps), with no Python in the loop (docs/api.md, "A
controller at native speed"). Its operations are those of examples/cascaded.py in the
same order, so the two give the same bits (tests/controllers/test_compiled.py).

    planquad compare scenarios/case_b.yaml -o logs/cmp --controllers paper,examples.cascaded_native:make
"""

from __future__ import annotations

import math

import numpy as np

from planquad import NativeController, factory


def kernel(t, x, z, flat, x_ref, u_ff, c, thrust, zdot, signals):
    """Position PD -> thrust vector -> attitude PD on theta, for one vehicle.

    x (6,), flat (2, 5), x_ref (6,); c = [mass, gravity, inertia, arm, kp, kd, k_theta, k_omega]
    -> thrust (2,) rotor thrusts [F1, F2]; signals (2,) [theta_desired, thrust_total].
    """
    mass, gravity, inertia, arm = c[0], c[1], c[2], c[3]
    kp, kd, k_theta, k_omega = c[4], c[5], c[6], c[7]
    accel_x = flat[0, 2] + kp * (flat[0, 0] - x[0]) + kd * (flat[0, 1] - x[1])
    accel_z = flat[1, 2] + kp * (flat[1, 0] - x[2]) + kd * (flat[1, 1] - x[3])
    force_x = mass * (accel_x + 0.0)             # as cascaded.py: m (a + [0, g])
    force_z = mass * (accel_z + gravity)
    theta_desired = math.atan2(force_x, force_z)
    theta, omega = x[4], x[5]
    total = force_x * math.sin(theta) + force_z * math.cos(theta)
    torque = inertia * (k_theta * (theta_desired - theta) + k_omega * (x_ref[5] - omega))
    thrust[0] = total / 2 + torque / (2 * arm)
    thrust[1] = total / 2 - torque / (2 * arm)
    signals[0] = theta_desired
    signals[1] = total


@factory      # a scenario (and a log of this controller) may name it: docs/api.md, "Trust"
class CascadedNative(NativeController):
    """examples.cascaded.Cascaded as a compiled controller. Gains in SI (1/s², 1/s)."""

    signals = ("theta_desired", "thrust_total")
    kernel = kernel

    def __init__(self, scenario, *, kp: float = 4.0, kd: float = 3.0, k_theta: float = 60.0,
                 k_omega: float = 14.0):
        self.params = {"kp": kp, "kd": kd, "k_theta": k_theta, "k_omega": k_omega}
        vehicle = scenario.model                      # the nominal model: what the law believes
        self.constants = np.array([vehicle.mass, vehicle.gravity, vehicle.inertia, vehicle.arm,
                                   kp, kd, k_theta, k_omega], dtype=float)


@factory
def make(scenario, **params) -> CascadedNative:
    """The factory a scenario names: controller: {type: python, factory: "examples.cascaded_native:make"}."""
    return CascadedNative(scenario, **params)
