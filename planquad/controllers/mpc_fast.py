"""The MPC's QP on the rotor thrusts, condensed by a backward recursion, solved by DAQP (0.8.0).

planquad 0.7.0 condensed the QP onto the commands δu (planquad.controllers.mpc_condensed) and
solved it by OSQP. From 0.8.0 the default (`controller.solver: daqp`) takes the rotor thrust
deviations δT_i = mix·δu_i as the unknowns, so that the rotor limits are a box on the unknowns,
and builds the condensed H, G by a backward recursion instead of the stacked products:

    Λ_N = P_N,   Λ_i = Qd_i + Φ_iᵀ Λ_{i+1} Φ_i                      (the cost-to-go of δx_i alone)
    Y_b = Φ_bᵀ Λ_{b+1} Γ'_b + Nd'_b,   D_b = Γ'_bᵀ Λ_{b+1} Γ'_b + Rd'_b     (Γ' = Γ·mix⁻¹, …)
    H_bb = 2 D_b,   H_ab = 2 (Su_b)_aᵀ Y_b (a < b),   G_b = 2 Y_bᵀ Sx_b

with Sx_b = Φ_{b−1}⋯Φ_0 and (Su_b)_a = Φ_{b−1}⋯Φ_{a+1} Γ'_a the prediction's blocks: the same
H and G as the stacked sums (to 1e-12 relative, tests/controllers/test_mpc_fast.py), with
O(N²) instead of O(N³) products. The stage data (planquad.controllers.mpc._Stages: the ZOH
model and Van Loan's cost from one batched exponential, sampled_stages; the terminal DARE by
the doubling iteration, each member frozen where it settles) come in chunks of FAST_CHUNK control
steps and the condensed data in chunks of `condense_chunk(N)` (aligned, so a step's bits never
depend on where a run started; bounded memory: the past chunks are dropped), shared by every
sample of a loop (the plants of a sweep). Each condensed step is also put in the least-distance
form DAQP itself would make (H = LLᵀ, z = Lᵀ δT: ½zᵀz + (L⁻¹G δx̂_0)ᵀz, rows A L⁻ᵀ), once for
all samples, so that a solve skips DAQP's Cholesky and products.

DAQP (a dual active-set solver: an exact active set, not a tolerance on residuals) solves each
sample from the sample's own last active set shifted by a stage (an int array in the flight
computer's state, so checkpoints carry it), on one workspace whose every update is structural
(A passed), which resets it: a solve is a function of its data and that working set alone, so a
log replays bit for bit and a sweep's row equals its run. (DAQP's `Model` updated with f and
bounds only keeps the last working set of whatever it solved last, across samples: measured,
last-bit differences.) Its settings are fixed (DAQP_SETTINGS, recorded in the summary); its exit
flag and iterations are the per-solve signals; a solve whose flag is not 1 (optimal) is retried
cold, and one that still fails falls back to the clipped discrete LQR, as OSQP's do
(planquad.controllers.mpc).
"""

from __future__ import annotations

import time

import numpy as np

from planquad.controllers.mpc_condensed import d_lqr
from planquad.controllers.mpc_options import DAQP_SETTINGS, REFUSED, SolveCounts
from planquad.controllers.mpc_support import _one_thread, rolled_out

NX, NU = 6, 2
FAST_CHUNK = 128        # control steps whose stage data are computed together (0.7.0's: 32)
OPTIMAL = 1             # DAQP's exit flag of an optimal solution; anything else is retried, then falls back
ACTIVE, LOWER = 1, 2    # DAQP's sense bits: in the working set; at its lower bound


