"""The MPC's QP condensed onto the commands (planquad 0.7.0's formulation).

The sparse QP of planquad.controllers.mpc (variables δx_0 … δx_N, δu_0 … δu_{N−1}; 6N + 6
equality rows) has, once the model's equalities are substituted, only the N commands as
unknowns. With the stacked prediction

    δx_i = Sx_i δx_0 + Su_i U,   U = [δu_0; …; δu_{N−1}],
    Sx_0 = I, Su_0 = 0,   Sx_{i+1} = Φ_i Sx_i,   Su_{i+1} = Φ_i Su_i + Γ_i E_i   (E_i: U ↦ δu_i)

the cost Σ_{i<N} δx_iᵀQd_iδx_i + 2δx_iᵀNd_iδu_i + δu_iᵀRd_iδu_i + δx_NᵀP_Nδx_N is
½UᵀHU + (Gδx_0)ᵀU + const with

    H = 2 (Σ_i Su_iᵀ Q_i Su_i + Σ_{i<N} (Su_iᵀ Nd_i E_i + E_iᵀ Nd_iᵀ Su_i) + Σ_{i<N} E_iᵀ Rd_i E_i),
    G = 2 (Σ_i Su_iᵀ Q_i Sx_i + Σ_{i<N} E_iᵀ Nd_iᵀ Sx_i)      (Q_N = P_N)

a dense 2N × 2N Hessian (its upper triangle to OSQP) and the constraints on U alone:
the rotor thrusts mix·δu_i (a box: 2N rows of the mixer, bounds thrust_min/max − mix·u_ff),
optionally the thrust rate (the same rows as the sparse QP's) and the attitude
θ_ref(τ_i) + e_θᵀ(Sx_i δx_0 + Su_i U), i = 1..N (N rows, lower block-triangular, their bounds
shifted by δx_0). H, G and the attitude rows depend on the control step only: they are built
once a step and written into the one solver in place (OSQP's update of Px and Ax, one KKT
factorisation a step for all samples); each sample changes q = Gδx̂_0, the bounds and the
warm start. The answer is the sparse QP's (the same minimiser, to the solver's tolerance:
tests/controllers/test_mpc.py holds both formulations to cvxpy's) with 2N unknowns instead of
8N + 6 (at N = 20: 40 against 166), and the same fixed settings, so it replays bit for bit.
"""

from __future__ import annotations


import numpy as np
import scipy.sparse

from planquad.controllers.mpc_options import CONDENSED_SETTINGS, SolveCounts
from planquad.controllers.mpc_support import (CHUNK, OsqpWarmStart, _csc_order, _csc_structure, _one_thread,
                                              rate_rows, rolled_out, timed_solve)

NX, NU = 6, 2


class CondensedPattern:
    """The condensed QP's fixed sparsity: P the full upper triangle of H (2N × 2N), A the
    thrust rows | rate rows | attitude rows (row i − 1 over the commands of stages 0 … i − 1)."""

    def __init__(self, N: int, mix: np.ndarray, *, rate: bool, attitude: bool):

        self.N, self.mix = N, mix
        self.n = n = NU * N
        self.iu = np.triu_indices(n)
        rows, cols = self.iu
        self.P_perm, _ = _csc_order(rows, cols, n)
        self.P_indices, self.P_indptr = _csc_structure(rows, cols, n, self.P_perm)
        rows, cols, tail = [], [], []
        self.thrust_row = 0
        for i in range(N):
            for r in range(NU):
                for b in range(NU):
                    rows.append(NU * i + r); cols.append(NU * i + b); tail.append(mix[r, b])        # noqa: E702
        self.m = NU * N
        self.rate_row = self.attitude_row = None
        if rate:
            self.rate_row = self.m
            rate_rows(rows, cols, tail, self.rate_row, N, mix, lambda i, b: NU * i + b)
            self.m += NU * N
        self.n_fixed = len(rows)
        if attitude:
            self.attitude_row = self.m
            # stage i (1..N) sees the commands of stages 0..i-1: Su_i[θ, :2i]
            self.att_i = np.concatenate([np.full(NU * i, i) for i in range(1, N + 1)])
            self.att_c = np.concatenate([np.arange(NU * i) for i in range(1, N + 1)])
            rows += list(self.attitude_row + self.att_i - 1); cols += list(self.att_c)
            self.m += N
        self.tail = np.array(tail)
        self.A_perm, _ = _csc_order(rows, cols, n)
        self.A_indices, self.A_indptr = _csc_structure(rows, cols, n, self.A_perm)

    def A_data(self, Su: np.ndarray | None) -> np.ndarray:
        if self.attitude_row is None:
            data = self.tail
        else:
            data = np.concatenate([self.tail, Su[self.att_i, 4, self.att_c]])
        return data[self.A_perm]

    def matrices(self, P_data, A_data):
        P = scipy.sparse.csc_matrix((P_data, self.P_indices, self.P_indptr), shape=(self.n, self.n))
        A = scipy.sparse.csc_matrix((A_data, self.A_indices, self.A_indptr), shape=(self.m, self.n))
        return P, A


