"""The law as a flight computer runs it: at its own rate, a latency late, from sensors.

    every `divisor` physics steps (t_k = k·T, T the control period):
        x̂_k   = the estimate (an EKF over the measurements), the measurements themselves,
                or the true state (no sensors)
        u_k   = the law at t_k from x̂_k, the built-in law's feedforward taken at t_k + D (the
                reference is known ahead: the command is for the time it lands), minus the discrete
                design's gains on the commands still in flight (controller.gain: discrete)
    the command u_k acts over [t_k + D, t_{k+1} + D), D = delay_steps physics steps;
    before the first one lands, the rotors hold the initial command.

`FlightComputer` is the design (what a scenario's controller, sensors and estimator
say); `bind` makes the running computer of one SampledLoop (S samples, their own
sensors), which the sampled engine steps like any law. Logged per step (signals):
when the applied command was computed, whether one was computed at this step, the
measurements held, the estimate, its variances and its NEES against the truth.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from planquad.avionics.estimator import EstimatorOptions, ExtendedKalmanFilter
from planquad.avionics.sensors import CHANNELS, COMPONENT_NAMES, SensorBank, Sensors
from planquad.controllers.tracking import TrackingLaw
from planquad.vehicle.mixer import input_from_thrust, mixer


@dataclasses.dataclass(frozen=True)
class FlightComputerOptions:
    """Control rate and latency in physics steps, and the estimator (None: none)."""

    divisor: int = 1                 # physics steps per control update
    delay_steps: int = 0             # physics steps from a measurement to its command acting
    estimator: EstimatorOptions | None = None


class FlightComputer:
    """A law (TrackingLaw, PythonLaw) run as a flight computer. `past_gains`: the discrete
    design's gains on the commands in flight (planquad.controllers.discrete.DiscreteGains.past),
    or None."""

    def __init__(self, inner, options: FlightComputerOptions, *, timestep: float, sensors: Sensors | None,
                 past_gains=None):
        self.inner, self.options, self.h = inner, options, timestep
        self.sensors = sensors if sensors else None
        self.past_gains = past_gains
        estimator = options.estimator
        # The gyro's bias is a state of the filter where a rate channel measures (not in the
        # filters of planquad 0.5.0 and earlier, whose logs set process_noise).
        self.estimates_gyro_bias = (estimator is not None and estimator.gyro_bias and estimator.process_noise is None
                                    and self.sensors is not None and self.sensors.rate is not None)
        names = ["command_time", "command_computed"]
        if self.sensors is not None:
            names += [f"measured_{COMPONENT_NAMES[i]}" for n in self.sensors.channels() for i in CHANNELS[n]]
        if options.estimator is not None:
            names += [f"estimate_{c}" for c in COMPONENT_NAMES] + [f"variance_{c}" for c in COMPONENT_NAMES]
            names += ["nees"]
            if self.estimates_gyro_bias:
                names += ["estimate_gyro_bias", "variance_gyro_bias"]
            if estimator.model_error:
                names += [f"{kind}_{c}" for kind in ("estimate", "variance")
                          for c in ("thrust_scale", "accel_X", "accel_Z", "torque_scale")]
        self.own_signals = tuple(names)
        self.signal_names = self.own_signals + tuple(inner.signal_names)

    @property
    def not_native_because(self) -> str | None:
        """Why its loop runs in Python, or None: the sampled engine may run it in C
        (planquad/sim/native/avionics.c). Every reason falls back to the Python loop, said here."""
        if type(self.inner) is not TrackingLaw:
            return (f"{self.inner!r} as a flight computer's law runs in Python (the native loop "
                    f"drives the built-in law only)")
        if self.options.estimator is not None and self.options.estimator.numpy_solve:
            return ("the filter of a planquad 0.6.0-or-earlier log (numpy's LAPACK solve) runs in Python: "
                    "no C twin can match its bits")
        if self.past_gains is not None:
            return ("the discrete design's gains on the commands in flight (controller.gain: discrete) "
                    "run in Python")
        return None

    @property
    def native(self) -> bool:
        return self.not_native_because is None

    def __getattr__(self, name):         # the law's description: nominal, gains, state_names, ...
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def __repr__(self) -> str:
        return f"FlightComputer({self.inner!r}, {self.options})"

    def bind(self, sensors: list[Sensors | None], x0: np.ndarray) -> "RunningFlightComputer":
        """The running computer of S samples (their sensors; None: the design's), from x0 (S, 6)."""
        return RunningFlightComputer(self, [s if s is not None else self.sensors for s in sensors], x0)


def _initial_commands(law, x0: np.ndarray) -> np.ndarray:
    """Each sample's first rotor command (law.initial_command) from its x0 (S, 6). Shape (2, S).
    The paper's law (a pure function of x0) is evaluated once where every sample starts alike
    (a sweep's group: one start), the same numbers; any other law once per sample, as it asks."""
    if type(law) is TrackingLaw and len(x0) > 1 and (x0 == x0[0]).all():
        return np.repeat(law.initial_command(x0[0])[:, None], len(x0), axis=1)
    return np.stack([law.initial_command(x) for x in x0], axis=1)


class RunningFlightComputer:
    """One loop's flight computer: its sensors, estimator, commands in flight. The law interface
    of the engines (tabulate, step, initial_command, ...). `native`: the sampled engine may run
    its C twin (planquad/sim/native/avionics.c, planquad.sim.native.flight), which then holds
    the running state (`twin`); otherwise `not_native_because` says why it runs in Python."""

    twin = None         # the native loop holding the running state, while one does

    def __init__(self, design: FlightComputer, sensors: list[Sensors | None], x0: np.ndarray):
        self.design, self.inner, self.h = design, design.inner, design.h
        self.divisor, self.delay = design.options.divisor, design.options.delay_steps
        self.S = len(sensors)
        if hasattr(type(self.inner), "bind"):     # a law with a loop's own state (the MPC's solvers)
            self.inner = self.inner.bind(self.S)
        self.signal_names, self.state_names = design.signal_names, design.state_names
        self.logged_states = getattr(design.inner, "logged_states", ())
        self.nominal = design.inner.nominal
        x0 = np.broadcast_to(np.asarray(x0, dtype=float), (self.S, 6))
        self.sensors = SensorBank(sensors, self.h) if design.sensors is not None else None
        self.filter = None
        if design.options.estimator is not None:
            std = {n: self.sensors.std[n] for n in self.sensors.names}
            # The filter starts from where the flight was planned to start (the reference),
            # not from the truth it cannot know.
            start = self.inner.tabulate(0.0, self.h, 1, per_step=1).x_ref[0]
            walk = self.sensors.walk["rate"][0] if design.estimates_gyro_bias else None      # (S,)
            self.filter = ExtendedKalmanFilter(design.options.estimator, self.nominal, self.h,
                                               np.broadcast_to(start, (self.S, 6)), std, gyro_walk=walk)
        self.mix = mixer(self.nominal.arm)
        self.in_flight: collections.deque = collections.deque()   # (apply step, cmd, u, time)
        first = _initial_commands(self.inner, x0)                                  # (2, S)
        self.applied = (first, input_from_thrust(first.T, self.nominal.arm).T, -1.0)
        # The rotors' thrust as the filter models their lag (estimator.rotor_time_constant): from
        # the first command's steady state, as the plant's rotors start. None: thrust = command.
        lag = design.options.estimator.rotor_time_constant if design.options.estimator is not None else None
        self.lag = lag
        self.rotor_thrust = first.copy() if lag is not None else None
        self.zdot = np.zeros((len(self.state_names), self.S))
        self.inner_signals = np.zeros((len(self.inner.signal_names), self.S))
        self.past = collections.deque(maxlen=max(1, getattr(design.past_gains, "p", 0)))   # δu_{k-1}, ...
        self._landing_u_ff: np.ndarray | None = None     # (n, 2) this block's, by tabulate

    @property
    def not_native_because(self) -> str | None:
        """Why this loop runs in Python, or None where its C twin can run it."""
        return self.design.not_native_because

    @property
    def native(self) -> bool:
        return self.not_native_because is None

    def initial_states(self, x0):
        return self.inner.initial_states(x0)

    def initial_command(self, x0):
        return self.inner.initial_command(x0)

    def tabulate(self, t0: float, dt: float, n: int, *, per_step: int = 1):
        table = self.inner.tabulate(t0, dt, n, per_step=per_step)
        self._landing_u_ff = table.u_ff
        if self.delay and hasattr(self.inner, "reference"):
            # The built-in law's feedforward where each command will act: the same grid, delay
            # steps later (past the trajectory's end, its end). A user's controller gets the
            # reference at t_k and handles its latency itself.
            t = (round(t0 / dt) + self.delay + np.arange(n)) * dt
            t = np.minimum(t, getattr(self.inner.trajectory, "t_end", np.inf))
            self._landing_u_ff = self.inner.reference(t)[2]
        return table

    def step(self, table, j: int, x: np.ndarray, z: np.ndarray, *, low, high, noise=None, step=None):
        """One physics step: x (6, S) the true state. Returns (u, cmd, zdot, signals) applied."""
        s = int(step)
        sensed = x if noise is None else x + np.asarray(noise).reshape(6, -1)
        measured = self.sensors.measure(s, sensed) if self.sensors is not None else {}
        if self.filter is not None:
            if s > 0:
                self.filter.predict(self._held_input(low, high))
            for name, value in measured.items():
                self.filter.update(name, value)
            if not (np.isfinite(self.filter.x).all() and np.isfinite(self.filter.P).all()):
                # A covariance that overflows (a density of 1e308) would hand the law NaN and its
                # commands NaN, while the run went on as "completed": the run stops here instead.
                raise filter_failure(s, self.h)
        computed = s % self.divisor == 0
        if computed:
            u, cmd = self.decide(table, j, self._seen(sensed, table, j), z, low=low, high=high, step=s)
            self.in_flight.append((s + self.delay, cmd, u, float(table.t[j])))
        while self.in_flight and self.in_flight[0][0] <= s:
            _, cmd, u, when = self.in_flight.popleft()
            self.applied = (cmd, u, when)
        cmd, u, when = self.applied
        own = [np.full(self.S, when), np.full(self.S, 1.0 if computed else 0.0)]
        if self.sensors is not None:
            own += [row for n in self.sensors.names for row in self.sensors.latest[n]]
        if self.filter is not None:
            variances = np.diagonal(self.filter.P, axis1=1, axis2=2).T
            own += list(self.filter.x[:, :6].T) + list(variances[:6])
            own.append(self.filter.nees(x.T))
            if self.filter.bias:
                own += [self.filter.x[:, 6], variances[6]]
            if self.filter.accel is not None:
                a = self.filter.accel
                own += [self.filter.x[:, a + i] for i in range(4)] + [variances[a + i] for i in range(4)]
        signals = np.vstack([np.array(own), self.inner_signals]) if len(self.inner_signals) else np.array(own)
        return u, cmd, self.zdot, signals

    def decide(self, table, j: int, seen: np.ndarray, z: np.ndarray, *, low, high, step: int):
        """The law's command at the control step `step` (row j of the block's table) from the state
        seen (6, S): (u, cmd) (2, S) each; the law's rates and signals held in zdot, inner_signals.
        Called by step() here and, where the steps between run in C, by planquad.sim.native.held."""
        landing = self._landing_u_ff[j]
        row = _row(table, j, u_ff=landing)
        u, cmd, zdot, signals = self.inner.step(row, 0, seen, z, low=low, high=high, step=step)
        if self.design.past_gains is not None:
            u, cmd = self._compensate(u, cmd, float(table.t[j]), landing)
        self.zdot, self.inner_signals = zdot, signals
        return u, cmd

    def _held_input(self, low, high) -> np.ndarray:
        """[F, M] (S, 2) the rotors were commanded over the last step, within their range; with a
        rotor lag T1 the thrust's exact mean over the step, each rotor's thrust T moving toward
        the held command c as c + (T − c) e^{−t/T1}."""
        cmd = np.clip(self.applied[0], np.asarray(low).reshape(2, -1), np.asarray(high).reshape(2, -1))
        if self.lag is not None:
            decay = math.exp(-self.h / self.lag)
            start = self.rotor_thrust
            mean = cmd + (start - cmd) * (self.lag / self.h * (1.0 - decay))
            self.rotor_thrust = cmd + (start - cmd) * decay
            cmd = mean
        return input_from_thrust(cmd.T, self.nominal.arm)

    def _seen(self, sensed: np.ndarray, table, j: int) -> np.ndarray:
        """The state the law is given (6, S): the estimate; or, with sensors and no estimator,
        each measured component as last measured (Ẋ, Ż from the last two positions; the
        reference's before there are two), the rest true; or the truth."""
        if self.filter is not None:
            return self.filter.x[:, :6].T.copy()
        seen = sensed.copy()
        if self.sensors is None:
            return seen
        for name in self.sensors.names:
            seen[list(CHANNELS[name])] = self.sensors.latest[name]
        if "position" in self.sensors.names:
            previous = self.sensors.previous["position"]
            period = self.sensors.divisors["position"] * self.h
            with np.errstate(invalid="ignore"):
                rate = (self.sensors.latest["position"] - previous) / period
            # Per sample: one whose last two positions are not both numbers (before its second
            # measurement) takes the reference's velocity; the others are not affected by it.
            missing = np.isnan(previous).any(axis=0)
            seen[[1, 3]] = np.where(missing, table.x_ref[j, [1, 3], None], rate)
        return seen

    def _compensate(self, u, cmd, t: float, u_ff_landing: np.ndarray):
        """u − Σ_j Ku_j δu_{k−j}: the discrete design's term on the commands still in flight."""
        p = self.design.past_gains.p
        if p == 0:
            return u, cmd
        gains = self.design.past_gains.past(np.array([t]))[0]          # (2, 2p)
        correction = np.zeros_like(u)
        for j, du in enumerate(self.past):
            K = gains[:, 2 * j:2 * j + 2]
            correction = correction + K[:, 0:1] * du[0] + K[:, 1:2] * du[1]
        u = u - correction
        cmd = self.mix[:, 0:1] * u[0] + self.mix[:, 1:2] * u[1]
        self.past.appendleft(u - u_ff_landing.reshape(2, 1))
        return u, cmd

    def state(self) -> dict[str, np.ndarray]:
        """What goes on from a checkpoint at a block boundary (npz-able arrays)."""
        if self.twin is not None:      # the native loop holds the running state
            self.twin.store(self)
        flight = list(self.in_flight)
        out = {"applied.cmd": self.applied[0], "applied.u": self.applied[1],
               "applied.time": np.array(self.applied[2]), "zdot": self.zdot, "signals": self.inner_signals,
               "in_flight.step": np.array([f[0] for f in flight], dtype=np.int64),
               "in_flight.cmd": np.array([f[1] for f in flight]).reshape(len(flight), 2, self.S),
               "in_flight.u": np.array([f[2] for f in flight]).reshape(len(flight), 2, self.S),
               "in_flight.time": np.array([f[3] for f in flight], dtype=float),
               "past": np.array(list(self.past)).reshape(len(self.past), 2, self.S)}
        if self.rotor_thrust is not None:
            out["rotor_thrust"] = self.rotor_thrust.copy()
        if self.sensors is not None:
            out.update({f"sensors.{k}": v for k, v in self.sensors.state().items()})
        if hasattr(self.inner, "set_state"):
            out.update({f"inner.{k}": v for k, v in self.inner.state().items()})
        if self.filter is not None:
            out.update({f"filter.{k}": v for k, v in self.filter.state().items()})
        return out

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        self.applied = (state["applied.cmd"].copy(), state["applied.u"].copy(), float(state["applied.time"]))
        self.zdot, self.inner_signals = state["zdot"].copy(), state["signals"].copy()
        self.in_flight = collections.deque(
            (int(step), cmd.copy(), u.copy(), float(when)) for step, cmd, u, when in zip(
                state["in_flight.step"], state["in_flight.cmd"], state["in_flight.u"], state["in_flight.time"]))
        self.past = collections.deque((du.copy() for du in state["past"]), maxlen=self.past.maxlen)
        if self.rotor_thrust is not None:
            self.rotor_thrust = state["rotor_thrust"].copy()
        if self.sensors is not None:
            self.sensors.set_state({k[len("sensors."):]: v for k, v in state.items() if k.startswith("sensors.")})
        if hasattr(self.inner, "set_state"):
            self.inner.set_state({k[len("inner."):]: v for k, v in state.items() if k.startswith("inner.")})
        if self.filter is not None:
            self.filter.set_state({k[len("filter."):]: v for k, v in state.items() if k.startswith("filter.")})
        if self.twin is not None:
            self.twin.fetch(self)


def filter_failure(step: int, h: float):
    """The ControllerError of a filter whose state or covariance is not finite at a step (either path)."""
    from planquad.errors import ControllerError

    return ControllerError(f"the estimator's state or covariance is not finite at step {step} "
                           f"(t = {step * h:.4f} s): check estimator.process_noise_density, "
                           f"model_error_density, initial_std and the sensors' std")


def _row(table, j: int, *, u_ff: np.ndarray):
    """Row j of a LawTable as a one-row table, its feedforward replaced."""
    one = lambda a: None if a is None else a[j:j + 1]        # noqa: E731
    # Built directly (every field given): dataclasses.replace's walk over the fields cost a third
    # more, once a control period.
    return type(table)(float(table.t[j]), table.dt, table.t[j:j + 1], one(table.flat), one(table.x_ref),
                       u_ff.reshape(1, 2), one(table.K), one(table.kappa), one(table.dx_ref_dg),
                       one(table.du_ff_dg), one(table.p_zdot))
