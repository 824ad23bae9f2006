"""The tabulated tracking law: the paper's u = u_ff − K (x − x_ref) (eq. 43) and its options.

`TrackingLaw` holds the design (reference, nominal model, gain schedule, options)
and tabulates its time-dependent parts (x_ref, u_ff, K, ...) on a grid, block by
block; the engines evaluate the law from those tables with the one per-step
function, planquad.controllers.law.law_step (or its C twin). `evaluate` applies
the same function at any times, for checks and for the initial command.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.controllers.law import LawParams, law_step
from planquad.reference.inversion import gravity_sensitivity, input_rate_from_flat, reference_from_flat
from planquad.vehicle.mixer import input_from_thrust, mixer, thrust_from_input
from planquad.vehicle.motor import Motor
from planquad.vehicle.params import Actuator, Vehicle


@dataclasses.dataclass(frozen=True)
class LawTable:
    """The law's time-dependent parts on the grid t0 + j·dt, j = 0..n−1."""

    t0: float
    dt: float
    t: np.ndarray       # (n,) the grid itself
    flat: np.ndarray    # (n, 2, 5) X_d, Z_d derivatives 0..4
    x_ref: np.ndarray   # (n, 6)
    u_ff: np.ndarray    # (n, 2)
    K: np.ndarray       # (n, 2, 6) or (n, 2, 8) with integral action; zeros for feedforward only
    kappa: np.ndarray   # (n,) eq. (40)'s margin κ⁺ of the frozen-time design; NaN otherwise
    dx_ref_dg: np.ndarray | None = None   # (n, 6) ∂x_ref/∂g  } with adaptation: the reference
    du_ff_dg: np.ndarray | None = None    # (n, 2) ∂u_ff/∂g   } for the estimated gravity,
    p_zdot: np.ndarray | None = None      # (n, 6) P[3, :6]   } and its adaptation's driver


def motor_feedforward(u_ff: np.ndarray, u_ff_rate: np.ndarray, time_constant: float, arm: float) -> np.ndarray:
    """The input whose rotor commands make motors with a speed (planquad.vehicle.motor) deliver
    u_ff along the reference: the exact inversion of ω̇ = (ω_c − ω)/τ, T = k_T ω², per rotor.

    With T_d the rotor's thrust along the reference, ω_d = √(T_d/k_T) and ω_c = ω_d + τ ω̇_d, so
    the thrust command is T_c = k_T ω_c² = T_d + τ Ṫ_d + τ² Ṫ_d² / (4 T_d) (k_T cancels): the
    paper's first-order compensation T_d + T1 Ṫ_d with T1 = τ, plus the quadratic term of the
    square law. Where a rotor's thrust is not positive the first-order form is kept (no speed to
    invert). u_ff, u_ff_rate (n, 2) [F_z, M_y] and its rate → (n, 2), mixed with the nominal arm.
    """
    thrust, rate = thrust_from_input(u_ff, arm), thrust_from_input(u_ff_rate, arm)
    safe = np.where(thrust > 0, thrust, 1.0)
    square = np.where(thrust > 0, time_constant * time_constant * rate * rate / (4.0 * safe), 0.0)
    return input_from_thrust(thrust + time_constant * rate + square, arm)


@dataclasses.dataclass(frozen=True)
class Adaptation:
    """Adaptation gains of the thrust scale ρ̂, the gravity offset δĝ and the torque scale σ̂."""

    rates: tuple[float, float, float] = (2.0, 0.3, 32.0)   # 1/s, in the vehicle's own scales
    rho_bounds: tuple[float, float] = (0.1, 10.0)
    dg_fraction: float = 0.5          # |δĝ| ≤ dg_fraction · g_nominal

    def scaled_rates(self, nominal: Vehicle, r: tuple[float, float]) -> tuple[float, float, float]:
        """The rates in the law's units: each divided by its channel's scale, so that `rates` are
        1/s whatever the units (for the unit vehicle with R = I, the rates themselves):
        ρ by R₁₁(m g)², σ by R₂₂(ℓ m g)², δĝ by R₁₁ m² / √(ℓ/g)."""
        m, g, arm = nominal.mass, nominal.gravity, nominal.arm
        hover = m * g
        return (float(self.rates[0]) / (r[0] * hover**2),
                float(self.rates[1]) * (arm / g) ** 0.5 / (r[0] * m**2),
                float(self.rates[2]) / (r[1] * (arm * hover) ** 2))