def condense(Phi, Gamma, Qd, Nd, Rd, P_N):
    """(H (…, 2N, 2N) symmetric, G (…, 2N, 6), Sx (…, N+1, 6, 6), Su (…, N+1, 6, 2N)) of the stage
    data Phi (…, N, 6, 6), Gamma (…, N, 6, 2), Qd, Nd, Rd (…, N, ·, ·) and P_N (…, 6, 6); batched
    over the leading axes (a chunk of control steps at a time)."""
    Phi, Gamma, Qd, Nd, Rd, P_N = (np.asarray(a, dtype=float) for a in (Phi, Gamma, Qd, Nd, Rd, P_N))
    batch, N = Phi.shape[:-3], Phi.shape[-3]
    n = NU * N
    Sx = np.empty(batch + (N + 1, NX, NX))
    Su = np.zeros(batch + (N + 1, NX, n))
    Sx[..., 0, :, :] = np.eye(NX)
    for i in range(N):
        Sx[..., i + 1, :, :] = Phi[..., i, :, :] @ Sx[..., i, :, :]
        Su[..., i + 1, :, :] = Phi[..., i, :, :] @ Su[..., i, :, :]
        Su[..., i + 1, :, NU * i:NU * (i + 1)] = Gamma[..., i, :, :]
    Q = np.concatenate([Qd, P_N[..., None, :, :]], axis=-3)              # (…, N+1, 6, 6)
    QSu = (Q @ Su).reshape(batch + (-1, n))                              # stacked Q_i Su_i
    QSx = (Q @ Sx).reshape(batch + (-1, NX))
    SuT = np.swapaxes(Su.reshape(batch + (-1, n)), -1, -2)              # (…, 2N, 6(N+1))
    H = SuT @ QSu                                                        # Σ Su_iᵀ Q_i Su_i
    SuN = np.swapaxes(Su[..., :N, :, :], -1, -2) @ Nd                    # (…, N, 2N, 2): Su_iᵀ Nd_i
    cross = np.moveaxis(SuN, -3, -2).reshape(batch + (n, n))             # [:, 2i:2i+2] = Su_iᵀ Nd_i
    H = H + cross + np.swapaxes(cross, -1, -2)
    for i in range(N):
        H[..., NU * i:NU * (i + 1), NU * i:NU * (i + 1)] += Rd[..., i, :, :]
    H = 2 * H
    H = (H + np.swapaxes(H, -1, -2)) / 2
    NSx = np.swapaxes(Nd, -1, -2) @ Sx[..., :N, :, :]                   # (…, N, 2, 6): Nd_iᵀ Sx_i
    G = 2 * (SuT @ QSx + NSx.reshape(batch + (n, NX)))
    return H, G, Sx, Su