# Padé [13/13] of the exponential (Higham 2005, "The scaling and squaring method for the matrix
# exponential revisited", Table 2.3 and eq. 2.2), with its scaling threshold θ13.
_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
           129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
           40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def expm_batched(X: np.ndarray) -> np.ndarray:
    """e^X for a stack X (K, n, n) by scaling and squaring with Padé [13/13], every product batched
    (scipy's expm loops over a stack in Python: 0.2 ms a matrix, measured). Each member is scaled by
    its own 2^−s (s from its 1-norm), so its bits do not depend on the rest of the stack."""
    X = np.asarray(X, dtype=float)
    norm = np.abs(X).sum(axis=-2).max(axis=-1)                          # ‖X‖₁ (K,)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / _THETA13))).astype(int)
    X = X / np.exp2(s)[:, None, None]
    b, eye = _PADE13, np.eye(X.shape[-1])
    X2 = X @ X
    X4 = X2 @ X2
    X6 = X4 @ X2
    U = X @ (X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2) + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * eye)
    V = X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * eye
    E = np.linalg.solve(V - U, V + U)
    for step in range(int(s.max(initial=0))):                         # undo the scaling, member by member
        more = s > step
        E[more] = E[more] @ E[more]
    return E


def sampled_stages(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, T: float):
    """(Φ, Γ, Qd, Rd, Nd) of the ZOH model and Van Loan's sampled cost (planquad.controllers.discrete:
    zoh_with_delay and sampled_cost with no delay) from one batched exponential: with
    M = [[A, B], [0, 0]], exp([[−Mᵀ, diag(Q, R)], [0, M]]·T) has e^{MT} = [[Φ, Γ], [0, I]] as its
    lower-right block, and [[Qd, Nd], [Ndᵀ, Rd]] = F22ᵀ F12. A (K, n, n), B (K, n, r)."""
    K, n, r = B.shape
    k = n + r
    C = np.zeros((K, 2 * k, 2 * k))
    C[:, :n, :n] = -np.swapaxes(A, -1, -2)
    C[:, n:k, :n] = -np.swapaxes(B, -1, -2)
    C[:, :n, k:k + n] = Q
    C[:, n:k, k + n:] = R
    C[:, k:k + n, k:k + n] = A
    C[:, k:k + n, k + n:] = B
    F = expm_batched(C * T)
    cost = np.swapaxes(F[:, k:, k:], -1, -2) @ F[:, :k, k:]
    cost = (cost + np.swapaxes(cost, -1, -2)) / 2
    return (F[:, k:k + n, k:k + n].copy(), F[:, k:k + n, k + n:].copy(), cost[:, :n, :n].copy(),
            cost[:, n:, n:].copy(), cost[:, :n, n:].copy())


