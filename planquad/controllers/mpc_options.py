"""The MPC's options (controller.feedback: mpc), apart from its solver: read at scenario load,
which must not import scipy (planquad.controllers.mpc does)."""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

MAX_HORIZON = 200   # stages
# OSQP's settings, fixed: every one that could make a solve depend on anything but its data.
# scaling 0 and rho 1: 60 iterations a solve on case_b_mpc (1 s), against 195 with OSQP's defaults.
SETTINGS = dict(verbose=False, eps_abs=1e-6, eps_rel=1e-6, max_iter=4000, polishing=False,
                rho=1.0, sigma=1e-6, alpha=1.6, adaptive_rho=True, adaptive_rho_interval=25,
                scaling=0, check_termination=25, warm_starting=True, time_limit=1e10)   # 1e10 s: none
# The condensed QP's (planquad.controllers.mpc_condensed, 0.7.0): the same, but ρ 0.1 (reset to it
# before every solve). Measured on case_b_mpc (1 s, 100 Hz, N = 20): 25.2 iterations a solve (max 50)
# against 45.2 (75) at ρ 1; the commands moved 1.5e-7 N. (Ruiz scaling 10 gave 25.2 too; check_termination
# 10 with ρ 0.1 20.1 (30) at the same CPU time; no adaptive ρ 25.2.)
CONDENSED_SETTINGS = dict(SETTINGS, rho=0.1)
# DAQP's (planquad.controllers.mpc_fast, 0.8.0's default solver): every setting, fixed. DAQP 0.11.0's
# defaults but: eps_prox 0 (no proximal iterations: the QP it gets has H = I), iter_limit 1000 (the
# most measured on case_b_mpc and the figure-eight is 41), eq_reduction −1 (off: the QP has no
# equalities, and "automatic" depends on whether a solve starts from scratch), presolve 0 (for
# binary constraints only), time_limit 0 (none: a limit would make a solve depend on the clock).
DAQP_SETTINGS = dict(primal_tol=1e-6, dual_tol=1e-12, zero_tol=1e-11, pivot_tol=1e-8, progress_tol=1e-14,
                     cycle_tol=10, iter_limit=1000, fval_bound=1e30, eps_prox=0.0, eta_prox=1e-6, rho_soft=1e-6,
                     w_soft=0.0, rel_subopt=0.0, abs_subopt=0.0, sing_tol=3.7e-11, refactor_tol=1e-9,
                     time_limit=0.0, eq_reduction=-1, presolve=0)
SOLVERS = ("daqp", "osqp")
SOLVED = 1          # OSQP's status value of "solved"; anything else falls back
# Logged where the solver refused the data (OSQP raised; DAQP got or gave non-finite numbers): falls back too.
REFUSED = -10


@dataclasses.dataclass(frozen=True)
class MpcOptions:
    """The MPC's horizon (stages of one control period) and its optional limits: thrust_rate_limit
    (N/s per rotor) and attitude_limit (rad, |θ|). The rotor range is the plant's (thrust_min/max)."""

    horizon: int = 20
    thrust_rate_limit: float | None = None
    attitude_limit: float | None = None
    # How the terminal cost P_N is solved: "doubling" (planquad.controllers.doubling, batched per
    # chunk of stages), or "scipy" (solve_discrete_are stage by stage): planquad 0.6.0's, whose
    # logs re-simulate with it (planquad.version.BEFORE_MPC_DOUBLING). Not a scenario field.
    terminal: str = "doubling"
    # The QP: "condensed" onto the commands (planquad.controllers.mpc_condensed, 0.7.0's), or
    # "sparse" (states and commands as variables): 0.6.0's, whose logs re-simulate with it
    # (planquad.version.BEFORE_MPC_CONDENSED). Not a scenario field.
    formulation: str = "condensed"
    # The condensed QP's solver (controller.solver): "daqp" (0.8.0's: the QP on the rotor thrusts,
    # planquad.controllers.mpc_fast) or "osqp" (0.7.0's condensed QP and stage data, the same bits);
    # None: a log written before 0.8.0 (OSQP, and no `solver` in its summary; planquad.version.BEFORE_MPC_FAST).
    solver: str | None = "daqp"

    def __post_init__(self):
        if not (isinstance(self.horizon, int) and 1 <= self.horizon <= MAX_HORIZON):
            raise ValueError(f"controller.horizon: expected a whole number of control periods from 1 to "
                             f"{MAX_HORIZON}, got {self.horizon!r}")
        if self.terminal not in ("doubling", "scipy"):
            raise ValueError(f"MpcOptions.terminal: expected doubling or scipy, got {self.terminal!r}")
        if self.formulation not in ("condensed", "sparse"):
            raise ValueError(f"MpcOptions.formulation: expected condensed or sparse, got {self.formulation!r}")
        if self.solver is not None and self.solver not in SOLVERS:
            raise ValueError(f"controller.solver: expected daqp or osqp, got {self.solver!r}")
        if self.solver == "daqp" and self.formulation != "condensed":
            raise ValueError("MpcOptions.solver: daqp solves the condensed QP only (formulation: condensed)")
        for name in ("thrust_rate_limit", "attitude_limit"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"controller.{name}: expected a number > 0, got {value!r}")


