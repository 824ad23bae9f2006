"""The physics steps between a Python law's control steps in the flight computer's C loop.

The MPC (planquad.controllers.mpc) solves in Python at each control step (a tick) and the plant
holds its command for the `divisor − 1` physics steps between. `HeldFlightBatchLaw` runs a
RunningFlightComputer whose law is such a one (`held_between_ticks`) in the C loop of the built-in
flight computer (avionics.c, planquad.sim.native.flight) with `external` set: at a tick the C step
stops once the sensors and filters have run, with the state the law is given (`seen`); Python
calls the law there (RunningFlightComputer.decide, the Python path's own call) and hands the
command back; the C step goes on with it (the delay line, ZOH, motors, disturbances, records,
warnings, verdicts and metrics as for the built-in law) and every held step up to the next tick
in the same C call (planquad.sim.native.loop). The same operations as the Python loop
(SampledLoop._python_steps around RunningFlightComputer.step), bit for bit
(tests/sim/test_held_native.py).

The run's summary still says law "python" (the law is evaluated in Python), so its logs are those
the Python path writes; `replay --verify` re-simulates them here too (it maps a summary's "python"
to native=None for a law with no native twin: tests/experiments/test_verify_held.py).
"""

from __future__ import annotations

import numpy as np

from planquad.sim.native.flight import FlightBatchLaw


def not_held_because(law) -> str | None:
    """Why a running flight computer's steps between its law's ticks stay in Python, or None
    where HeldFlightBatchLaw can run them."""
    from planquad.avionics.flight_computer import RunningFlightComputer

    if not isinstance(law, RunningFlightComputer):
        return "not a flight computer"
    if not getattr(law.inner, "held_between_ticks", False):
        return f"{law.inner!r} is not a law called only at the control steps (held_between_ticks)"
    design = law.design
    if design.options.estimator is not None and design.options.estimator.numpy_solve:
        return ("the filter of a planquad 0.6.0-or-earlier log (numpy's LAPACK solve) runs in Python: "
                "no C twin can match its bits")
    if design.past_gains is not None:
        return "the discrete design's gains on the commands in flight (controller.gain: discrete) run in Python"
    return None


class HeldFlightBatchLaw(FlightBatchLaw):
    """FlightBatchLaw with its law's command from Python at each tick (law_turn)."""

    law_kind = "python"     # what Outcome.law (the summary's `law`) says: the law ran in Python

    def __init__(self, batch, plants, law):
        self.seen, self.ext_cmd, self.ext_u = np.zeros((len(plants), 6)), np.zeros((len(plants), 2)), \
            np.zeros((len(plants), 2))
        self.n_inner = len(law.inner_signals)
        self.inner_signals = np.zeros((len(plants), max(1, self.n_inner)))
        self.low = self.high = None
        super().__init__(batch, plants, law)
        c = self.flight
        c.external, c.pending = 1, -1
        for name in ("seen", "ext_cmd", "ext_u", "inner_signals"):
            setattr(c, name, self._pointer(name, getattr(self, name)))
        c.n_inner = self.n_inner
        self.state_cols = [int(i) for i in list(self.ctx.state_col)[:int(self.ctx.n_state)]]

    def fetch(self, fc) -> None:
        super().fetch(fc)
        self.flight.pending = -1          # a block boundary: no tick waiting
        if self.n_inner:
            self.inner_signals[:, :self.n_inner] = np.asarray(fc.inner_signals).reshape(self.n_inner, self.S).T

    def store(self, fc) -> None:
        super().store(fc)
        fc.inner_signals = self.inner_signals[:, :self.n_inner].T.copy()

    def load(self, **arrays) -> None:
        self.low, self.high = arrays["low"], arrays["high"]       # (2, S): the law's rotor range
        super().load(**arrays)

    def law_turn(self, k: int) -> bool:
        """Where step k of the block is a tick the C step stopped at (its sensors done): the law's
        command from the state seen, handed to the C step, and True; else False."""
        c = self.flight
        s = int(c.base.start) + k
        if int(c.pending) != s:
            return False
        fc, S = self.fc, self.S
        state = self.keep["state"]
        z = state[:, self.state_cols].T if self.state_cols else np.zeros((0, S))
        u, cmd = fc.decide(self.table, k, self.seen.T.copy(), z, low=self.low, high=self.high, step=s)
        self.ext_cmd[:] = np.asarray(cmd).reshape(2, S).T
        self.ext_u[:] = np.asarray(u).reshape(2, S).T
        m = len(fc.state_names)
        if m:
            self.zdot[:, :m] = np.asarray(fc.zdot).reshape(m, S).T
        if self.n_inner:
            self.inner_signals[:, :self.n_inner] = np.asarray(fc.inner_signals).reshape(self.n_inner, S).T
        return True

    def step(self, k: int) -> None:
        """Step k of the block (the per-step path, PLANQUAD_STEP_LOOP=python): at a tick, the law's turn first."""
        done = self._step(self.flight, k)
        if done == 2 and self.law_turn(k):
            done = self._step(self.flight, k)
        if done != 1:
            raise self.failure(k)
