"""The MPC's QP on the rotor thrusts, condensed by a backward recursion, solved by DAQP (0.8.0).

planquad 0.7.0 condensed the QP onto the commands δu (planquad.controllers.mpc_condensed) and
solved it by OSQP. From 0.8.0 the default (`controller.solver: daqp`) takes the rotor thrust
deviations δT_i = mix·δu_i as the unknowns, so that the rotor limits are a box on the unknowns
(DAQP's simple bounds: no constraint rows at all without the optional limits), and builds the
condensed H, G by a backward recursion instead of the stacked products:

    Λ_N = P_N,   Λ_i = Qd_i + Φ_iᵀ Λ_{i+1} Φ_i                      (the cost-to-go of δx_i alone)
    Y_b = Φ_bᵀ Λ_{b+1} Γ'_b + Nd'_b,   D_b = Γ'_bᵀ Λ_{b+1} Γ'_b + Rd'_b     (Γ' = Γ·mix⁻¹, …)
    H_bb = 2 D_b,   H_ab = 2 (Su_b)_aᵀ Y_b (a < b),   G_b = 2 Y_bᵀ Sx_b

with Sx_b = Φ_{b−1}⋯Φ_0 and (Su_b)_a = Φ_{b−1}⋯Φ_{a+1} Γ'_a the prediction's blocks: the same
H and G as the stacked sums (to 1e-12 relative, tests/controllers/test_mpc_fast.py), with
O(N²) instead of O(N³) products. The stage data (planquad.controllers.mpc._Stages) come in
chunks of FAST_CHUNK control steps and the condensed data in chunks of `condense_chunk(N)`
(aligned, so a step's bits never depend on where a run started; bounded memory: the past
chunks are dropped), shared by every sample of a loop (the plants of a sweep).

DAQP (a dual active-set solver: an exact active set, not a tolerance on residuals) is called
through its stateless `daqp.solve`: each solve sets up and factorises from the step's H and the
sample's data alone, warm-started from the sample's own last active set shifted by a stage (an
int array in the flight computer's state, so checkpoints carry it): a pure function of its data,
so a log replays bit for bit and a sweep's row equals its run. (DAQP's `Model` keeps the last
working set of whatever it solved last, across samples: measured, last-bit differences.) Its
settings are fixed (DAQP_SETTINGS, recorded in the summary); its exit flag and iterations are the
per-solve signals; a solve whose flag is not 1 (optimal) is retried cold, and one that still fails
falls back to the clipped discrete LQR, as OSQP's do (planquad.controllers.mpc).
"""

from __future__ import annotations

import time

import numpy as np

from planquad.controllers.mpc_condensed import d_lqr
from planquad.controllers.mpc_options import DAQP_SETTINGS, REFUSED, SolveCounts
from planquad.controllers.mpc_support import _one_thread

NX, NU = 6, 2
FAST_CHUNK = 256        # control steps whose stage data are computed together (0.7.0's: 32)
OPTIMAL = 1             # DAQP's exit flag of an optimal solution; anything else is retried, then falls back
ACTIVE, LOWER = 1, 2    # DAQP's sense bits: in the working set; at its lower bound