class SolveCounts:
    """A loop's solves, fallbacks, iterations and most iterations per sample (`values`, (S, 4)),
    and sample 0's before each of its recent solves with the solve's step: a run that diverges
    mid-block steps on to the block's end, and its summary counts only the solves of the steps
    its log holds (which is what replay --verify re-derives)."""

    RECENT = 8192          # solves remembered: more than a block (2,000 steps) can hold

    def __init__(self, S: int):
        self.values = np.zeros((S, 4), dtype=np.int64)
        self.recent: collections.deque = collections.deque(maxlen=self.RECENT)

    def add(self, step, fallbacks: np.ndarray, iterations: np.ndarray) -> None:
        """One solve of every sample at physics step `step`: fallbacks, iterations (S,)."""
        self.recent.append((-1 if step is None else int(step), self.values[0].copy()))
        self.values[:, 0] += 1
        self.values[:, 1] += fallbacks
        self.values[:, 2] += iterations
        self.values[:, 3] = np.maximum(self.values[:, 3], iterations)

    def of_first(self, steps: int | None = None) -> np.ndarray:
        """Sample 0's counts over the solves at steps < `steps` (None: all)."""
        if steps is not None:
            for step, before in self.recent:
                if step >= steps:
                    return before
        return self.values[0]


def mpc_summary(law, steps: int | None = None) -> tuple[dict | None, list[str]]:
    """The run's `mpc` summary section (sample 0 of the law's latest loop, its solves at the
    `steps` steps the log holds; None: all) and its warning, or (None, []) for another law.
    law: the flight computer or the MpcLaw."""
    inner = getattr(law, "inner", law)
    if not isinstance(getattr(inner, "options", None), MpcOptions) or getattr(inner, "last", None) is None:
        return None, []
    solves, fallbacks, iterations, most = (int(v) for v in inner.last.solve_counts.of_first(steps))
    section = {"horizon": inner.options.horizon, "solves": solves, "fallbacks": fallbacks,
               "mean_iterations": iterations / solves if solves else 0.0, "max_iterations": most,
               "settings": {k: v for k, v in _settings(inner.options).items() if k != "verbose"}}
    if inner.options.solver is not None:            # 0.8.0's; an older log's section lacks the key
        section["solver"] = inner.options.solver
    if inner.options.terminal == "doubling":        # 0.7.0's; a 0.6.0 log's section lacks the key
        section["terminal"] = "doubling"
    if inner.options.formulation == "condensed":    # 0.7.0's; a 0.6.0 log's section lacks the key
        section["formulation"] = "condensed"
    warnings = []
    if fallbacks:
        unsolved = (f"DAQP not optimal within {DAQP_SETTINGS['iter_limit']} iterations"
                    if inner.options.solver == "daqp" else f"OSQP not solved within {SETTINGS['max_iter']} iterations")
        warnings.append(f"the MPC fell back to the LQR clipped to the rotor limits on {fallbacks} of {solves} "
                        f"solves ({unsolved}, or infeasible "
                        f"constraints): see the mpc_status signal; relax controller.attitude_limit or "
                        f"controller.thrust_rate_limit, or shorten controller.horizon")
    return section, warnings


def _settings(options: MpcOptions) -> dict:
    """The settings of the options' solver, as the summary records them."""
    if options.solver == "daqp":
        return DAQP_SETTINGS
    return CONDENSED_SETTINGS if options.formulation == "condensed" else SETTINGS
