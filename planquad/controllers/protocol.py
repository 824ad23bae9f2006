"""The controller seam: what a control law must be for planquad's engines to fly it.

A controller is any object that, called with the time, the states of S vehicles,
its own states and the reference, returns the rotor thrust commands:

    class MyLaw:
        states = ("integral_z",)           # its own states, integrated by MuJoCo (optional)
        signals = ("e_z",)                 # values to log per step, e.g. for Foxglove (optional)

        def __init__(self, scenario, *, gain=2.0):  # the factory: gets the Scenario and params
            self.params = {"gain": gain}   # what the log records, and replay passes back

        def initial_states(self, x0):      # z(0), shape (len(states),) (optional: zeros)
            return np.zeros(1)

        def __call__(self, t, x, z, reference):
            e_z = x[:, 2] - reference.x_ref[2]
            thrust = ...                   # (S, 2) rotor thrusts [F1, F2] in N
            return Command(thrust, state_rates=e_z[:, None], signals=e_z[:, None])

What it returns has one shape rule in every engine and for every S, S = 1 included:
thrust (S, 2), state_rates (S, len(states)), signals (S, len(signals)), one row per
vehicle of x (planquad.controllers.python_law.checked_output; a (2,) thrust is refused).
It needs no `__eq__` and no registration: a scenario carries the object and compares it
by identity (planquad.scenario.objects).

It flies in the continuous engine (called at every RK4 stage, S = 1), in the
sampled engine (`controller.sampling: step`, once per physics step, S plants at
once in a sweep), is logged (its identity, parameters and signals), replayed bit
for bit, compared and swept like the built-in law. The built-in tabulated law
(planquad.controllers.tracking) is one implementation of the engines' side of
this seam with a native fast path; planquad.controllers.python_law adapts any
object of this protocol to the same side.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np


@dataclasses.dataclass(frozen=True)
class Reference:
    """The reference at one time, the same for every sample: the flat outputs and the
    nominal inversion (eqs. 11, 17, 20) of the scenario's `model:`.

    t: s; flat (2, 5): X_d, Z_d and their derivatives 0..4; x_ref (6,); u_ff (2,) [F_z, M_y].
    """

    t: float
    flat: np.ndarray
    x_ref: np.ndarray
    u_ff: np.ndarray


@dataclasses.dataclass(frozen=True)
class Command:
    """What a controller returns: thrust (S, 2) rotor commands [F1, F2] in N; state_rates
    (S, m): the time derivatives of its states (None: no states); signals (S, k): values
    to log, in the order of its `signals` (None: none)."""

    thrust: np.ndarray
    state_rates: np.ndarray | None = None
    signals: np.ndarray | None = None


@runtime_checkable
class Controller(Protocol):
    """A control law: `controller(t, x, z, reference) -> Command` (or the thrust alone).

    t: float, s; x: (S, 6) the states the law sees [X, Ẋ, Z, Ż, θ, θ̇] (with any sensor
    noise); z: (S, m) its own states; reference: a Reference. Optional attributes:
    `states` and `signals` (tuples of names), `params` (a JSON-able dict), and the
    method `initial_states(x0)` -> (m,).
    """

    def __call__(self, t: float, x: np.ndarray, z: np.ndarray, reference: Reference): ...
