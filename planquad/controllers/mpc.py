"""Linear time-varying MPC along the inversion reference (controller.feedback: mpc).

The flight computer (planquad.avionics.flight_computer) calls the MPC every control period
T at t_k = k·T with the state it sees; the command lands at t_k + D (D the latency) and is
held over [t_k + D, t_{k+1} + D). In deviations about the reference (δx = x − x_ref,
δu = u − u_ff at the time a command acts), stage i of the horizon sits at the landing
instants τ_i = t_k + D + i·T, and the QP is

    minimise   Σ_{i<N} δx_iᵀQd_iδx_i + 2 δx_iᵀNd_iδu_i + δu_iᵀRd_iδu_i  +  δx_NᵀP_Nδx_N
    subject to δx_0 = x̂(t_k + D)                          (predicted through the commands in flight)
               δx_{i+1} = Φ_i δx_i + Γ_i δu_i              (the ZOH model of eq. 5's Jacobians at τ_i)
               thrust_min ≤ mix·(u_ff(τ_i) + δu_i) ≤ thrust_max          (each rotor, each stage)
               |mix·(u_i − u_{i−1})| ≤ thrust_rate·T                      (optional; u_{−1} the last command)
               |θ_ref(τ_i) + δθ_i| ≤ attitude, i = 1..N                    (optional)

with Φ_i, Γ_i, Qd_i, Rd_i, Nd_i the discrete design's (planquad.controllers.discrete:
zoh_with_delay, sampled_cost, Van Loan's exact sampled cost) and P_N the DARE's solution of
that design at τ_N (the discrete LQR's cost-to-go as terminal cost). x̂(t_k + D) is the
delay predictor's (discrete.predictor_gains with K0 = I) from δx_k and the MPC's own
commands still in flight. Without active constraints the first δu_0 is the finite-horizon
discrete LQR's, and on a time-invariant reference the DARE's: −K δx_0
(tests/controllers/test_mpc.py).

From 0.8.0 it is solved by DAQP on the rotor thrusts (planquad.controllers.mpc_fast, DaqpMpc,
what MpcLaw.bind makes with controller.solver: daqp, the default); with solver: osqp, and for the
logs of 0.7.0 (planquad.version.BEFORE_MPC_FAST), by OSQP condensed onto the commands
(planquad.controllers.mpc_condensed, CondensedMpc); the sparse form below (RunningMpc: states and
commands as variables) is 0.6.0's, kept for its logs (planquad.version.BEFORE_MPC_CONDENSED). Either way one
solver for a loop's samples, whose QPs share P and A at a step; each sample warm-started from its
last solution shifted by one stage. The answer is a pure function of the QP's data and the warm start,
so a log replays bit for bit and a sweep's row equals its run: the settings are fixed
(SETTINGS: no time limit (1e10 s); a fixed adaptive-ρ interval, since OSQP's default interval 0 sets
it from the measured setup time; ρ reset to its initial value before every solve; no Ruiz
scaling, which also took the iterations from 195 to 60 a solve on case_b_mpc), and the warm start is part of the flight computer's
state (checkpoints carry it). A solve whose status is not "solved" falls back to the
discrete LQR's command (with its predictor terms) clipped to the rotor limits; per solve the
status, iterations and fallback are signals (/planquad/controller), and the run's summary
counts them (`mpc`). Solve times are wall-clock: not logged (a log must re-derive bit for
bit), measured by `timing()` and bench/bench_mpc.py.

This runs in Python: it is a per-solve feature at the control rate, not a per-physics-step
one, and has no C twin. The physics steps between its solves (the command held, the sensors,
filter, delay line, disturbances, records and verdicts) run in the flight computer's C loop
(planquad.sim.native.held), one C call a control period, bit for bit as in Python.
"""

from __future__ import annotations


import numpy as np
import scipy.linalg
import scipy.sparse

from planquad.controllers.discrete import (
    DiscreteGains,
    predictor_gains,
    sampled_cost,
    split_delay,
    zoh_with_delay,
)
from planquad.controllers.doubling import dare_doubling
from planquad.controllers.mpc_options import (  # noqa: F401
    MAX_HORIZON,
    REFUSED,
    SETTINGS,
    SOLVED,
    MpcOptions,
    SolveCounts,
    mpc_summary,
)
from planquad.controllers.mpc_support import (CHUNK, OsqpWarmStart, _csc_order, _csc_structure,  # noqa: F401
                                              _one_thread, rate_rows, timed_solve)