def _cholesky(H: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors of H (K, n, n); NaN where one is not positive definite (an extreme
    nominal model): that step's solves then fail and fall back to the clipped LQR, never a traceback."""
    try:
        return np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        out = np.full_like(H, np.nan)
        for k in range(len(H)):
            try:
                out[k] = np.linalg.cholesky(H[k])
            except np.linalg.LinAlgError:
                pass
        return out


def _lower_inverse(L: np.ndarray) -> np.ndarray:
    """L⁻¹ of each lower-triangular L (K, n, n) by LAPACK's dtrtri (half of np.linalg.inv's LU,
    measured); NaN where L is singular or not finite."""
    from scipy.linalg import lapack

    out = np.full_like(L, np.nan)
    for k in range(len(L)):
        if np.isfinite(L[k]).all():
            inverse, info = lapack.dtrtri(L[k], lower=1)
            if info == 0:
                out[k] = inverse
    return out


def condense_chunk(N: int) -> int:
    """Control steps condensed together: up to 64, and H's (…, 2N, 2N) under ~8 MB at long horizons."""
    return max(1, min(64, 250_000 // (N * N)))


def condense_thrust(Phi, Gamma, Qd, Nd, Rd, P_N, unmix):
    """The QP on the thrust deviations δT = mix·δu, batched over the leading axis (K steps).

    Phi (K, N, 6, 6), Gamma (K, N, 6, 2), Qd (K, N, 6, 6), Nd (K, N, 6, 2), Rd (K, N, 2, 2),
    P_N (K, 6, 6), unmix = mix⁻¹ (2, 2) → H (K, 2N, 2N) symmetric, G (K, 2N, 6), and the θ rows of
    the prediction, Sx_θ (K, N, 6) and Su_θ (K, N, 2N) of stages 1 … N."""
    K, N = Phi.shape[:2]
    n = NU * N
    Gp = Gamma @ unmix                                         # Γ' (K, N, 6, 2)
    Np = Nd @ unmix                                            # Nd'
    Rp = np.swapaxes(unmix, -1, -2) @ Rd @ unmix               # Rd'
    PhiT = np.swapaxes(Phi, -1, -2)
    Lam = np.empty((K, N + 1, NX, NX))                         # Λ_0 … Λ_N
    Lam[:, N] = P_N
    for b in range(N - 1, -1, -1):                             # backward: Λ_b = Qd_b + Φ_bᵀ Λ_{b+1} Φ_b
        Lam[:, b] = Qd[:, b] + PhiT[:, b] @ Lam[:, b + 1] @ Phi[:, b]
    LG = Lam[:, 1:] @ Gp                                       # Λ_{b+1} Γ'_b (K, N, 6, 2)
    Y = PhiT @ LG + Np                                         # Y_b
    D = np.swapaxes(Gp, -1, -2) @ LG + Rp                      # D_b (K, N, 2, 2)
    Sx = np.empty((K, N + 1, NX, NX))                          # Sx_0 … Sx_N
    Su = np.empty((K, N + 1, NX, n))                           # Su_0 … Su_N
    Sx[:, 0], Su[:, 0] = np.eye(NX), 0.0
    for b in range(N):                                         # forward: the prediction's blocks
        Sx[:, b + 1] = Phi[:, b] @ Sx[:, b]
        Su[:, b + 1] = Phi[:, b] @ Su[:, b]
        Su[:, b + 1, :, NU * b:NU * (b + 1)] = Gp[:, b]
    G = 2 * (np.swapaxes(Y, -1, -2) @ Sx[:, :N]).reshape(K, n, NX)            # rows of δT_b: 2 Y_bᵀ Sx_b
    # Column b of H above its diagonal block: 2 Su_bᵀ Y_b (Su_b is zero from column 2b on).
    upper = np.moveaxis(2 * (np.swapaxes(Su[:, :N], -1, -2) @ Y), 1, 2).reshape(K, n, n)
    H = upper + np.swapaxes(upper, -1, -2)
    blocks = np.arange(N)
    for r in range(NU):
        for c in range(NU):
            H[:, NU * blocks + r, NU * blocks + c] = 2 * D[:, :, r, c]
    H = (H + np.swapaxes(H, -1, -2)) / 2
    Sx_theta, Su_theta = Sx[:, 1:, 4].copy(), Su[:, 1:, 4].copy()
    return H, G, Sx_theta, Su_theta


class DaqpMpc:
    """One loop's MPC over S samples on DAQP (what MpcLaw.bind makes with solver: daqp): the
    condensed data of each control step shared by the samples, each sample's last active set
    (its warm start) and commands in flight."""

    native = False

    def __init__(self, design, S: int):
        self.model = None                                  # DAQP's workspace (_daqp)
        self.design, self.S = design, S
        self.signal_names, self.state_names = design.signal_names, design.lqr.state_names
        self.nominal = design.nominal
        o = design.options
        N = self.N = o.horizon
        n = self.n = NU * N
        self.rate, self.attitude = o.thrust_rate_limit is not None, o.attitude_limit is not None
        # DAQP's rows: the box on δT first, then δT_i − δT_{i−1} per rotor (rate), then the
        # attitude of stages 1 … N (all general rows of the least-distance form: _chunk).
        self.attitude_row = n + (n if self.rate else 0)
        self.m = self.attitude_row + (N if self.attitude else 0)
        self.A_rate = np.eye(n) - np.eye(n, k=-NU)
        self.eye = np.eye(n)                                 # H of the least-distance form
        self.unmix = np.linalg.inv(design.mix)
        # The warm start's shift: position p of the next solve's set takes position source[p] of
        # this solve's (each block one stage on, its last stage repeated).
        source = [np.minimum(np.arange(NU, n + NU), n - NU + np.arange(n) % NU)]
        if self.rate:
            source.append(n + source[0])
        if self.attitude:
            source.append(self.attitude_row + np.minimum(np.arange(1, N + 1), N - 1))
        self.source = np.concatenate(source)
        self.sense = np.zeros((S, self.m), dtype=np.intc)     # the warm start: last active set, shifted
        self.past = np.zeros((S, design.p, NU))
        self.previous = np.full((S, NU), np.nan)
        self.solve_counts = SolveCounts(S)
        self.seconds, self.solves, self.slowest = 0.0, 0, 0.0    # wall time in DAQP (not logged; bounded)
        self.chunks: dict[int, dict[str, np.ndarray]] = {}
        self.K = condense_chunk(N)
        self.last_k = 0
        self.last_x0 = np.zeros((S, NX))
        self.last_plan = np.full((S, n), np.nan)          # the last plans as δT (NaN after a fallback)
        self._lower, self._upper = np.empty(self.m), np.empty(self.m)
        self.rotor = np.arange(n) % NU                     # the rotor of each box row

    def __getattr__(self, name):
        if name == "design":
            raise AttributeError(name)
        return getattr(self.design, name)

    def _chunk(self, j: int) -> dict[str, np.ndarray]:
        # One BLAS thread for the chunk (one threadpoolctl context: each costs ~1 ms here, measured).
        return _one_thread(self._compute, j)

    def _compute(self, j: int) -> dict[str, np.ndarray]:
        d, N, K = self.design, self.N, self.K
        st, first = d.stages, j * K
        steps = first + np.arange(K)[:, None] + np.arange(N)[None]
        rows = {name: st.get(name, first, K + N - 1)[steps - first]
                for name in ("Phi", "Gamma", "Qd", "Nd", "Rd")}
        P_N = st.get("P", first + N, K)
        H, G, Sx_theta, Su_theta = condense_thrust(rows["Phi"], rows["Gamma"], rows["Qd"], rows["Nd"], rows["Rd"],
                                                   P_N, self.unmix)
        u_ff = st.get("u_ff", first, K + N - 1)[steps - first]                   # (K, N, 2)
        # The least-distance form DAQP solves (its own first step, done here once a control step for
        # every sample): H = LLᵀ, z = Lᵀ δT, so ½δTᵀHδT + fᵀδT = ½zᵀz + (L⁻¹f)ᵀz and a row a of the
        # constraints is a L⁻ᵀ z. DAQP finds H = I diagonal and skips its Cholesky, inverse and
        # products (measured at N = 20, warm: 88 µs a stateless solve with H, 69 µs with I).
        Linv = _lower_inverse(_cholesky(H))
        Rinv = np.ascontiguousarray(np.swapaxes(Linv, -1, -2))                   # δT = Rinv z (C order: DAQP's)
        rows = [Rinv]
        if self.rate:
            rows.append(self.A_rate @ Rinv)
        if self.attitude:
            rows.append(Su_theta @ Rinv)
        data = {"Rinv": Rinv, "A": np.concatenate(rows, axis=1) if len(rows) > 1 else Rinv,
                "Gz": Linv @ G, "thrust_ff": u_ff @ d.mix.T}
        data["finite"] = np.isfinite(data["A"]).all(axis=(1, 2)) & np.isfinite(data["Gz"]).all(axis=(1, 2))
        if self.attitude:
            data["free"] = Sx_theta
            data["theta_ref"] = st.get("theta_ref", first + 1, K + N - 1)[steps - first]
        return data

    def _data(self, k: int) -> dict[str, np.ndarray]:
        j = k // self.K
        if j not in self.chunks:
            for old in [old for old in self.chunks if old < j]:
                del self.chunks[old]
            self.chunks[j] = self._chunk(j)
        return {name: value[k - j * self.K] for name, value in self.chunks[j].items()}

    @property
    def last_u(self) -> np.ndarray:
        """The last plans as commands δu (S, 2N) (NaN after a fallback)."""
        return (self.last_plan.reshape(self.S, self.N, NU) @ self.unmix.T).reshape(self.S, self.n)

    def plan(self, i: int) -> np.ndarray:
        """The predicted δx of stages 1 … N (N, 6) of sample i's last solve (NaN after a fallback)."""
        d, N = self.design, self.N
        x, U = self.last_x0[i], self.last_u[i].reshape(N, NU)
        Phi, Gamma = d.stages.get("Phi", self.last_k, N), d.stages.get("Gamma", self.last_k, N)
        return rolled_out(Phi, Gamma, x, U)

    def step(self, row, j: int, seen: np.ndarray, z: np.ndarray, *, low, high, noise=None, step=None):
        """As RunningMpc.step: u (2, S), cmd (2, S), zdot (0, S), signals (3, S)."""
        d, n, S = self.design, self.n, self.S
        k = int(step) // d.divisor
        d.stages.forget(k)
        data = self._data(k)
        Gz, A, Rinv = data["Gz"], data["A"], data["Rinv"]
        self._finite = bool(data["finite"])
        mix = d.mix
        u_ff0 = row.u_ff[0]
        thrust_ff = data["thrust_ff"].copy()
        thrust_ff[0] = mix @ u_ff0                            # exactly what the flight computer adds
        box = thrust_ff.ravel()
        lower, upper = self._lower, self._upper
        low, high = np.asarray(low, dtype=float).reshape(2, -1), np.asarray(high, dtype=float).reshape(2, -1)
        one = low.shape[1] == 1 and high.shape[1] == 1        # the same rotor range for every sample
        if one:
            np.subtract(low[self.rotor, 0], box, out=lower[:n])
            np.subtract(high[self.rotor, 0], box, out=upper[:n])
        else:
            low, high = np.broadcast_to(low, (2, S)), np.broadcast_to(high, (2, S))
        dx = seen - row.x_ref[0][:, None]
        M = d.stages.get("M", k, 1)[0] if d.p else None
        change = self._rate_change(thrust_ff) if self.rate else None
        CMD, signals = np.empty((NU, S)), np.empty((3, S))
        for i in range(S):
            x0 = dx[:, i] if M is None else self._x0(i, dx[:, i], M)
            if not one:
                np.subtract(low[self.rotor, i], box, out=lower[:n])
                np.subtract(high[self.rotor, i], box, out=upper[:n])
            if change is not None:
                self._rate_bounds(i, thrust_ff, change)
            if self.attitude:
                free = data["free"] @ x0                     # θ deviation of stages 1..N from δx_0 alone
                lower[self.attitude_row:] = -d.options.attitude_limit - data["theta_ref"] - free
                upper[self.attitude_row:] = d.options.attitude_limit - data["theta_ref"] - free
            started = time.perf_counter()
            z, status, iterations = self._solve(Gz @ x0, A, upper, lower, i)
            spent = time.perf_counter() - started
            self.seconds += spent
            self.solves += 1
            self.slowest = max(self.slowest, spent)
            if status == OPTIMAL:
                x = Rinv @ z                                   # δT
                CMD[:, i] = thrust_ff[0] + x[:NU]
                self.last_plan[i] = x
            else:
                CMD[:, i] = mix @ (u_ff0 + d_lqr(self, row, i, dx[:, i]))
                self.sense[i] = 0
                self.last_plan[i] = np.nan
            self.last_x0[i] = x0
            signals[:, i] = (status, iterations, 0.0 if status == OPTIMAL else 1.0)
        self.last_k = k
        np.minimum(np.maximum(CMD, low, out=CMD), high, out=CMD)      # the round-off; the fallback's clip
        U = np.empty((NU, S))                                          # eq. (1), as input_from_thrust
        np.add(CMD[0], CMD[1], out=U[0])
        np.multiply(np.subtract(CMD[0], CMD[1]), d.nominal.arm, out=U[1])
        if d.p:
            self.past[:, 1:] = self.past[:, :-1].copy()
            self.past[:, 0] = (U - u_ff0[:, None]).T
        self.previous[:] = CMD.T
        self.solve_counts.add(step, signals[2].astype(np.int64), signals[1].astype(np.int64))
        return U, CMD, np.zeros((0, S)), signals

    def _solve(self, f, A, upper, lower, i):
        """DAQP on ½zᵀz + fᵀz, lower ≤ Az ≤ upper, from sample i's warm start, cold again where
        that fails: (z, exit flag, iterations)."""
        iterations, flag, sense = 0, REFUSED, self.sense[i]
        if not (np.isfinite(f).all() and self._finite):
            return None, REFUSED, 0                    # data DAQP cannot take (it answers "optimal" with NaN)
        for attempt in (sense, None):
            if attempt is None:
                if not sense.any():
                    break                                       # it was cold already
                attempt = np.zeros_like(sense)
            try:
                x, flag, info = self._daqp(f, A, upper, lower, attempt)
            except (ValueError, TypeError):
                self.model = None
                return None, REFUSED, iterations
            iterations += int(info["iterations"])
            if flag == OPTIMAL and x is not None and np.isfinite(x).all():
                lam = info["lam"]
                sense[:] = ((lam > 0) * ACTIVE + (lam < 0) * (ACTIVE | LOWER))[self.source]
                return x, OPTIMAL, iterations
        return None, (REFUSED if flag == OPTIMAL else int(flag)), iterations

    def _daqp(self, f, A, upper, lower, sense):
        """One DAQP solve from the working set `sense`: (x, exit flag, info). On the loop's one
        workspace (daqp.Model, allocated once): every call passes A, which makes DAQP's update
        structural, so it resets its factorisations and takes the working set from `sense` alone;
        the answer is then the stateless daqp.solve's, bit for bit, whatever the workspace solved
        before (tests/controllers/test_mpc_fast.py), at 38 µs a solve against 69 µs (measured,
        N = 20, warm)."""
        if self.model is None:
            import daqp

            model = daqp.Model()
            exitflag, _ = model.setup(self.eye, f, A, upper, lower, sense.copy())
            if exitflag < 0:
                return None, int(exitflag), {"iterations": 0}
            model.settings = dict(DAQP_SETTINGS)
            self.model = model
        flag = self.model.update(A=A, f=f, bupper=upper, blower=lower, sense=sense.copy())
        if flag < 0:
            return None, int(flag), {"iterations": 0}
        x, _, flag, info = self.model.solve()
        return x, flag, info

    def _x0(self, i, dx, M):
        x0 = M[:, :NX] @ dx                                    # predicted to when the command lands
        for j in range(self.design.p):
            x0 = x0 + M[:, NX + NU * j:NX + NU * (j + 1)] @ self.past[i, j]
        return x0

    def _rate_change(self, thrust_ff):
        """The feedforward's change from stage to stage (N, 2), the rate rows' shift (row 0: per sample)."""
        change = np.zeros((self.N, NU))
        change[1:] = thrust_ff[1:] - thrust_ff[:-1]
        return change

    def _rate_bounds(self, i, thrust_ff, change):
        d, n = self.design, self.n
        step = d.options.thrust_rate_limit * d.period
        first = np.isnan(self.previous[i]).any()
        change[0] = 0.0 if first else thrust_ff[0] - self.previous[i]
        self._lower[n:2 * n] = (-step - change).ravel()
        self._upper[n:2 * n] = (step - change).ravel()
        if first:                                # no command yet: the first is free of the rate limit
            self._lower[n:n + NU], self._upper[n:n + NU] = -np.inf, np.inf

    def state(self) -> dict[str, np.ndarray]:
        return {"sense": self.sense.copy(), "past": self.past.copy(), "previous": self.previous.copy(),
                "counts": self.solve_counts.values.copy()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        for name in ("sense", "past", "previous"):
            np.copyto(getattr(self, name), state[name])
        np.copyto(self.solve_counts.values, state["counts"])
        self.solve_counts.recent.clear()

    def timing(self) -> dict:
        """Wall time in DAQP: total, mean and max per solve, s (running sums: bounded over any run)."""
        return {"solves": self.solves, "total": self.seconds, "mean": self.seconds / max(self.solves, 1),
                "max": self.slowest}
