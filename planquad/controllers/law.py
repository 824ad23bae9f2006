"""The tracking law's algebra, once in numpy: one evaluation for one plant or for S plants.

    e = x − (x_ref + δĝ ∂x_ref/∂g)            (the reference for the estimated gravity)
    u = u_ff + δĝ ∂u_ff/∂g − K [e; ∫e_X; ∫e_Z]  (eq. 43, with integral action)
    u ← [ρ̂ u_1, σ̂ u_2]                        (adaptation of the thrust and torque scales)
    cmd = mix(ℓ_nominal) u                     (eq. 6)

and the rates of the law's own states z, which MuJoCo integrates with the plant:
the error integrals (∫e_X, ∫e_Z, held while a rotor saturates: anti-windup by
conditional integration) and the adaptive estimates (ρ̂, δĝ, σ̂; MRAC with
projection, docs/controllers.md).

Every engine calls `law_step`: the continuous stage callback with S = 1, the
sampled engines with S plants at once. Its C twin, `planquad_law` in
planquad/sim/native/law.c, does the same operations in the same order (sums of
gain times error term by term from the first term, no fused multiply-add), and a
randomised test without MuJoCo holds the two equal bit for bit. So do not reorder
an operation here without reordering it there.

Arrays put the samples last: x (6, S), z (m, S), u and cmd (2, S).
"""

from __future__ import annotations

import dataclasses

import numpy as np

INTEGRATOR_STATES = ("integral_x", "integral_z")                 # z[0], z[1] with integral action
ADAPTATION_STATES = ("adapt_rho", "adapt_dg", "adapt_sigma")     # then ρ̂, δĝ, σ̂ with adaptation


@dataclasses.dataclass(frozen=True)
class LawParams:
    """The law's constants: what is fixed for a run (the tables change with time).

    mix: eq. (6)'s matrix (2, 2) for the nominal arm; integral: K has 8 columns, the
    last two on ∫e_X, ∫e_Z; adaptive: ρ̂, δĝ, σ̂ are adapted with rates `gamma` (3,),
    R's diagonal `r` (2,) (bᵢᵀP = R_ii K[i]), ρ̂, σ̂ projected on [rho_min, rho_max] and δĝ on
    [−dg_max, dg_max].
    """

    mix: np.ndarray
    integral: bool = False
    adaptive: bool = False
    gamma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    r: tuple[float, float] = (1.0, 1.0)
    rho_min: float = 0.0
    rho_max: float = 0.0
    dg_max: float = 0.0          # δĝ projected on [−dg_max, dg_max]

    @property
    def n_gain(self) -> int:
        """Columns of K: 6, or 8 with integral action."""
        return 8 if self.integral else 6

    @property
    def state_names(self) -> tuple[str, ...]:
        """The law's own states z, in order (each an integrator actuator in MuJoCo)."""
        return (INTEGRATOR_STATES if self.integral else ()) + (ADAPTATION_STATES if self.adaptive else ())

    @property
    def adapt_at(self) -> int:
        """Index in z of ρ̂ (δĝ and σ̂ follow)."""
        return 2 if self.integral else 0

    def initial_states(self) -> np.ndarray:
        """z at t = 0: zero error integrals, no correction before adapting (ρ̂ = σ̂ = 1). (m,)."""
        return np.array(((0.0, 0.0) if self.integral else ()) + ((1.0, 0.0, 1.0) if self.adaptive else ()))


def _dot(K: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Σ_j K[..., j] e[j], summed from the first term on in column order, as the C law sums.

    K (r, w) or (r, w, S), e (w, S) → (r, S). np.add.accumulate is sequential by definition (unlike
    np.sum, which sums pairwise), so each sum has the C loop's rounding.
    """
    K = K[:, :, None] if K.ndim == 2 else K
    return np.add.accumulate(K * e[None], axis=1)[:, -1]


def law_step(p: LawParams, x: np.ndarray, z: np.ndarray, *, x_ref: np.ndarray, u_ff: np.ndarray,
             K: np.ndarray, low: np.ndarray, high: np.ndarray, dx_ref_dg: np.ndarray | None = None,
             du_ff_dg: np.ndarray | None = None, p_zdot: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One evaluation of the law for S plants. Returns (u (2, S), cmd (2, S), zdot (m, S)).

    x (6, S) the state the law sees; z (m, S) its own states (p.state_names);
    x_ref (6,) or (6, S) the reference it sees (minus any sensor noise: e = x + noise − x_ref);
    u_ff (2,); K (2, n_gain); low, high (2,) or (2, S) the rotor command range (±inf:
    unlimited), for anti-windup; with adaptation dx_ref_dg (6,), du_ff_dg (2,), p_zdot
    (6,): the reference's sensitivities to gravity and the ARE's Ż row. Each table may
    also be given per sample, with S as its last axis (u_ff (2, S), K (2, n_gain, S), ...):
    the engines share one row, `TrackingLaw.evaluate` gives each sample its own time.
    """
    x = np.asarray(x, dtype=float)
    S = x.shape[1]
    x_ref = np.asarray(x_ref, dtype=float).reshape(6, -1)
    ff = np.asarray(u_ff, dtype=float).reshape(2, -1)         # broadcast to (2, S) by the arithmetic
    if p.adaptive:
        a = p.adapt_at
        dg = z[a + 1]
        x_ref = x_ref + dg * np.asarray(dx_ref_dg).reshape(6, -1)     # the reference for g_nom + δĝ
        ff = ff + dg * np.asarray(du_ff_dg).reshape(2, -1)
    e = x - x_ref
    if p.integral:
        e = np.concatenate((e, z[:2]))
    K = np.asarray(K, dtype=float)
    u = ff - _dot(K, e)
    zdot = np.zeros((len(p.state_names), S))
    if p.adaptive:
        s = np.asarray(p.r, dtype=float)[:, None] * _dot(K[:, :6], e[:6])   # bᵢᵀ P e = R_ii K[i, :6] e
        rho, sigma = z[a], z[a + 2]
        rate = -p.gamma[0] * u[0] * s[0]
        rate = np.where(((rho <= p.rho_min) & (rate < 0)) | ((rho >= p.rho_max) & (rate > 0)), 0.0, rate)
        srate = -p.gamma[2] * u[1] * s[1]
        srate = np.where(((sigma <= p.rho_min) & (srate < 0)) | ((sigma >= p.rho_max) & (srate > 0)),
                         0.0, srate)
        drive = _dot(np.asarray(p_zdot, dtype=float).reshape(1, 6, -1), e[:6])[0]
        grate = -p.gamma[1] * drive
        grate = np.where(((dg <= -p.dg_max) & (grate < 0)) | ((dg >= p.dg_max) & (grate > 0)), 0.0, grate)
        zdot[a], zdot[a + 1], zdot[a + 2] = rate, grate, srate
        u = u * z[a:a + 3:2]                                   # [ρ̂ u_1, σ̂ u_2]
    mix = p.mix
    cmd = mix[:, 0:1] * u[0] + mix[:, 1:2] * u[1]             # eq. (6), term by term
    if p.integral or p.adaptive:
        low, high = np.asarray(low).reshape(2, -1), np.asarray(high).reshape(2, -1)
        saturated = ((cmd < low) | (cmd > high)).any(axis=0)
    if p.integral:
        zdot[0] = np.where(saturated, 0.0, e[0])
        zdot[1] = np.where(saturated, 0.0, e[2])
    if p.adaptive:      # no adapting on a command the rotors do not give (adaptation windup)
        zdot[a:a + 3] = np.where(saturated, 0.0, zdot[a:a + 3])
    return u, cmd, zdot