from planquad.controllers.mpc_fast import FAST_CHUNK, sampled_stages
from planquad.controllers.tracking import TrackingLaw
from planquad.controllers.weights import LqrWeights
from planquad.errors import DesignError
from planquad.vehicle.dynamics import jacobians
from planquad.vehicle.mixer import mixer
from planquad.vehicle.params import Vehicle

NX, NU = 6, 2
SIGNALS = ("mpc_status", "mpc_iterations", "mpc_fallback")


class _Stages:
    """The stage data on the control grid c = 0, 1, …: at τ_c = (c·divisor + delay)·h (clamped at
    the reference's end) Φ, Γ, Qd, Rd, Nd, P (DARE), u_ff, θ_ref; at t_c = c·divisor·h the delay
    predictor [e^{AD} | …]. Computed CHUNK indices at a time, always the same chunks: the data of
    an index never depend on where a run started."""

    def __init__(self, law: "MpcLaw", chunk: int = CHUNK):
        self.law, self.chunk = law, chunk
        self.chunks: dict[int, dict[str, np.ndarray]] = {}

    def _chunk(self, j: int) -> dict[str, np.ndarray]:
        # One BLAS thread: these are 6×6 problems, and OpenBLAS's threads waiting on a loaded
        # machine made them 40× slower (measured: 56 s against 1.4 s for half a second of flight).
        return _one_thread(self._compute, j)

    def _compute(self, j: int) -> dict[str, np.ndarray]:
        law = self.law
        CHUNK = self.chunk
        c = np.arange(j * CHUNK, (j + 1) * CHUNK)
        t_end = getattr(law.trajectory, "t_end", np.inf)
        tau = np.minimum((c * law.divisor + law.delay_steps) * law.h, t_end)
        _, x_ref, u_ff = law.lqr.reference(tau)
        A, B = jacobians(x_ref, u_ff, law.nominal)
        fast = law.options.solver == "daqp"        # 0.8.0's: one batched exponential for model and cost
        if fast:
            Phi, Gamma, Qd, Rd, Nd = sampled_stages(A, B, law.weights.Q_matrix, law.weights.R_matrix, law.period)
        else:
            Phi, Gamma, _, _ = zoh_with_delay(A, B, law.period, 0.0)
            Qd, Rd, Nd = sampled_cost(A, B, law.weights.Q_matrix, law.weights.R_matrix, law.period, 0)
        if law.options.terminal == "doubling":
            P, settled = dare_doubling(Phi, Gamma, Qd, Rd, Nd, fused=fast)
        else:                                   # planquad 0.6.0's: scipy's DARE stage by stage
            P, settled = np.empty_like(Qd), np.zeros(CHUNK, dtype=bool)
        for i in np.flatnonzero(~settled):
            try:
                P[i] = scipy.linalg.solve_discrete_are(Phi[i], Gamma[i], Qd[i], Rd[i], s=Nd[i])
            except (np.linalg.LinAlgError, ValueError) as error:
                raise DesignError(f"the MPC's terminal cost cannot be designed: the discrete ARE has no "
                                  f"stabilising solution at t = {tau[i]:.6g} s ({error}); check the nominal "
                                  f"`model:`, controller.rate and controller.Q, R") from None
        data = {"Phi": Phi, "Gamma": Gamma, "Qd": Qd, "Rd": Rd, "Nd": Nd, "P": P, "u_ff": u_ff,
                "theta_ref": x_ref[:, 4].copy()}
        if law.p:
            t = c * law.divisor * law.h
            _, x_k, u_k = law.lqr.reference(t)
            A_k, B_k = jacobians(x_k, u_k, law.nominal)
            data["M"] = predictor_gains(A_k, B_k, np.broadcast_to(np.eye(NX), A_k.shape), law.period, law.delay)
        return data

    def forget(self, before: int) -> None:
        """Drop the chunks wholly before grid index `before`: the past, never asked for again."""
        for j in [j for j in self.chunks if (j + 1) * self.chunk <= before]:
            del self.chunks[j]

    def get(self, name: str, first: int, n: int) -> np.ndarray:
        """Rows first … first + n − 1 of one field, (n, ...)."""
        last, CHUNK = first + n - 1, self.chunk
        for j in range(first // CHUNK, last // CHUNK + 1):
            if j not in self.chunks:
                self.chunks[j] = self._chunk(j)
        rows = [self.chunks[j][name][max(first, j * CHUNK) - j * CHUNK:min(last, (j + 1) * CHUNK - 1) - j * CHUNK + 1]
                for j in range(first // CHUNK, last // CHUNK + 1)]
        return np.concatenate(rows) if len(rows) > 1 else rows[0]


class _Pattern:
    """The QP's fixed sparsity: variables w = [δx_0 … δx_N, δu_0 … δu_{N−1}], P (upper triangle)
    and A in CSC with a data order that each solve fills from the stage arrays."""

    def __init__(self, N: int, mix: np.ndarray, *, rate: bool, attitude: bool):
        self.N, self.mix = N, mix
        self.n = (N + 1) * NX + N * NU
        xi = lambda i, a: i * NX + a                        # noqa: E731
        ui = lambda i, b: (N + 1) * NX + i * NU + b         # noqa: E731
        ia, ib = np.triu_indices(NX)
        ra, rb = np.triu_indices(NU)
        self.tri = (ia, ib, ra, rb)
        rows, cols = [], []
        for i in range(N):
            rows += [xi(i, a) for a in ia]; cols += [xi(i, b) for b in ib]                     # noqa: E702
        for i in range(N):
            rows += [xi(i, a) for a in range(NX) for _ in range(NU)]
            cols += [ui(i, c) for _ in range(NX) for c in range(NU)]
        for i in range(N):
            rows += [ui(i, a) for a in ra]; cols += [ui(i, b) for b in rb]                     # noqa: E702
        rows += [xi(N, a) for a in ia]; cols += [xi(N, b) for b in ib]                         # noqa: E702
        self.P_perm, self.P_shape = _csc_order(rows, cols, self.n)
        self.P_indices, self.P_indptr = _csc_structure(rows, cols, self.n, self.P_perm)
        # A: init (6) | dynamics (6N) | thrust (2N) | rate (2N) | attitude (N)
        rows, cols, fixed = [], [], []
        for a in range(NX):
            rows.append(a); cols.append(xi(0, a)); fixed.append(1.0)                           # noqa: E702
        for i in range(N):
            for a in range(NX):
                rows.append(NX + NX * i + a); cols.append(xi(i + 1, a)); fixed.append(1.0)     # noqa: E702
        self.n_fixed_head = len(rows)
        for i in range(N):                                  # −Φ_i, row-major
            for a in range(NX):
                for b in range(NX):
                    rows.append(NX + NX * i + a); cols.append(xi(i, b))                        # noqa: E702
        for i in range(N):                                  # −Γ_i, row-major
            for a in range(NX):
                for b in range(NU):
                    rows.append(NX + NX * i + a); cols.append(ui(i, b))                        # noqa: E702
        tail = []
        self.thrust_row = NX * (N + 1)
        for i in range(N):
            for r in range(NU):
                for b in range(NU):
                    rows.append(self.thrust_row + NU * i + r); cols.append(ui(i, b)); tail.append(mix[r, b])   # noqa: E702
        self.m = self.thrust_row + NU * N
        self.rate_row = self.attitude_row = None
        if rate:
            self.rate_row = self.m
            rate_rows(rows, cols, tail, self.rate_row, N, mix, ui)
            self.m += NU * N
        if attitude:
            self.attitude_row = self.m
            for i in range(1, N + 1):
                rows.append(self.attitude_row + i - 1); cols.append(xi(i, 4)); tail.append(1.0)                 # noqa: E702
            self.m += N
        self.head, self.tail = np.array(fixed), np.array(tail)
        self.A_perm, _ = _csc_order(rows, cols, self.n)
        self.A_indices, self.A_indptr = _csc_structure(rows, cols, self.n, self.A_perm)

    def P_data(self, Qd, Nd, Rd, P_N) -> np.ndarray:
        """½wᵀPw's upper triangle (2·costs) in CSC order, from Qd (N, 6, 6), Nd (N, 6, 2), Rd (N, 2, 2)."""
        ia, ib, ra, rb = self.tri
        data = np.concatenate([(2 * Qd[:, ia, ib]).ravel(), (2 * Nd).ravel(), (2 * Rd[:, ra, rb]).ravel(),
                               2 * P_N[ia, ib]])
        return data[self.P_perm]

    def A_data(self, Phi, Gamma) -> np.ndarray:
        data = np.concatenate([self.head, (-Phi).ravel(), (-Gamma).ravel(), self.tail])
        return data[self.A_perm]

    def matrices(self, P_data, A_data):
        P = scipy.sparse.csc_matrix((P_data, self.P_indices, self.P_indptr), shape=(self.n, self.n))
        A = scipy.sparse.csc_matrix((A_data, self.A_indices, self.A_indptr), shape=(self.m, self.n))
        return P, A


class MpcLaw:
    """The MPC as the flight computer's law: the discrete LQR's table (TrackingLaw with
    DiscreteGains: x_ref, u_ff, the fallback's gains) and the QP above. `bind(S)` makes the
    running MPC of one loop (its solver, warm starts, commands in flight)."""

    native = False
    not_native_because = "the MPC solves a QP per control period in Python (OSQP)"
    # Called by the flight computer at its control steps only: the physics steps between, the
    # command held, may run in the flight computer's C loop (planquad.sim.native.held).
    held_between_ticks = True
    signal_names = SIGNALS

    def __init__(self, trajectory, nominal: Vehicle, weights: LqrWeights, options: MpcOptions, *,
                 timestep: float, divisor: int, delay_steps: int, spacing: float):
        self.trajectory, self.nominal, self.weights, self.options = trajectory, nominal, weights, options
        self.h, self.divisor, self.delay_steps = float(timestep), int(divisor), int(delay_steps)
        self.period, self.delay = self.divisor * self.h, self.delay_steps * self.h
        m, rest = split_delay(self.period, self.delay)
        self.p = m + (1 if rest > 0 else 0)
        self.gains = DiscreteGains(trajectory, nominal, weights, period=self.period, delay=self.delay,
                                   spacing=spacing)
        self.lqr = TrackingLaw(trajectory, nominal, self.gains, r=weights.R)
        # The table the flight computer reads each block: x_ref and u_ff; its gains are the
        # fallback's, which it takes from self.gains at the fallback's time (d_lqr), never from the
        # table, so the table is made without them (the discrete DARE at every knot, scipy's, was
        # 0.98 s of a 20 s run at 100 Hz: measured). The same bits: only K, never read, is zero.
        self.table_law = TrackingLaw(trajectory, nominal, None, r=weights.R)
        self.mix = mixer(nominal.arm)
        # The stage data in chunks of 32 control steps (0.7.0's, with OSQP) or FAST_CHUNK (0.8.0's DAQP path).
        self.stages = _Stages(self, FAST_CHUNK if options.solver == "daqp" else CHUNK)
        self.pattern = _Pattern(options.horizon, self.mix, rate=options.thrust_rate_limit is not None,
                                attitude=options.attitude_limit is not None)
        self.last: RunningMpc | None = None      # the latest loop's, for the run's summary

    def __getattr__(self, name):          # the table's law: tabulate, reference, state_names, ...
        if name in ("lqr", "table_law", "__setstate__", "__getstate__"):
            raise AttributeError(name)
        return getattr(self.lqr, name)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "last"} | {"last": None}

    # The table's law with one BLAS thread, as the stages are: its knots' DAREs are 12×12 problems
    # whose OpenBLAS threads, waiting on a loaded machine, took 23 ms a triangular solve (measured
    # under a load of 7 on 2 cores: 1.08 s of a 3.7 s MPC run; the same bits either way).
    def tabulate(self, *args, **kwargs):
        return _one_thread(self.table_law.tabulate, *args, **kwargs)

    def evaluate(self, *args, **kwargs):
        return _one_thread(self.lqr.evaluate, *args, **kwargs)

    def initial_command(self, *args, **kwargs):
        return _one_thread(self.lqr.initial_command, *args, **kwargs)

    def __repr__(self) -> str:
        return f"MpcLaw({self.options})"

    def bind(self, S: int):
        """The running MPC of a loop of S samples: the condensed QP (0.7.0's,
        planquad.controllers.mpc_condensed) or, for logs of 0.6.0, the sparse one (RunningMpc)."""
        if self.options.solver == "daqp":
            from planquad.controllers.mpc_fast import DaqpMpc

            self.last = DaqpMpc(self, S)
        elif self.options.formulation == "condensed":
            from planquad.controllers.mpc_condensed import CondensedMpc

            self.last = CondensedMpc(self, S)
        else:
            self.last = RunningMpc(self, S)
        return self.last

    def template(self):
        """The QP's matrices at k = 0: what every solver is set up (scaled) with."""
        N, st = self.options.horizon, self.stages
        P = self.pattern.P_data(st.get("Qd", 0, N), st.get("Nd", 0, N), st.get("Rd", 0, N), st.get("P", N, 1)[0])
        A = self.pattern.A_data(st.get("Phi", 0, N), st.get("Gamma", 0, N))
        return P, A

    def step(self, table, j, x, z, *, low, high, noise=None, step=None):
        raise TypeError("an MpcLaw runs bound to a loop (MpcLaw.bind), inside the flight computer")


class RunningMpc(OsqpWarmStart):
    """One loop's MPC over S samples: one OSQP solver, each sample's warm start and commands in flight.

    The samples share the nominal model, so the QP's matrices (P, A) at a control step are the
    same for all: they are updated (one KKT factorisation) once a step, and each sample's solve
    changes only the bounds and the warm start. A solve is a function of (P, A, ρ, bounds, warm
    start) alone, so sample i's answer has the same bits as with a solver of its own (the sweep
    row equals its run: tests/controllers/test_mpc.py)."""

    native = False

    def __init__(self, design: MpcLaw, S: int):
        self.design, self.S = design, S
        self.signal_names, self.state_names = design.signal_names, design.lqr.state_names
        self.nominal = design.nominal
        pattern = design.pattern
        self.solver = None
        self.rho_initial = False                     # the solver's ρ known to be SETTINGS' (its reset skipped)
        self.x_warm = np.zeros((S, pattern.n))
        self.y_warm = np.zeros((S, pattern.m))
        self.past = np.zeros((S, design.p, NU))          # δu_{k−1} … δu_{k−p}
        self.previous = np.full((S, NU), np.nan)         # the last rotor commands computed
        self.solve_counts = SolveCounts(S)                 # solves, fallbacks, iterations, most (S, 4)
        self.seconds = 0.0                               # wall time in the solver (not logged)
        self.solve_times: list[float] = []

    def __getattr__(self, name):
        if name == "design":
            raise AttributeError(name)
        return getattr(self.design, name)

    def _solver(self, l: np.ndarray, u: np.ndarray):
        if self.solver is None:
            import osqp

            P_data, A_data = self.design.template()
            P, A = self.design.pattern.matrices(P_data, A_data)
            solver = osqp.OSQP()
            solver.setup(P=P, q=np.zeros(self.design.pattern.n), A=A, l=l, u=u, **SETTINGS)
            self.solver = solver
            self.rho_initial = True              # set up at SETTINGS' ρ
        return self.solver

    def step(self, row, j: int, seen: np.ndarray, z: np.ndarray, *, low, high, noise=None, step=None):
        """The MPC's command at the control step `step` (a physics step; k = step / divisor), from
        the state seen (6, S); row: the table's row at t_k with the feedforward where the command
        lands. Returns (u (2, S), cmd (2, S), zdot (0, S), signals (3, S))."""
        d, pattern, N = self.design, self.design.pattern, self.design.options.horizon
        k = int(step) // d.divisor
        st = d.stages
        st.forget(k)
        Phi, Gamma = st.get("Phi", k, N), st.get("Gamma", k, N)
        P_data = pattern.P_data(st.get("Qd", k, N), st.get("Nd", k, N), st.get("Rd", k, N), st.get("P", k + N, 1)[0])
        A_data = pattern.A_data(Phi, Gamma)
        u_ff, thrust_ff, low, high, dx, M, theta_ref, du_all, signals = self._step_inputs(row, seen, k, low, high)
        current = False                          # the solver holds this step's matrices
        for i in range(self.S):
            l, u = self._bounds(i, dx[:, i], M, thrust_ff, low[:, i], high[:, i], theta_ref)

            def attempt():
                solver = self._solver(l, u)
                if current:
                    solver.update(l=l, u=u)
                else:                            # this step's matrices: one factorisation for all samples
                    solver.update(Px=P_data, Ax=A_data, l=l, u=u)
                if not self.rho_initial:             # every solve from the same ρ (a refactorisation,
                    solver.update_settings(rho=SETTINGS["rho"])  # so only where the last solve moved it)
                solver.warm_start(x=self.x_warm[i], y=self.y_warm[i])
                return solver.solve(raise_error=False)

            result, status, iterations, fallback = timed_solve(self, attempt)
            current = self.solver is not None    # dropped where OSQP refused the data
            if fallback:
                du = self._lqr(row, i, dx[:, i])
            else:
                du = result.x[(N + 1) * NX:(N + 1) * NX + NU].copy()
                self._shift(i, result.x, result.y)
            du_all[:, i] = du
            signals[:, i] = (status, iterations, 1.0 if fallback else 0.0)
        return self._commands(step, u_ff, du_all, low, high, signals)

    def _bounds(self, i, dx, M, thrust_ff, low, high, theta_ref):
        d, pattern, N = self.design, self.design.pattern, self.design.options.horizon
        x0 = dx
        if M is not None:                       # predicted to when the command lands
            x0 = M[:, :NX] @ dx
            for j in range(d.p):
                x0 = x0 + M[:, NX + NU * j:NX + NU * (j + 1)] @ self.past[i, j]
        l, u = np.zeros(pattern.m), np.zeros(pattern.m)
        l[:NX] = u[:NX] = x0
        t0 = pattern.thrust_row
        l[t0:t0 + NU * N] = (low[None] - thrust_ff).ravel()
        u[t0:t0 + NU * N] = (high[None] - thrust_ff).ravel()
        if pattern.rate_row is not None:
            r0, step = pattern.rate_row, d.options.thrust_rate_limit * d.period
            change = np.zeros((N, NU))
            change[1:] = thrust_ff[1:] - thrust_ff[:-1]
            previous = self.previous[i]
            if np.isnan(previous).any():
                previous = thrust_ff[0]          # no command yet: the first is free of the rate limit
                change[0] = 0.0
            else:
                change[0] = thrust_ff[0] - previous
            l[r0:r0 + NU * N] = (-step - change).ravel()
            u[r0:r0 + NU * N] = (step - change).ravel()
            if np.isnan(self.previous[i]).any():
                l[r0:r0 + NU], u[r0:r0 + NU] = -np.inf, np.inf
        if pattern.attitude_row is not None:
            a0, limit = pattern.attitude_row, d.options.attitude_limit
            l[a0:a0 + N] = -limit - theta_ref
            u[a0:a0 + N] = limit - theta_ref
        return l, u

    def _lqr(self, row, i, dx) -> np.ndarray:
        """δu of the discrete LQR (its predictor terms on the commands in flight), unclipped."""
        gains = self.design.gains.full(np.array([float(row.t[0])]))[0]       # (2, 6 + 2p)
        du = -(gains[:, :NX] @ dx)
        for j in range(self.design.p):
            du = du - gains[:, NX + NU * j:NX + NU * (j + 1)] @ self.past[i, j]
        return du

    def _shift(self, i, x, y):
        """The warm start of the next solve: this solution one stage on (the last stage repeated)."""
        N, pattern = self.design.options.horizon, self.design.pattern
        xs = x.copy()
        states = x[:(N + 1) * NX].reshape(N + 1, NX)
        inputs = x[(N + 1) * NX:].reshape(N, NU)
        xs[:(N + 1) * NX] = np.concatenate([states[1:], states[-1:]]).ravel()
        xs[(N + 1) * NX:] = np.concatenate([inputs[1:], inputs[-1:]]).ravel()
        ys = y.copy()
        dyn = y[NX:NX * (N + 1)].reshape(N, NX)
        ys[:NX] = dyn[0]
        ys[NX:NX * (N + 1)] = np.concatenate([dyn[1:], dyn[-1:]]).ravel()
        for start, width, count in ((pattern.thrust_row, NU, N), (pattern.rate_row, NU, N),
                                    (pattern.attitude_row, 1, N)):
            if start is None:
                continue
            block = y[start:start + width * count].reshape(count, width)
            ys[start:start + width * count] = np.concatenate([block[1:], block[-1:]]).ravel()
        self.x_warm[i], self.y_warm[i] = xs, ys
