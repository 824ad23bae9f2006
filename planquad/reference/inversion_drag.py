"""The drag-aware inversion: x_ref and u_ff for a vehicle with rotor drag (docs/aerodynamics.md).

The planar analogue of Faessler, Franchi & Scaramuzza, "Differential flatness of quadrotor
dynamics subject to rotor drag" (RA-L 2018), for the drag of planquad.vehicle.drag
(RotorPy's H-force, ∝ each rotor's speed ω_i = √(F_i/k_T)). With f = m(p̈ + g e_Z) and
Ω = ω_1 + ω_2, the translational dynamics m p̈ = T b3 − m g e_Z + H give

    b1·(f + k_d Ω v) = 0           ⇒ b3 ∥ n = f + k_d Ω v,  θ = atan2(n_X, n_Z)
    T = b3·f + k_z (Ω a3 − ℓ θ̇ (ω_2 − ω_1)),   a3 = b3·v
    M_y = J θ̈ − M_H,  M_H = k_z ℓ (a3 (ω_2 − ω_1) − ℓ θ̇ Ω)

and θ̇, θ̈ are the time derivatives of θ(t). Unlike the paper's constant D, Ω depends on
the thrusts, which depend on θ̈ (through F_1 − F_2 = M_y/ℓ): a loop through time
derivatives. It is resolved in passes, each exact in its own model:

- pass 0, collective: ω_1 = ω_2 = Ω/2 = √(T/(2k_T)). Then (θ, T, Ω) at each instant is
  the fixed point of T ↦ b3(Ω(T))·(f + k_z Ω v), iterated to convergence on Taylor jets
  (planquad.reference.taylor), so θ̇, θ̈ and every derivative are exact for this model.
  The vehicle is flat in it: it needs (X, Z) up to their 4th derivative, as the paper's.
  M_y is then the fixed point of M_y = J θ̈ − M_H with each rotor's own speed from
  (T ± M_y/ℓ)/2 (M_H's a3 (ω_2 − ω_1) is first order in the thrust difference).
- pass c ≥ 1, per rotor: ω_i = √((T ± ΔF)/(2k_T)) with ΔF = F_1 − F_2 (and the small
  θ̇ (ω_2 − ω_1) coupling) from pass c−1, T iterated to convergence again. Each pass needs
  two more derivatives of the reference (4 + 2c) and shrinks the mismatch between the Ω
  it assumed and the √(F_i/k_T) of its own thrusts by a factor ∂θ/∂Ω·(J/ℓ)·∂Ω/∂ΔF ~ 1e-7
  (a Crazyflie at 5 m/s): one pass (the default) leaves a relative 4e-13 where pass 0
  leaves 2e-7 (`rotor_speed_residual` measures it; open loop over a 9.5 s lap, 1.9e-9 m
  against 8e-6 m).

Without drag (k_d = k_z = 0) this is the paper's inversion (eqs. 11, 17, 20) to rounding.
Everything is complex-analytic in the flat outputs (each sample's iterations stop where
its real and imaginary parts stop moving), so the complex steps (u̇_ff for lag
compensation, ∂/∂g for adaptation) run through it as through the paper's inversion.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.reference import taylor as jet
from planquad.reference.inversion import COMPLEX_STEP
from planquad.vehicle.drag import RotorDrag
from planquad.vehicle.params import Vehicle

# Fixed-point iterations, at most. The maps' contraction q (|dT_new/dT| ≈ k_z |a3| Ω/(2T) plus
# the tilt's share; 0.02 for a Crazyflie at 5 m/s: ~12 iterations) must be below ~0.7 for 100
# iterations to reach rounding in every jet coefficient; each sample stops as soon as only
# rounding moves it, so the count costs nothing where the drag is moderate.
ITERATIONS = 100
CONVERGED = 1e-12          # the largest relative change of T in the last iteration accepted


@dataclasses.dataclass(frozen=True)
class DragAwareInversion:
    """x_ref, u_ff for `vehicle` with rotor `drag`; `corrections` per-rotor passes (0: collective).

    `order`: the derivatives of (X_d, Z_d) it needs (4 + 2·corrections); lag compensation one more.
    """

    vehicle: Vehicle
    drag: RotorDrag
    corrections: int = 1

    def __post_init__(self):
        if not (isinstance(self.corrections, int) and 0 <= self.corrections <= 1):
            raise ValueError(f"corrections: expected 0 or 1, got {self.corrections!r}")

    @property
    def order(self) -> int:
        return 4 + 2 * self.corrections

    # --- the interface TrackingLaw and GainSchedule use (as planquad.reference.inversion's functions).

    def reference(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x_ref (..., 6), u_ff (..., 2)) from flat (..., 2, k+1), k ≥ order (extra derivatives unused)."""
        return self._passes(flat)[:2]

    def input_rate(self, flat: np.ndarray) -> np.ndarray:
        """u̇_ff by the complex step through the jets, from flat with derivatives 0..order+1. (..., 2)."""
        flat = np.asarray(flat, dtype=float)
        if flat.shape[-1] < self.order + 2:
            raise ValueError(f"lag compensation with the drag-aware feedforward needs the reference's "
                             f"derivative {self.order + 1}")
        n = self.order + 1
        shifted = flat[..., :n] + 1j * COMPLEX_STEP * flat[..., 1:n + 1]
        return self.reference(shifted)[1].imag / COMPLEX_STEP

    def gravity_sensitivity(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∂x_ref/∂g (..., 6), ∂u_ff/∂g (..., 2)) by a complex step of g itself. (Not of Z̈_d as the
        paper's inversion may: here Z̈_d is also the rate of the airspeed the drag sees.)"""
        x, u = self._passes(np.asarray(flat[..., :self.order + 1], dtype=complex), 1j * COMPLEX_STEP)[:2]
        return x.imag / COMPLEX_STEP, u.imag / COMPLEX_STEP

    def convergence(self, flat: np.ndarray) -> np.ndarray:
        """The fixed point's relative change of T in its last iteration, worst pass. Shape (...).

        Above CONVERGED the reference and feedforward there are NaN (not flyable: drag too
        strong for this feedforward, planquad.reference.feasibility says when)."""
        return self._passes(flat)[3]

    def rotor_speed_residual(self, flat: np.ndarray) -> np.ndarray:
        """The last pass's Ω minus Σ√(F_i/k_T) of its own thrusts, relative to Ω. Shape (...)."""
        _, u, omega, _ = self._passes(flat)
        arm = self.vehicle.arm
        own = np.sqrt((0.5 * u[..., 0] + 0.5 / arm * u[..., 1]) / self.drag.thrust_coefficient) + \
            np.sqrt((0.5 * u[..., 0] - 0.5 / arm * u[..., 1]) / self.drag.thrust_coefficient)
        return (omega - own) / omega

    # --- the passes.

    def _passes(self, flat: np.ndarray, gravity_step: complex = 0.0):
        """(x, u, Ω of the last pass, the fixed points' last relative change), leading shape of flat;
        gravity_step: added to g (a complex step)."""
        flat = np.asarray(flat)
        flat = flat if np.iscomplexobj(flat) else flat.astype(float, copy=False)
        if flat.shape[-1] < self.order + 1:
            raise ValueError(f"the drag-aware feedforward needs the reference's derivatives 0..{self.order}, "
                             f"got 0..{flat.shape[-1] - 1}")
        shape = flat.shape[:-2]
        flat = flat[..., :self.order + 1].reshape(-1, 2, self.order + 1)    # (N, 2, order+1)
        m, g = self.vehicle.mass, self.vehicle.gravity
        v = [jet.rate(jet.from_derivatives(flat[:, k])) for k in (0, 1)]   # Ẋ, Ż: (order, N) each
        f = [m * jet.rate(v[0]), m * jet.rate(v[1])]                      # m(p̈ + g e_Z): (order−1, N)
        f[1][0] += m * (g + gravity_step)
        zero = np.zeros((self.order - 1, len(flat)), dtype=f[0].dtype)
        state = self._pass(f, v, spread=zero, rate_in=zero)
        change = state["change"]
        for _ in range(self.corrections):
            state = self._pass(f, v, spread=state["spread"], rate_in=state["theta_rate"])
            change = np.fmax(change, state["change"])
        theta = state["theta"]
        x = np.empty((len(flat), 6), dtype=theta.dtype)
        x[:, [0, 1, 2, 3]] = flat[:, [0, 0, 1, 1], [0, 1, 0, 1]]
        x[:, 4] = theta[0]
        x[:, 5] = theta[1]
        u = np.stack([state["T"][0], state["M"][0]], axis=-1)
        unconverged = change > CONVERGED          # NaN: feasibility says where and by how much
        x[:, 4:] = np.where(unconverged[:, None], np.nan, x[:, 4:])
        u = np.where(unconverged[:, None], np.nan, u)
        return (x.reshape(shape + (6,)), u.reshape(shape + (2,)), state["omega"][0].reshape(shape),
                change.reshape(shape))

    def _pass(self, f, v, *, spread, rate_in) -> dict:
        """One pass over N samples: given ΔF = F_1 − F_2 and θ̇ of the previous one (jets (n, N),
        zero for pass 0), T at its fixed point, then θ, θ̇, θ̈ and M_y at theirs, as jets."""
        J, arm = self.vehicle.inertia, self.vehicle.arm
        k_d, k_z, k_T = self.drag.k_d, self.drag.k_z, self.drag.thrust_coefficient
        n = len(spread)
        fx, fz, vx, vz, rate_in = f[0][:n], f[1][:n], v[0][:n], v[1][:n], rate_in[:n]

        def thrust_from(T, i):
            w1 = jet.sqrt(0.5 / k_T * (T + spread[:, i]))
            w2 = jet.sqrt(0.5 / k_T * (T - spread[:, i]))
            omega, differ = w1 + w2, w2 - w1
            nx = fx[:, i] + k_d * jet.mul(omega, vx[:, i])
            nz = fz[:, i] + k_d * jet.mul(omega, vz[:, i])
            norm = jet.sqrt(jet.mul(nx, nx) + jet.mul(nz, nz))
            s, c = jet.div(nx, norm), jet.div(nz, norm)
            a3 = jet.mul(s, vx[:, i]) + jet.mul(c, vz[:, i])
            along = jet.mul(s, fx[:, i]) + jet.mul(c, fz[:, i])
            T_new = along + k_z * (jet.mul(omega, a3) - arm * jet.mul(rate_in[:, i], differ))
            return T_new, (omega, nx, nz, a3)

        every = slice(None)
        start = jet.sqrt(jet.mul(fx, fx) + jet.mul(fz, fz))         # drag-free: T = |f|
        thrust, change = _fixed_point(lambda T, i: thrust_from(T, i)[0], start, scale=np.abs(start[0]))
        omega, nx, nz, a3 = thrust_from(thrust, every)[1]
        theta = jet.angle(nx, nz)
        theta_rate = jet.rate(theta)
        inertial = J * jet.rate(theta_rate)
        # The moment at this instant: M_y = J θ̈ − M_H with M_H from the rotor speeds of this
        # pass's own thrusts F_i = (T ± M_y/ℓ)/2 (first order in M_y through a3 (ω_2 − ω_1)):
        # a fixed point in M_y too, contraction ≈ k_z |a3| Ω/(2T) as T's.
        m = len(inertial)
        T, a3, rate = thrust[:m], a3[:m], theta_rate[:m]

        def moment_from(M, i):
            w1 = jet.sqrt(0.5 / k_T * (T[:, i] + M / arm))
            w2 = jet.sqrt(0.5 / k_T * (T[:, i] - M / arm))
            inflow = jet.mul(a3[:, i], w2 - w1) - arm * jet.mul(rate[:, i], w1 + w2)
            return inertial[:, i] - k_z * arm * inflow

        M, moment_change = _fixed_point(moment_from, inertial, scale=np.abs(thrust[0]) * arm)
        return {"theta": theta, "theta_rate": theta_rate, "T": thrust, "omega": omega, "M": M,
                "spread": M / arm, "change": np.fmax(change, moment_change)}


def _fixed_point(step, start: np.ndarray, *, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Iterate y ← step(y, i) on jets (n, N) from `start`, each sample i until rounding is all
    that moves it (a fixed point to the bit, or a 2-cycle in the last bits) or ITERATIONS: so a
    sample's result depends on it alone, never on the others in its block. Returns (y, the
    last change of each sample, relative to `scale` (N,))."""
    def same(a, b):
        return np.all((a == b) | (np.isnan(a) & np.isnan(b)), axis=0)

    y = start.copy()
    before = np.full_like(y, np.nan)     # y two iterations ago
    change = np.zeros(y.shape[1])
    active = np.arange(y.shape[1])
    for _ in range(ITERATIONS):
        if not len(active):
            break
        where = slice(None) if len(active) == y.shape[1] else active   # a view while all move
        old = y[:, where]
        new = step(old, where)
        change[active] = np.real(np.max(np.abs(new - old), axis=0)) / scale[active]
        settled = same(new, old) | same(new, before[:, where])
        before[:, where], y[:, where] = old, new
        active = active[~settled]
    return y, np.where(change <= 4 * np.finfo(float).eps, 0.0, change)