class CondensedMpc(OsqpWarmStart):
    """One loop's condensed MPC over S samples (what MpcLaw.bind makes from 0.7.0 on): one OSQP
    solver whose P and A are rewritten in place each control step, each sample's warm start
    (the last plan of commands shifted by a stage, and its duals) and commands in flight."""

    native = False

    def __init__(self, design, S: int):
        self.design, self.S = design, S
        self.signal_names, self.state_names = design.signal_names, design.lqr.state_names
        self.nominal = design.nominal
        o = design.options
        self.pattern = CondensedPattern(o.horizon, design.mix, rate=o.thrust_rate_limit is not None,
                                        attitude=o.attitude_limit is not None)
        self.solver = None
        self.rho_initial = False
        self.x_warm = np.zeros((S, self.pattern.n))
        self.y_warm = np.zeros((S, self.pattern.m))
        self.past = np.zeros((S, design.p, NU))
        self.previous = np.full((S, NU), np.nan)
        self.solve_counts = SolveCounts(S)                 # solves, fallbacks, iterations, most (S, 4)
        self.seconds = 0.0
        self.solve_times: list[float] = []
        self.chunks: dict[int, dict[str, np.ndarray]] = {}
        self.last_k = 0                                  # the last solve's control step, x̂_0 and plan
        self.last_x0 = np.zeros((S, NX))
        self.last_u = np.full((S, self.pattern.n), np.nan)

    def __getattr__(self, name):
        if name == "design":
            raise AttributeError(name)
        return getattr(self.design, name)

    def _chunk(self, j: int) -> dict[str, np.ndarray]:
        """The condensed data of the control steps j·CHUNK … (j + 1)·CHUNK − 1, batched (aligned
        chunks, as the stage data's: a step's bits never depend on where a run started)."""

        d, N, pattern = self.design, self.design.options.horizon, self.pattern
        st, first = d.stages, j * CHUNK
        steps = first + np.arange(CHUNK)[:, None] + np.arange(N)[None]        # (CHUNK, N) stage indices
        names = ("Phi", "Gamma", "Qd", "Nd", "Rd")
        rows = {name: st.get(name, first, CHUNK + N - 1)[steps - first] for name in names}
        P_N = st.get("P", first + N, CHUNK)
        # One BLAS thread: batched (2N × 6(N+1)) products whose OpenBLAS threads, waiting on a
        # loaded machine, cost more than the products (planquad.controllers.mpc._one_thread).
        H, G, Sx, Su = _one_thread(condense, *(rows[name] for name in names), P_N)
        data = {"P_data": H[:, pattern.iu[0], pattern.iu[1]][:, pattern.P_perm], "G": G}
        if pattern.attitude_row is not None:
            data["A_data"] = np.stack([pattern.A_data(Su[c]) for c in range(CHUNK)])
            data["free"] = Sx[:, 1:, 4, :].copy()                           # θ of stages 1..N from δx_0
        else:
            data["A_data"] = np.broadcast_to(pattern.A_data(None), (CHUNK, len(pattern.tail)))
        return data

    def _data(self, k: int) -> dict[str, np.ndarray]:

        j = k // CHUNK
        if j not in self.chunks:
            for old in [old for old in self.chunks if old < j]:
                del self.chunks[old]
            self.chunks[j] = self._chunk(j)
        return {name: value[k - j * CHUNK] for name, value in self.chunks[j].items()}

    def plan(self, i: int) -> np.ndarray:
        """The predicted δx of stages 1 … N (N, 6) of sample i's last solve (NaN after a fallback)."""
        d, N = self.design, self.design.options.horizon
        x, U = self.last_x0[i], self.last_u[i].reshape(N, NU)
        Phi, Gamma = d.stages.get("Phi", self.last_k, N), d.stages.get("Gamma", self.last_k, N)
        return rolled_out(Phi, Gamma, x, U)

    def _solver(self, P_data, A_data, q, l, u):
        if self.solver is None:
            import osqp

            P, A = self.pattern.matrices(P_data, A_data)
            self._held = (P, A)         # the solver's setup arrays, alive as long as it is
            solver = osqp.OSQP()
            solver.setup(P=P, q=q, A=A, l=l, u=u, **CONDENSED_SETTINGS)
            self.solver = solver
            self.rho_initial = True
            return solver, True
        return self.solver, False

    def step(self, row, j: int, seen: np.ndarray, z: np.ndarray, *, low, high, noise=None, step=None):
        """As RunningMpc.step: u (2, S), cmd (2, S), zdot (0, S), signals (3, S)."""
        d, pattern = self.design, self.pattern
        k = int(step) // d.divisor
        st = d.stages
        st.forget(k)
        data = self._data(k)
        # Owned copies: OSQP's interface reads these buffers after the call (views into a chunk that
        # is later dropped left it a garbage P: "new KKT matrix is not quasidefinite", measured).
        P_data, A_data, G = data["P_data"].copy(), np.array(data["A_data"]), data["G"]
        u_ff, thrust_ff, low, high, dx, M, theta_ref, du_all, signals = self._step_inputs(row, seen, k, low, high)
        current = False                          # the solver holds this step's matrices
        for i in range(self.S):
            x0 = self._x0(i, dx[:, i], M)
            q = G @ x0
            l, u = self._bounds(i, x0, data.get("free"), thrust_ff, low[:, i], high[:, i], theta_ref)

            def attempt():
                solver, fresh = self._solver(P_data, A_data, q, l, u)
                if not current and not fresh and pattern.attitude_row is not None:
                    solver.update(Px=P_data, Ax=A_data, q=q, l=l, u=u)
                elif not current and not fresh:      # A is fixed without attitude rows: P alone
                    solver.update(Px=P_data, q=q, l=l, u=u)
                elif not fresh:
                    solver.update(q=q, l=l, u=u)
                if not self.rho_initial:
                    solver.update_settings(rho=CONDENSED_SETTINGS["rho"])
                solver.warm_start(x=self.x_warm[i], y=self.y_warm[i])
                return solver.solve(raise_error=False)

            result, status, iterations, fallback = timed_solve(self, attempt)
            current = self.solver is not None    # the solver holds this step's matrices (dropped if refused)
            if fallback:
                du = d_lqr(self, row, i, dx[:, i])
                self.last_u[i] = np.nan
            else:
                du = result.x[:NU].copy()
                self.last_u[i] = result.x
                self._shift(i, result.x, result.y)
            self.last_x0[i] = x0
            du_all[:, i] = du
            signals[:, i] = (status, iterations, 1.0 if fallback else 0.0)
        self.last_k = k
        return self._commands(step, u_ff, du_all, low, high, signals)

    def _x0(self, i, dx, M):
        x0 = dx
        if M is not None:                       # predicted to when the command lands
            x0 = M[:, :NX] @ dx
            for j in range(self.design.p):
                x0 = x0 + M[:, NX + NU * j:NX + NU * (j + 1)] @ self.past[i, j]
        return x0

    def _bounds(self, i, x0, free, thrust_ff, low, high, theta_ref):
        d, pattern, N = self.design, self.pattern, self.design.options.horizon
        l, u = np.empty(pattern.m), np.empty(pattern.m)
        l[:NU * N] = (low[None] - thrust_ff).ravel()
        u[:NU * N] = (high[None] - thrust_ff).ravel()
        if pattern.rate_row is not None:
            r0, step = pattern.rate_row, d.options.thrust_rate_limit * d.period
            change = np.zeros((N, NU))
            change[1:] = thrust_ff[1:] - thrust_ff[:-1]
            if not np.isnan(self.previous[i]).any():
                change[0] = thrust_ff[0] - self.previous[i]
            l[r0:r0 + NU * N] = (-step - change).ravel()
            u[r0:r0 + NU * N] = (step - change).ravel()
            if np.isnan(self.previous[i]).any():    # no command yet: the first is free of the rate limit
                l[r0:r0 + NU], u[r0:r0 + NU] = -np.inf, np.inf
        if pattern.attitude_row is not None:
            a0, limit = pattern.attitude_row, d.options.attitude_limit
            free = free @ x0                         # θ deviation of stages 1..N from δx_0 alone
            l[a0:a0 + N] = -limit - theta_ref - free
            u[a0:a0 + N] = limit - theta_ref - free
        return l, u

    def _shift(self, i, x, y):
        """The next solve's warm start: the plan one stage on (the last command repeated), duals likewise."""
        N, pattern = self.design.options.horizon, self.pattern
        inputs = x.reshape(N, NU)
        self.x_warm[i] = np.concatenate([inputs[1:], inputs[-1:]]).ravel()
        ys = y.copy()
        for start, width in ((pattern.thrust_row, NU), (pattern.rate_row, NU), (pattern.attitude_row, 1)):
            if start is None:
                continue
            block = y[start:start + width * N].reshape(N, width)
            ys[start:start + width * N] = np.concatenate([block[1:], block[-1:]]).ravel()
        self.y_warm[i] = ys


def d_lqr(running, row, i, dx) -> np.ndarray:
    """The fallback's δu: the discrete LQR's with its predictor terms, unclipped (RunningMpc._lqr)."""
    design = running.design
    gains = design.gains.full(np.array([float(row.t[0])]))[0]
    du = -(gains[:, :NX] @ dx)
    for j in range(design.p):
        du = du - gains[:, NX + NU * j:NX + NU * (j + 1)] @ running.past[i, j]
    return du
