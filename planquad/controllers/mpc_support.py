"""What both of the MPC's QP formulations (planquad.controllers.mpc's sparse one, 0.6.0's, and
mpc_condensed's) share: the chunk of control steps whose data are computed together, BLAS held
to one thread while they are, and the CSC sparsity patterns OSQP is given."""

from __future__ import annotations

import time

import numpy as np

from planquad.controllers.mpc_options import REFUSED, SOLVED
from planquad.vehicle.mixer import input_from_thrust

CHUNK = 32          # grid indices whose stage data are computed together (aligned: blocking-independent)

_THREADPOOLS: list = []      # one ThreadpoolController, made at first use


def _one_thread(function, *args, **kwargs):
    """function(*args, **kwargs) with one BLAS thread. One controller for the process: each
    threadpool_limits() call finds the loaded libraries again (measured ~40 ms a call here, loaded)."""
    if not _THREADPOOLS:
        from threadpoolctl import ThreadpoolController

        _THREADPOOLS.append(ThreadpoolController())
    with _THREADPOOLS[0].limit(limits=1, user_api="blas"):
        return function(*args, **kwargs)


def _csc_order(rows, cols, n):
    rows, cols = np.asarray(rows), np.asarray(cols)
    order = np.lexsort((rows, cols))
    key = cols[order] * (10 * n + 10) + rows[order]
    if np.any(np.diff(key) == 0):
        raise AssertionError("duplicate entries in the MPC's sparsity pattern")
    return order, None


def _csc_structure(rows, cols, n, order):
    rows, cols = np.asarray(rows)[order], np.asarray(cols)[order]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, cols + 1, 1)
    return rows.astype(np.int64), np.cumsum(indptr)


def rate_rows(rows: list, cols: list, tail: list, first: int, N: int, mix: np.ndarray, column) -> None:
    """Append to (rows, cols, tail) the thrust-rate limit's constraint rows first … first + 2N − 1:
    row first + 2i + r is rotor r's thrust at stage i (mix · u_i) less, for i > 0, its thrust at
    stage i − 1; column(i, b) is input b of stage i's column in the QP's variables."""
    for i in range(N):
        for r in range(2):
            for b in range(2):
                rows.append(first + 2 * i + r); cols.append(column(i, b)); tail.append(mix[r, b])   # noqa: E702
                if i > 0:
                    rows.append(first + 2 * i + r); cols.append(column(i - 1, b)); tail.append(-mix[r, b])   # noqa: E702


def timed_solve(running, attempt):
    """attempt() — an update and solve of running.solver — timed into running.seconds and
    running.solve_times. OSQP refusing the problem's data (a bound beyond its 1e30 "infinity" on
    the wrong side, from an extreme nominal model) is a solve that failed: the solver is dropped,
    to be set up afresh with the step's matrices for the next solve. Returns (result or None,
    status, iterations, fallback): a fallback takes the clipped LQR's command."""
    from osqp import OSQPException

    started = time.perf_counter()
    try:
        result = attempt()
    except (ValueError, OSQPException):
        running.solver, result = None, None
    spent = time.perf_counter() - started
    running.seconds += spent
    running.solve_times.append(spent)
    if result is None:
        return None, REFUSED, 0, True
    status = int(result.info.status_val)
    running.rho_initial = int(result.info.rho_updates) == 0
    return result, status, int(result.info.iter), status != SOLVED or not np.all(np.isfinite(result.x))


def rolled_out(Phi: np.ndarray, Gamma: np.ndarray, x: np.ndarray, U: np.ndarray) -> np.ndarray:
    """The stages' δx (N, 6) from δx₀ x (6,) under the commands U (N, 2): x ← Φₛx + Γₛuₛ, the
    plan a solve predicts (Phi (N, 6, 6), Gamma (N, 6, 2))."""
    states = np.empty((len(U), Phi.shape[-1]))
    for s in range(len(U)):
        x = Phi[s] @ x + Gamma[s] @ U[s]
        states[s] = x
    return states


class OsqpWarmStart:
    """The checkpoint and timing of an OSQP MPC over S samples (RunningMpc's sparse QP,
    CondensedMpc's): its warm starts x_warm, y_warm, the predictor's past commands, the previous
    command, the solve counts, and solve_times, seconds (s) of the solver calls."""

    def state(self) -> dict[str, np.ndarray]:
        return {"x_warm": self.x_warm.copy(), "y_warm": self.y_warm.copy(), "past": self.past.copy(),
                "previous": self.previous.copy(), "counts": self.solve_counts.values.copy()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        for name in ("x_warm", "y_warm", "past", "previous"):
            np.copyto(getattr(self, name), state[name])
        np.copyto(self.solve_counts.values, state["counts"])
        self.solve_counts.recent.clear()
        self.rho_initial = False

    def _step_inputs(self, row, seen: np.ndarray, k: int, low, high):
        """What a step's solves start from (RunningMpc's and CondensedMpc's alike), at control step
        k: u_ff (N, 2) from the stages with row's feedforward where the command lands, the rotors'
        feedforward thrust_ff (N, 2), the limits low and high as (2, S), δx_k = seen − x_ref (6, S),
        the predictor's M (or None), the attitude limit's θ_ref (N, or None), and du_all (2, S)
        and signals (3, S) to fill."""
        d, N = self.design, self.design.options.horizon
        st = d.stages
        u_ff = st.get("u_ff", k, N).copy()
        u_ff[0] = row.u_ff[0]                                # exactly what the flight computer adds
        mix = d.mix
        thrust_ff = mix[None, :, 0] * u_ff[:, 0:1] + mix[None, :, 1] * u_ff[:, 1:2]     # (N, 2)
        low = np.broadcast_to(np.asarray(low, dtype=float).reshape(2, -1), (2, self.S))
        high = np.broadcast_to(np.asarray(high, dtype=float).reshape(2, -1), (2, self.S))
        dx = seen - row.x_ref[0][:, None]                    # (6, S) δx_k
        M = st.get("M", k, 1)[0] if d.p else None
        theta_ref = st.get("theta_ref", k, N + 1)[1:] if d.options.attitude_limit is not None else None
        return u_ff, thrust_ff, low, high, dx, M, theta_ref, np.empty((2, self.S)), np.empty((3, self.S))

    def _commands(self, step, u_ff, du_all, low, high, signals):
        """The commands of all samples at once from the solves' du_all (2, S): the same elementwise
        operations as sample by sample. Returns (u (2, S), cmd (2, S), zdot (0, S), signals)."""
        d, mix = self.design, self.design.mix
        U = u_ff[0][:, None] + du_all
        CMD = mix[:, 0:1] * U[0] + mix[:, 1:2] * U[1]
        CMD = np.minimum(np.maximum(CMD, low), high)     # the solver's tolerance; the fallback's clip
        U = input_from_thrust(CMD.T, d.nominal.arm).T
        if d.p:
            self.past[:, 1:] = self.past[:, :-1].copy()
            self.past[:, 0] = (U - u_ff[0][:, None]).T
        self.previous[:] = CMD.T
        self.solve_counts.add(step, signals[2].astype(np.int64), signals[1].astype(np.int64))
        return U, CMD, np.zeros((0, self.S)), signals

    def timing(self) -> dict:
        """Wall time in the solver (update + solve): total, mean and max per solve, s."""
        times = np.array(self.solve_times) if self.solve_times else np.zeros(1)
        return {"solves": len(self.solve_times), "total": self.seconds, "mean": float(times.mean()),
                "max": float(times.max())}
