"""One condensed MPC QP (0.7.0's, on the commands) solved by DAQP (a dual active-set QP solver, cold,
on H itself: the measurement that made it 0.8.0's solver, planquad.controllers.mpc_fast) beside OSQP
as 0.7.0's MPC calls it, and both against cvxpy/Clarabel at 1e-10.

    python bench/bench_mpc_daqp.py

The QP is the figure-eight one of tests/controllers/test_mpc.py (rotors 0-0.45 N, 100 Hz, N = 15)
at two control steps: DAQP solves it cold (no warm start) from H, G·δx_0 and the thrust box;
OSQP gets what CondensedMpc gives it each step (Px, q, l, u, ρ reset, a warm start, solve).
Prints DAQP's exit flag and iterations, the mean wall time of 200 solves each, and each first
command's distance from cvxpy's (N). Asserts nothing; wall times are this machine's.
"""

from __future__ import annotations

import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "controllers")]

import numpy as np  # noqa: E402
import osqp  # noqa: E402
import scipy.linalg  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from planquad.controllers.mpc_condensed import CondensedMpc  # noqa: E402
from planquad.controllers.mpc_options import CONDENSED_SETTINGS  # noqa: E402
from test_mpc import FIGURE_EIGHT, _cvxpy_command, law_for, scenario  # noqa: E402


def main() -> None:
    import daqp

    law = law_for(scenario(FIGURE_EIGHT)).inner
    N, mix = law.options.horizon, law.mix
    for k, dx in [(0, np.array([0.05, 0.0, -0.1, 0.0, 0.02, 0.0])),
                  (37, np.array([-0.2, 0.1, 0.15, -0.05, -0.05, 0.1]))]:
        running = CondensedMpc(law, 1)
        data = running._data(k)
        iu = running.pattern.iu
        upper = np.empty(len(iu[0]))
        upper[running.pattern.P_perm] = data["P_data"]
        H = np.zeros((2 * N, 2 * N))
        H[iu] = upper
        H = H + np.triu(H, 1).T
        q = data["G"] @ dx
        u_ff = law.stages.get("u_ff", k, N)
        thrust_ff = u_ff @ mix.T
        A = scipy.linalg.block_diag(*[mix] * N)
        low, high = (0.0 - thrust_ff).ravel(), (0.45 - thrust_ff).ravel()
        started = time.perf_counter()
        for _ in range(200):
            x, _, flag, info = daqp.solve(H, q, A, high, low, np.zeros(2 * N, dtype=np.intc))
        t_daqp = (time.perf_counter() - started) / 200
        solver = osqp.OSQP()
        P = sp.csc_matrix(np.triu(H))
        solver.setup(P=P, q=q, A=sp.csc_matrix(A), l=low, u=high, **CONDENSED_SETTINGS)
        started = time.perf_counter()
        for _ in range(200):
            solver.update(Px=P.data, q=q, l=low, u=high)
            solver.update_settings(rho=CONDENSED_SETTINGS["rho"])
            solver.warm_start(x=np.zeros(2 * N), y=np.zeros(2 * N))
            result = solver.solve()
        t_osqp = (time.perf_counter() - started) / 200
        reference = _cvxpy_command(law, k, dx, [0.0, 0.0], [0.45, 0.45])
        print(f"k = {k}: DAQP flag {flag}, {info['iterations']} iterations, {t_daqp * 1e3:.3f} ms, "
              f"|cmd - cvxpy| {np.abs(mix @ (u_ff[0] + x[:2]) - reference).max():.1e} N; OSQP "
              f"{result.info.iter} iterations, {t_osqp * 1e3:.3f} ms, "
              f"|cmd - cvxpy| {np.abs(mix @ (u_ff[0] + result.x[:2]) - reference).max():.1e} N")


if __name__ == "__main__":
    main()