class TrackingLaw:
    """u = u_ff(t) − K(t) (x − x_ref(t)), thrusts by eq. (6) with the *nominal* arm.

    feedforward "inversion": the paper's x_ref and u_ff (eqs. 11, 17, 20);
    "hover": the textbook baseline, x_ref = [X_d, Ẋ_d, Z_d, Ż_d, 0, 0], u_ff = [m g, 0];
    "drag_aware": those of `inversion` (a planquad.reference.inversion_drag.DragAwareInversion:
    the vehicle with rotor drag), lag compensation and adaptation through it too.
    gains: any K(t) callable (frozen-time, finite-horizon, constant) or None (feedforward
    only); a GainSchedule with `integral` weights gives 8 columns (integral action).
    lag (an Actuator, optional): invert the nominal rotor lag T2/(T1 s + 1) in the
    command, F_cmd = (F + T1·Ḟ_ff)/T2 per rotor: the feedforward gains T1·u̇_ff and the
    whole input is divided by T2 (the mixer is linear, so this holds per rotor). A Motor:
    invert motors with a speed exactly along the reference (motor_feedforward).
    adaptation: adapt ρ̂, δĝ, σ̂ (needs a GainSchedule: it reads the ARE's P); r: R's diagonal.
    """

    def __init__(self, trajectory, nominal: Vehicle, gains, *, feedforward: str = "inversion",
                 lag: Actuator | None = None, adaptation: Adaptation | None = None,
                 r: tuple[float, float] = (1.0, 1.0), inversion=None):
        if feedforward not in ("inversion", "hover", "drag_aware"):
            raise ValueError(f"feedforward: expected inversion, hover or drag_aware, got {feedforward!r}")
        if (feedforward == "drag_aware") != (inversion is not None):
            raise ValueError("feedforward: drag_aware goes with its inversion (a DragAwareInversion), "
                             "and an inversion only with drag_aware")
        self.inversion = inversion
        self.trajectory = trajectory
        self.nominal = nominal
        self.gains = gains
        self.feedforward = feedforward
        self.lag = lag
        self.adaptation = adaptation
        self.r = tuple(float(v) for v in r)
        self.mix = mixer(nominal.arm)
        bounds = adaptation.rho_bounds if adaptation else (0.0, 0.0)
        self.params = LawParams(
            mix=self.mix, integral=getattr(gains, "integral", None) is not None,
            adaptive=adaptation is not None,
            gamma=adaptation.scaled_rates(nominal, self.r) if adaptation else (0.0, 0.0, 0.0),
            r=self.r, rho_min=float(bounds[0]), rho_max=float(bounds[1]),
            dg_max=float(adaptation.dg_fraction * nominal.gravity) if adaptation else 0.0)

    native = True            # the engines may run its C twin (planquad/sim/native/law.c)
    signal_names = ()         # nothing logged beyond the step fields

    @property
    def state_names(self) -> tuple[str, ...]:
        """The law's own states, integrated by MuJoCo (see planquad.controllers.law)."""
        return self.params.state_names

    def initial_states(self, x0: np.ndarray | None = None) -> np.ndarray:
        """z(0) (planquad.controllers.law.LawParams.initial_states). Shape (m,)."""
        return self.params.initial_states()

    def step(self, table: LawTable, j: int, x: np.ndarray, z: np.ndarray, *, low, high,
             noise: np.ndarray | None = None, step: int | None = None):
        """The law at grid point j of a block's table for S plants: x (6, S), z (m, S), noise
        (6,) or (6, S) what the sensors add (None: none), low, high the rotor range (2,) or
        (2, S). Returns (u (2, S), cmd (2, S), zdot (m, S), signals (0, S)), by law_step."""
        x_ref = table.x_ref[j] if noise is None else table.x_ref[j][:, None] - np.asarray(noise).reshape(6, -1)
        extra = {} if table.p_zdot is None else {
            "dx_ref_dg": table.dx_ref_dg[j], "du_ff_dg": table.du_ff_dg[j], "p_zdot": table.p_zdot[j]}
        u, cmd, zdot = law_step(self.params, x, z, x_ref=x_ref, u_ff=table.u_ff[j], K=table.K[j],
                                low=low, high=high, **extra)
        return u, cmd, zdot, np.zeros((0, x.shape[1]))

    def reference(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(flat (n, 2, 5), x_ref (n, 6), u_ff (n, 2)) as the law applies them, lag compensation included."""
        order = 4 if self.inversion is None else self.inversion.order
        flat = self.trajectory.flat(t, order + 1 if self.lag is not None else order)
        if self.inversion is not None:
            x_ref, u_ff = self.inversion.reference(flat)
            if self.lag is not None:
                u_ff = (u_ff + self.lag.time_constant * self.inversion.input_rate(flat)) / self.lag.gain
        elif self.feedforward == "hover":
            x_ref = np.zeros(t.shape + (6,))
            x_ref[:, [0, 1, 2, 3]] = flat[:, [0, 0, 1, 1], [0, 1, 0, 1]]
            u_ff = np.zeros(t.shape + (2,))
            u_ff[:, 0] = self.nominal.mass * self.nominal.gravity
        else:
            x_ref, u_ff = reference_from_flat(flat[..., :5], self.nominal)
            if isinstance(self.lag, Motor):
                u_ff = motor_feedforward(u_ff, input_rate_from_flat(flat, self.nominal), self.lag.time_constant,
                                         self.nominal.arm)
            elif self.lag is not None:
                u_ff = (u_ff + self.lag.time_constant * input_rate_from_flat(flat, self.nominal)) / self.lag.gain
        return flat[..., :5], x_ref, u_ff

    def _gains(self, t: np.ndarray) -> np.ndarray:
        """K(t), (n, 2, 6), or (n, 2, 8) with integral action (columns 7, 8 act on ∫e_X, ∫e_Z)."""
        if self.gains is None:
            return np.zeros((len(t), 2, self.params.n_gain))
        K = self.gains(t)
        return K / self.lag.gain if self.lag is not None else K

    def table_at(self, t: np.ndarray, *, kappa: np.ndarray | None = None) -> LawTable:
        """The tables at the times t (n,), sorted; κ⁺ is NaN unless given."""
        t = np.asarray(t, dtype=float)
        flat, x_ref, u_ff = self.reference(t)
        adapt = {}
        if self.adaptation is not None:
            dx, du = (gravity_sensitivity(flat, self.nominal) if self.inversion is None else
                      self.inversion.gravity_sensitivity(self.trajectory.flat(t, self.inversion.order)))
            adapt = {"dx_ref_dg": dx, "du_ff_dg": du, "p_zdot": self.gains.zdot_row(t)}
        dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
        return LawTable(t0=float(t[0]), dt=dt, t=t, flat=flat, x_ref=x_ref, u_ff=u_ff,
                        K=self._gains(t), kappa=np.full(len(t), np.nan) if kappa is None else kappa,
                        **adapt)

    def tabulate(self, t0: float, dt: float, n: int, *, per_step: int = 2) -> LawTable:
        """Evaluate on t0 + j·dt for j = 0..n−1 (computed as (t0/dt + j)·dt, exactly on the grid).

        per_step: grid points per physics step (2: RK4's half steps, 1: the step grid);
        κ⁺, logged once per step, is evaluated at the step starts only.
        """
        t = (round(t0 / dt) + np.arange(n)) * dt
        kappa_plus = getattr(self.gains, "kappa_plus", None)
        kappa = kappa_plus(t[::per_step]).repeat(per_step)[:n] if kappa_plus else None
        return dataclasses.replace(self.table_at(t, kappa=kappa), dt=dt)

    def evaluate(self, t: np.ndarray, x: np.ndarray, z: np.ndarray | None = None, *,
                 low=-np.inf, high=np.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The law at times t (n,), sorted, for states x (n, 6) and own states z (n, m) (None:
        their initial values): (u (n, 2), cmd (n, 2), zdot (n, m)), by law_step."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x = np.asarray(x, dtype=float).reshape(len(t), 6)
        table = self.table_at(t)
        z = (np.broadcast_to(self.params.initial_states(), (len(t), len(self.state_names)))
             if z is None else np.asarray(z, dtype=float))
        extra = {} if table.p_zdot is None else {
            "dx_ref_dg": table.dx_ref_dg.T, "du_ff_dg": table.du_ff_dg.T, "p_zdot": table.p_zdot.T}
        limits = np.broadcast_to(np.asarray(low, dtype=float), (2,)), np.broadcast_to(np.asarray(high), (2,))
        u, cmd, zdot = law_step(self.params, x.T, z.T, x_ref=table.x_ref.T, u_ff=table.u_ff.T,
                                K=np.moveaxis(table.K, 0, -1), low=limits[0], high=limits[1], **extra)
        return u.T, cmd.T, zdot.T

    def initial_command(self, x0: np.ndarray) -> np.ndarray:
        """Rotor commands at t = 0 for x0 (6,), the rotor filters' steady state: the first
        command, or with lag compensation the state that already delivers the uncompensated
        thrust (the filter then starts without a transient). Shape (2,)."""
        if self.lag is None:
            return self.evaluate(0.0, x0)[1][0]
        plain = TrackingLaw(self.trajectory, self.nominal, self.gains, feedforward=self.feedforward,
                            r=self.r, inversion=self.inversion)
        return plain.evaluate(0.0, x0)[1][0] / self.lag.gain
