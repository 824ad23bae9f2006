"""The flight computer's loop driven from C (avionics.c) in the sampled engine.

`FlightBatchLaw` is the twin of SampledLoop's Python steps for a
planquad.avionics.flight_computer.RunningFlightComputer whose `native` is true (the built-in
law, no discrete design's past gains; the EKF's C twin, ekf.c, in the same unit):
planquad_flight_step measures, filters, decides, queues and applies the commands of every
sample, and records what the Python path records (the steps and every signal in
`signal_names`), bit for bit. The sensors' standard normals
(counter-based Philox draws, Box-Muller: planquad.avionics.sensors._normals) are drawn in C
per measurement from each sample's seed (no table, nothing drawn in Python).

While it runs, the loop's state (the sensors' biases and last measurements, the commands in
flight and acting, the law's held rates, the filter's x̂ and P and its rotor thrusts) lives in this object's arrays; the running flight
computer's state() and set_state() go through store() and fetch(), so checkpoints read and
restore the same dictionary in either path.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from planquad.avionics.flight_computer import filter_failure
from planquad.avionics.sensors import CHANNELS
from planquad.sim.native import NativeBatchLaw, load, set_params
from planquad.sim.native.ekf import set_filter


PER_THREAD = 128         # samples a thread must have before a step is split (thread start ~20 us)


class FlightBatchLaw(NativeBatchLaw):
    """The sampled engine's per-step work for a native RunningFlightComputer, in C."""

    def __init__(self, batch, plants, law):
        self.module = load()
        self.flight = self._new_flight()
        self.fc = law
        super().__init__(batch, plants, law)
        c, S = self.flight, self.S
        self.h = float(law.h)       # the flight computer's own step, as its Python loop computes with
        c.divisor, c.delay = int(law.divisor), int(law.delay)
        c.capacity = int(law.delay) // int(law.divisor) + 2       # in flight, and one arriving
        self.flight_step = np.zeros(c.capacity, dtype=np.int64)
        self.flight_time = np.zeros(c.capacity)
        self.flight_cmd, self.flight_u = np.zeros((c.capacity, S, 2)), np.zeros((c.capacity, S, 2))
        self.applied_cmd, self.applied_u = np.zeros((S, 2)), np.zeros((S, 2))
        self.zdot = np.zeros((S, max(1, len(law.state_names))))
        c.flight_step = self._pointer("flight_step", self.flight_step, "long long *")
        for name in ("flight_time", "flight_cmd", "flight_u", "applied_cmd", "applied_u", "zdot"):
            setattr(c, name, self._pointer(name, getattr(self, name)))
        bank = law.sensors
        self.names = bank.names if bank is not None else ()
        self.channels = {}
        c.n_channel, c.position, c.period = len(self.names), -1, 0.0
        for ci, name in enumerate(self.names):
            q, n = c.channel[ci], len(CHANNELS[name])
            q.divisor, q.n = bank.divisors[name], n
            q.index = list(CHANNELS[name]) + [0] * (2 - n)
            q.sqrt_dt = math.sqrt(bank.divisors[name] * self.h)
            q.key_channel = ci                # the draws' Philox key (seed, channel), as the bank's
            q.seed = self._pointer(f"{name}.seed", np.array(bank.seeds[name], dtype=np.uint64),
                                   "unsigned long long *")
            arrays = {"std": np.ascontiguousarray(bank.std[name][:n], dtype=np.float64),
                      "walk": np.ascontiguousarray(bank.walk[name][:n], dtype=np.float64),
                      "bias": np.zeros((n, S)), "latest": np.zeros((n, S)), "previous": np.zeros((n, S))}
            for field, array in arrays.items():
                setattr(q, field, self._pointer(f"{name}.{field}", array))
            self.channels[name] = arrays
            if name == "position":
                c.position, c.period = ci, bank.divisors[name] * self.h
        c.n_signal = len(law.signal_names)
        c.rec_signals = self._pointer("rec_signals", np.zeros(max(1, c.n_signal)))
        c.noise = self.module.ffi.NULL
        self._set_filter(c, law)
        self.set_threads(1)
        self._step = self.module.lib.planquad_flight_step      # looked up once: called every physics step
        self.fetch(law)
        law.twin = self

    def _new_flight(self):
        """The planquad_flight this loop fills (planquad.gym.native embeds it in its own struct)."""
        return self.module.ffi.new("planquad_flight *")

    def set_threads(self, nthread: int, *, per_thread: int = PER_THREAD) -> None:
        """Split each step's samples over nthread threads where each gets at least per_thread
        (a sample's work is its own: the same bits at any count)."""
        self.flight.nthread, self.flight.per_thread = max(1, int(nthread)), max(1, int(per_thread))

    def _set_filter(self, c, law) -> None:
        """The estimator's constants (ekf.h, one planquad_ekf a sample), x̂, P and each channel's R,
        and the rotors' lag as the filter models it; ekf NULL without an estimator."""
        ffi, S, reference = self.module.ffi, self.S, law.filter
        c.failed, c.arm, c.lag = -1, float(law.nominal.arm), 0
        c.decay = c.mean_scale = 0.0
        if reference is None:
            c.ekf, c.n_ekf = ffi.NULL, 0
            return
        filters = ffi.new("planquad_ekf[]", S)
        for i in range(S):
            set_filter(filters[i], reference, i)
        self.keep["ekf"] = filters
        c.ekf, c.n_ekf = filters, reference.x.shape[1]
        self.ekf_x = np.zeros(reference.x.shape)
        self.ekf_P = np.zeros(reference.P.shape)
        c.ekf_x, c.ekf_P = self._pointer("ekf_x", self.ekf_x), self._pointer("ekf_P", self.ekf_P)
        for ci, name in enumerate(self.names):
            q = c.channel[ci]
            q.r = self._pointer(f"{name}.r", np.ascontiguousarray(reference.R[name], dtype=np.float64))
            q.bias_row = reference.gyro if (reference.bias and name == "rate") else -1
        self.rotor_thrust = np.zeros((S, 2))
        c.rotor_thrust = self._pointer("rotor_thrust", self.rotor_thrust)
        if law.lag is not None:
            decay = math.exp(-self.h / law.lag)     # as RunningFlightComputer._held_input computes them
            c.lag, c.decay, c.mean_scale = 1, decay, law.lag / self.h * (1.0 - decay)

    def _set_law(self, c, law) -> None:
        set_params(c.law, law.inner.params)

    def _context(self):
        """The built-in law's context is this one's `base`: NativeBatchLaw fills it in place."""
        return self.module.ffi.addressof(self.flight, "base")

    def fetch(self, fc) -> None:
        """The running flight computer's state (Python) into the C loop's arrays."""
        c, S = self.flight, self.S
        cmd, u, when = fc.applied
        self.applied_cmd[:] = np.asarray(cmd).reshape(2, S).T
        self.applied_u[:] = np.asarray(u).reshape(2, S).T
        c.applied_time = float(when)
        flight = list(fc.in_flight)
        if len(flight) > c.capacity:
            raise ValueError(f"flight computer: {len(flight)} commands in flight, the ring holds {c.capacity}")
        c.head, c.count = 0, len(flight)
        for slot, (step, cmd, u, when) in enumerate(flight):
            self.flight_step[slot], self.flight_time[slot] = int(step), float(when)
            self.flight_cmd[slot] = np.asarray(cmd).reshape(2, S).T
            self.flight_u[slot] = np.asarray(u).reshape(2, S).T
        m = len(fc.state_names)
        if m:
            self.zdot[:, :m] = np.asarray(fc.zdot).reshape(m, S).T
        for name, arrays in self.channels.items():
            for field in ("bias", "latest", "previous"):
                arrays[field][:] = getattr(fc.sensors, field)[name]
        if fc.filter is not None:
            self.ekf_x[:], self.ekf_P[:] = fc.filter.x, fc.filter.P
            if fc.rotor_thrust is not None:
                self.rotor_thrust[:] = np.asarray(fc.rotor_thrust).reshape(2, S).T

    def store(self, fc) -> None:
        """The C loop's state back into the running flight computer (Python)."""
        c, S = self.flight, self.S
        fc.applied = (self.applied_cmd.T.copy(), self.applied_u.T.copy(), float(c.applied_time))
        fc.in_flight = collections.deque(
            (int(self.flight_step[slot]), self.flight_cmd[slot].T.copy(), self.flight_u[slot].T.copy(),
             float(self.flight_time[slot]))
            for slot in ((c.head + j) % c.capacity for j in range(c.count)))
        m = len(fc.state_names)
        fc.zdot = self.zdot[:, :m].T.copy() if m else np.zeros((0, S))
        for name, arrays in self.channels.items():
            for field in ("bias", "latest", "previous"):
                getattr(fc.sensors, field)[name] = arrays[field].copy()
        if fc.filter is not None:
            fc.filter.x, fc.filter.P = self.ekf_x.copy(), self.ekf_P.copy()
            if fc.rotor_thrust is not None:
                fc.rotor_thrust = self.rotor_thrust.T.copy()

    def load_user(self, *, table, noise, signals, states=None) -> None:
        """The block's hook (SampledLoop calls it before the steps): the step times, the sensor
        noise (n, 6, S) or None and the signal records (n, S, k) or None (no records)."""
        c = self.flight
        self.table = table
        c.t = self._pointer("t", np.ascontiguousarray(table.t, dtype=np.float64))
        c.noise = (self.module.ffi.NULL if noise is None
                   else self._pointer("noise", np.ascontiguousarray(noise, dtype=np.float64)))
        if signals is not None:
            c.rec_signals = self._pointer("rec_signals", signals)

    def load(self, **arrays) -> None:
        """NativeBatchLaw.load with the flight computer's reference: x_ref (n, 6) the table's (the
        sensor noise is added to the state, not taken off the reference) and u_ff (n, 2) where
        each command lands."""
        arrays["x_ref"] = np.ascontiguousarray(self.table.x_ref)
        arrays["u_ff"] = np.ascontiguousarray(self.fc._landing_u_ff)
        super().load(**arrays)

    def step(self, k: int) -> None:
        if not self._step(self.flight, k):
            raise self.failure(k)

    def failure(self, k: int) -> Exception:
        """The error of a step k that returned 0 (a filter not finite), as step(k) raises it."""
        return filter_failure(int(self.flight.failed), self.h)