def condense_chunk(N: int) -> int:
    """Control steps condensed together: up to 128, and H's (…, 2N, 2N) under ~8 MB at long horizons."""
    return max(1, min(128, 250_000 // (N * N)))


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
    Y = np.empty((K, N, NX, NU))
    H = np.zeros((K, n, n))
    Lam = P_N
    for b in range(N - 1, -1, -1):                             # backward: Λ_{b+1} → Y_b, D_b, Λ_b
        LG = Lam @ Gp[:, b]
        Y[:, b] = PhiT[:, b] @ LG + Np[:, b]
        H[:, NU * b:NU * (b + 1), NU * b:NU * (b + 1)] = 2 * (np.swapaxes(Gp[:, b], -1, -2) @ LG + Rp[:, b])
        Lam = Qd[:, b] + PhiT[:, b] @ Lam @ Phi[:, b]
    G = np.empty((K, n, NX))
    Sx = np.broadcast_to(np.eye(NX), (K, NX, NX))
    Su = np.zeros((K, NX, n))
    Sx_theta, Su_theta = np.empty((K, N, NX)), np.zeros((K, N, n))
    for b in range(N):                                         # forward: Sx_b, Su_b → G_b, H_{·b}
        G[:, NU * b:NU * (b + 1)] = 2 * (np.swapaxes(Y[:, b], -1, -2) @ Sx)
        if b:
            column = 2 * (np.swapaxes(Su[:, :, :NU * b], -1, -2) @ Y[:, b])      # (K, 2b, 2)
            H[:, :NU * b, NU * b:NU * (b + 1)] = column
            H[:, NU * b:NU * (b + 1), :NU * b] = np.swapaxes(column, -1, -2)
        Su = Phi[:, b] @ Su
        Su[:, :, NU * b:NU * (b + 1)] = Gp[:, b]
        Sx = Phi[:, b] @ Sx
        Sx_theta[:, b], Su_theta[:, b] = Sx[:, 4], Su[:, 4]
    H = (H + np.swapaxes(H, -1, -2)) / 2
    return H, G, Sx_theta, Su_theta


class DaqpMpc:
    """One loop's MPC over S samples on DAQP (what MpcLaw.bind makes with solver: daqp): the
    condensed data of each control step shared by the samples, each sample's last active set
    (its warm start) and commands in flight."""

    native = False

    def __init__(self, design, S: int):
        self.design, self.S = design, S
        self.signal_names, self.state_names = design.signal_names, design.lqr.state_names
        self.nominal = design.nominal
        o = design.options
        N = self.N = o.horizon
        self.n = NU * N
        self.rate, self.attitude = o.thrust_rate_limit is not None, o.attitude_limit is not None
        rows = []
        if self.rate:                                           # δT_i − δT_{i−1}, per rotor
            rate = np.eye(self.n) - np.eye(self.n, k=-NU)
            rows.append(rate)
        self.rate_row = 0
        self.attitude_row = self.n if self.rate else 0
        self.m_rows = (self.n if self.rate else 0) + (N if self.attitude else 0)
        self.A_fixed = rows[0] if rows else np.zeros((0, self.n))
        self.unmix = np.linalg.inv(design.mix)
        self.sense = np.zeros((S, self.n + self.m_rows), dtype=np.intc)   # the warm start: last active set, shifted
        self.past = np.zeros((S, design.p, NU))
        self.previous = np.full((S, NU), np.nan)
        self.solve_counts = SolveCounts(S)
        self.seconds = 0.0
        self.solve_times: list[float] = []
        self.chunks: dict[int, dict[str, np.ndarray]] = {}
        self.K = condense_chunk(N)
        self.last_k = 0
        self.last_x0 = np.zeros((S, NX))
        self.last_u = np.full((S, self.n), np.nan)        # the last plan, as commands δu (NaN after a fallback)

    def __getattr__(self, name):
        if name == "design":
            raise AttributeError(name)
        return getattr(self.design, name)

    def _chunk(self, j: int) -> dict[str, np.ndarray]:
        d, N, K = self.design, self.N, self.K
        st, first = d.stages, j * K
        steps = first + np.arange(K)[:, None] + np.arange(N)[None]
        rows = {name: st.get(name, first, K + N - 1)[steps - first] for name in ("Phi", "Gamma", "Qd", "Nd", "Rd")}
        P_N = st.get("P", first + N, K)
        H, G, Sx_theta, Su_theta = _one_thread(condense_thrust, rows["Phi"], rows["Gamma"], rows["Qd"],
                                               rows["Nd"], rows["Rd"], P_N, self.unmix)
        u_ff = st.get("u_ff", first, K + N - 1)[steps - first]                   # (K, N, 2)
        data = {"H": H, "G": G, "thrust_ff": u_ff @ d.mix.T}
        if self.attitude:
            data["free"], data["A_att"] = Sx_theta, Su_theta
            data["theta_ref"] = st.get("theta_ref", first + 1, K + N - 1)[steps - first]
        return data

    def _data(self, k: int) -> dict[str, np.ndarray]:
        j = k // self.K
        if j not in self.chunks:
            for old in [old for old in self.chunks if old < j]:
                del self.chunks[old]
            self.chunks[j] = self._chunk(j)
        return {name: value[k - j * self.K] for name, value in self.chunks[j].items()}

    def plan(self, i: int) -> np.ndarray:
        """The predicted δx of stages 1 … N (N, 6) of sample i's last solve (NaN after a fallback)."""
        d, N = self.design, self.N
        x, U = self.last_x0[i], self.last_u[i].reshape(N, NU)
        Phi, Gamma = d.stages.get("Phi", self.last_k, N), d.stages.get("Gamma", self.last_k, N)
        states = np.empty((N, NX))
        for s in range(N):
            x = Phi[s] @ x + Gamma[s] @ U[s]
            states[s] = x
        return states

    def step(self, row, j: int, seen: np.ndarray, z: np.ndarray, *, low, high, noise=None, step=None):
        """As RunningMpc.step: u (2, S), cmd (2, S), zdot (0, S), signals (3, S)."""
        import daqp

        d, N, n = self.design, self.N, self.n
        k = int(step) // d.divisor
        d.stages.forget(k)
        data = self._data(k)
        H, G = data["H"], data["G"]
        mix = d.mix
        thrust_ff = data["thrust_ff"].copy()
        thrust_ff[0] = mix @ row.u_ff[0]                      # exactly what the flight computer adds
        low = np.broadcast_to(np.asarray(low, dtype=float).reshape(2, -1), (2, self.S))
        high = np.broadcast_to(np.asarray(high, dtype=float).reshape(2, -1), (2, self.S))
        dx = seen - row.x_ref[0][:, None]
        M = d.stages.get("M", k, 1)[0] if d.p else None
        A = self.A_fixed if not self.attitude else np.vstack([self.A_fixed, data["A_att"]])
        cmd_all, signals = np.empty((NU, self.S)), np.empty((3, self.S))
        du_fallback = {}
        for i in range(self.S):
            x0 = dx[:, i] if M is None else self._x0(i, dx[:, i], M)
            f = G @ x0
            lower, upper = self._bounds(i, x0, data, thrust_ff, low[:, i], high[:, i])
            started = time.perf_counter()
            x, status, iterations = self._solve(daqp, H, f, A, upper, lower, i)
            spent = time.perf_counter() - started
            self.seconds += spent
            self.solve_times.append(spent)
            fallback = status != OPTIMAL
            if fallback:
                du_fallback[i] = d_lqr(self, row, i, dx[:, i])
                self.sense[i] = 0
                self.last_u[i] = np.nan
                cmd_all[:, i] = mix @ (row.u_ff[0] + du_fallback[i])
            else:
                cmd_all[:, i] = thrust_ff[0] + x[:NU]
                self.last_u[i] = (x.reshape(N, NU) @ self.unmix.T).ravel()
            self.last_x0[i] = x0
            signals[:, i] = (status, iterations, 1.0 if fallback else 0.0)
        self.last_k = k
        CMD = np.minimum(np.maximum(cmd_all, low), high)       # the solver's round-off; the fallback's clip
        from planquad.vehicle.mixer import input_from_thrust

        U = input_from_thrust(CMD.T, d.nominal.arm).T
        if d.p:
            self.past[:, 1:] = self.past[:, :-1].copy()
            self.past[:, 0] = (U - row.u_ff[0][:, None]).T
        self.previous[:] = CMD.T
        self.solve_counts.add(step, signals[2].astype(np.int64), signals[1].astype(np.int64))
        return U, CMD, np.zeros((0, self.S)), signals

    def _solve(self, daqp, H, f, A, upper, lower, i):
        """DAQP from sample i's warm start, cold again where that fails: (x, exit flag, iterations)."""
        iterations = 0
        for sense in (self.sense[i].copy(), None):
            if sense is None:
                if not self.sense[i].any():
                    break                                       # it was cold already
                sense = np.zeros_like(self.sense[i])
            try:
                x, _, flag, info = daqp.solve(H, f, A, upper, lower, sense, **DAQP_SETTINGS)
            except (ValueError, TypeError):
                return None, REFUSED, iterations
            iterations += int(info["iterations"])
            if flag == OPTIMAL and np.all(np.isfinite(x)):
                self._shift(i, info["lam"])
                return x, OPTIMAL, iterations
        return None, int(flag), iterations

    def _x0(self, i, dx, M):
        x0 = M[:, :NX] @ dx                                    # predicted to when the command lands
        for j in range(self.design.p):
            x0 = x0 + M[:, NX + NU * j:NX + NU * (j + 1)] @ self.past[i, j]
        return x0

    def _bounds(self, i, x0, data, thrust_ff, low, high):
        """DAQP's lower and upper bounds: the box on δT (2N), then the rate rows, then the attitude rows."""
        d, N, n = self.design, self.N, self.n
        lower, upper = np.empty(n + self.m_rows), np.empty(n + self.m_rows)
        lower[:n] = (low[None] - thrust_ff).ravel()
        upper[:n] = (high[None] - thrust_ff).ravel()
        if self.rate:
            r0, step = n, d.options.thrust_rate_limit * d.period
            change = np.zeros((N, NU))
            change[1:] = thrust_ff[1:] - thrust_ff[:-1]
            first = np.isnan(self.previous[i]).any()
            if not first:
                change[0] = thrust_ff[0] - self.previous[i]
            lower[r0:r0 + n] = (-step - change).ravel()
            upper[r0:r0 + n] = (step - change).ravel()
            if first:                                          # no command yet: the first is free of the rate limit
                lower[r0:r0 + NU], upper[r0:r0 + NU] = -np.inf, np.inf
        if self.attitude:
            a0, limit = n + self.attitude_row, d.options.attitude_limit
            free = data["free"] @ x0
            lower[a0:a0 + N] = -limit - data["theta_ref"] - free
            upper[a0:a0 + N] = limit - data["theta_ref"] - free
        return lower, upper

    def _shift(self, i, lam):
        """The next solve's warm start: this solve's active set one stage on (the last stage repeated)."""
        N, n = self.N, self.n
        sense = np.where(lam > 0, ACTIVE, np.where(lam < 0, ACTIVE | LOWER, 0)).astype(np.intc)
        out = self.sense[i]
        for start, width in ((0, NU), (n, NU) if self.rate else (None, 0),
                             (n + self.attitude_row, 1) if self.attitude else (None, 0)):
            if start is None:
                continue
            block = sense[start:start + width * N].reshape(N, width)
            out[start:start + width * N] = np.concatenate([block[1:], block[-1:]]).ravel()

    def state(self) -> dict[str, np.ndarray]:
        return {"sense": self.sense.copy(), "past": self.past.copy(), "previous": self.previous.copy(),
                "counts": self.solve_counts.values.copy()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        for name in ("sense", "past", "previous"):
            np.copyto(getattr(self, name), state[name])
        np.copyto(self.solve_counts.values, state["counts"])
        self.solve_counts.recent.clear()

    def timing(self) -> dict:
        times = np.array(self.solve_times) if self.solve_times else np.zeros(1)
        return {"solves": len(self.solve_times), "total": self.seconds, "mean": float(times.mean()),
                "max": float(times.max())}
