"""The MPC (controller.feedback: mpc): its QP against the same QP written independently in
cvxpy, its unconstrained answer against the discrete LQR, and its runs replayed bit for bit."""

import numpy as np
import pytest
import scipy.linalg

from planquad.controllers.discrete import sampled_cost, zoh_with_delay
from planquad.controllers.mpc import MpcLaw, RunningMpc
from planquad.controllers.mpc_condensed import CondensedMpc, condense
from planquad.controllers.mpc_fast import DaqpMpc
from planquad.errors import ScenarioError
from planquad.experiments.assemble import law_for
from planquad.experiments.replay import verify
from planquad.experiments.run import run_loaded
from planquad.logs.reader import open_log, read_log
from planquad.reference.inversion import reference_from_flat
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.vehicle.dynamics import jacobians
from planquad.vehicle.mixer import mixer

# OSQP stops at eps_abs = eps_rel = 1e-6 on the scaled residuals: the first rotor command agrees
# with an interior-point solution (Clarabel, 1e-10) and with the Riccati recursion to this, in N.
SOLVER_TOLERANCE = 1e-4

FIGURE_EIGHT = """
duration: 1.0
trajectory: {type: figure_eight, width: 3.0, height: 1.0, period: 13.0}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01,
        actuator: {time_constant: 0.001, gain: 0.995, thrust_min: 0.0, thrust_max: 0.45}}
controller: {feedback: mpc, horizon: 15, rate: 100, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
"""


def scenario(text: str, tmp_path=None, **overrides):
    s = parse_scenario(text, source="s.yaml", defaults=default_vehicle())
    if tmp_path is not None:
        overrides["log"] = str(tmp_path / "s.mcap")
    return s.with_overrides(overrides) if overrides else s


def _first_command(law: MpcLaw, k: int, dx: np.ndarray, low, high, formulation=CondensedMpc):
    """The MPC's rotor commands (2,) at control step k from the deviation dx (6,), and the solve's
    status; formulation: DaqpMpc (0.8.0's QP on the thrusts, DAQP), CondensedMpc (0.7.0's QP, OSQP)
    or RunningMpc (the sparse QP, 0.6.0's)."""
    running = formulation(law, 1)
    s = k * law.divisor
    row = law.lqr.tabulate(s * law.h, law.h, 1, per_step=1)
    seen = (row.x_ref[0] + dx)[:, None]
    u, cmd, _, signals = running.step(row, 0, seen, np.zeros((0, 1)), low=np.array(low), high=np.array(high), step=s)
    return cmd[:, 0], signals[:, 0]


def _stages(law: MpcLaw, k: int):
    """Φ, Γ, Qd, Rd, Nd at each stage and the terminal P, computed here from the reference."""
    N = law.options.horizon
    tau = (np.arange(k, k + N + 1) * law.divisor + law.delay_steps) * law.h
    x_ref, u_ff = reference_from_flat(law.trajectory.flat(tau, 4), law.nominal)
    A, B = jacobians(x_ref, u_ff, law.nominal)
    Phi, Gamma, _, _ = zoh_with_delay(A, B, law.period, 0.0)
    Qd, Rd, Nd = sampled_cost(A, B, law.weights.Q_matrix, law.weights.R_matrix, law.period)
    P = scipy.linalg.solve_discrete_are(Phi[N], Gamma[N], Qd[N], Rd[N], s=Nd[N])
    return Phi[:N], Gamma[:N], Qd[:N], Rd[:N], Nd[:N], P, u_ff[:N]


def _cvxpy_command(law: MpcLaw, k: int, dx: np.ndarray, low, high):
    """The same QP, condensed onto the rotor thrusts v_i = mix·(u_ff + δu_i) as variables, in cvxpy."""
    cp = pytest.importorskip("cvxpy")
    Phi, Gamma, Qd, Rd, Nd, P, u_ff = _stages(law, k)
    N = len(Phi)
    mix = mixer(law.nominal.arm)
    unmix = np.linalg.inv(mix)
    v = cp.Variable((N, 2))
    x, cost = dx, 0
    for i in range(N):
        du = unmix @ v[i] - u_ff[i]
        W = np.block([[Qd[i], Nd[i]], [Nd[i].T, Rd[i]]])         # the sampled cost of [δx; δu]
        cost = cost + cp.quad_form(cp.hstack([x, du]), (W + W.T) / 2, assume_PSD=True)
        x = Phi[i] @ x + Gamma[i] @ du
    cost = cost + cp.quad_form(x, (P + P.T) / 2, assume_PSD=True)
    constraints = [v >= np.array(low)[None], v <= np.array(high)[None]] if np.isfinite(high).all() else []
    problem = cp.Problem(cp.Minimize(cost), constraints)
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert problem.status == "optimal"
    return v.value[0]


@pytest.mark.parametrize("formulation", [DaqpMpc, CondensedMpc, RunningMpc])
@pytest.mark.parametrize("k, dx", [
    (0, np.array([0.05, 0.0, -0.1, 0.0, 0.02, 0.0])),       # below the reference: full thrust, a rotor at 0.45
    (37, np.array([-0.2, 0.1, 0.15, -0.05, -0.05, 0.1])),    # above it: thrust cut
    (61, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])),          # on it: the feedforward clipped optimally
])
def test_the_first_command_is_the_same_qp_solved_by_cvxpy(k, dx, formulation):
    law = law_for(scenario(FIGURE_EIGHT)).inner
    low, high = [0.0, 0.0], [0.45, 0.45]
    cmd, (status, iterations, fallback) = _first_command(law, k, dx, low, high, formulation)
    assert status == 1 and fallback == 0
    reference = _cvxpy_command(law, k, dx, low, high)
    np.testing.assert_allclose(cmd, reference, atol=SOLVER_TOLERANCE)
    assert np.any(np.isclose(cmd, 0.45, atol=1e-6) | np.isclose(cmd, 0.0, atol=1e-6)) or k == 37


@pytest.mark.parametrize("formulation", [DaqpMpc, CondensedMpc, RunningMpc])
def test_without_active_limits_it_is_the_finite_horizon_riccati_recursion(formulation):
    law = law_for(scenario(FIGURE_EIGHT)).inner
    k, dx = 20, np.array([0.01, -0.02, 0.01, 0.0, 0.005, -0.01])
    cmd, (status, _, _) = _first_command(law, k, dx, [-np.inf] * 2, [np.inf] * 2, formulation)
    Phi, Gamma, Qd, Rd, Nd, P, u_ff = _stages(law, k)
    for i in reversed(range(len(Phi))):        # backward: K_i, then P_i
        K = np.linalg.solve(Rd[i] + Gamma[i].T @ P @ Gamma[i], Gamma[i].T @ P @ Phi[i] + Nd[i].T)
        P = Qd[i] + Phi[i].T @ P @ Phi[i] - (Gamma[i].T @ P @ Phi[i] + Nd[i].T).T @ K
    expected = mixer(law.nominal.arm) @ (u_ff[0] - K @ dx)
    assert status == 1
    np.testing.assert_allclose(cmd, expected, atol=SOLVER_TOLERANCE)
    np.testing.assert_allclose(cmd, _cvxpy_command(law, k, dx, [-np.inf] * 2, [np.inf] * 2), atol=SOLVER_TOLERANCE)


@pytest.mark.parametrize("horizon", [1, 10])
def test_at_hover_without_active_limits_it_is_the_discrete_lqr_at_any_horizon(horizon):
    """The terminal cost is the DARE's cost-to-go: on a time-invariant reference the MPC is the
    infinite-horizon discrete LQR whatever its horizon."""
    s = scenario(FIGURE_EIGHT.replace("{type: figure_eight, width: 3.0, height: 1.0, period: 13.0}",
                                      "{type: hover}").replace("horizon: 15", f"horizon: {horizon}"))
    law = law_for(s).inner
    dx = np.array([0.1, -0.05, 0.08, 0.02, -0.03, 0.04])
    cmd, (status, _, _) = _first_command(law, 3, dx, [-np.inf] * 2, [np.inf] * 2)
    K = law.gains.exact(np.array([0.0]))[0]           # the discrete design's DARE gain
    u_ff = np.array([law.nominal.mass * law.nominal.gravity, 0.0])
    np.testing.assert_allclose(cmd, mixer(law.nominal.arm) @ (u_ff - K @ dx), atol=SOLVER_TOLERANCE)


def test_a_log_replays_bit_for_bit_and_its_sweep_row_is_the_run(tmp_path):
    s = scenario(FIGURE_EIGHT, tmp_path, duration=0.6, **{"controller.delay": 0.005})
    result = run_loaded(s, fly_unflyable=True)
    assert result.outcome.status == "completed"
    log = read_log(s.log)
    summary = log.summary["mpc"]
    assert summary["solves"] == 60 and summary["fallbacks"] == 0 and summary["max_iterations"] > 0
    computed = log.signal("command_computed") == 1
    assert (log.signal("mpc_status")[computed] == 1).all()
    assert verify(s.log, open_log(s.log)).endswith("every other record equal to the log this run writes")
    from planquad.experiments.sweep import run_shard

    sweep = s.with_overrides({"sweep": {"grid": {"plant.mass": [0.5, 0.55]}}})
    columns = run_shard(sweep, ["plant.mass"], np.array([[0.5], [0.55]]), 0)
    assert columns["rms_position_error"][0] == result.summary.error.rms_position_error
    assert columns["max_position_error"][0] == result.summary.error.max_position_error
    assert columns["rms_position_error"][1] != columns["rms_position_error"][0]
    # The samples share one solver (the same P, A each step): the second row is its own run too.
    second = run_loaded(s.with_overrides({"plant.mass": 0.55, "log": str(tmp_path / "second.mcap")}),
                        fly_unflyable=True)
    assert columns["rms_position_error"][1] == second.summary.error.rms_position_error
    assert columns["max_position_error"][1] == second.summary.error.max_position_error


def test_a_run_that_diverges_mid_block_counts_the_solves_its_log_holds(tmp_path):
    # The engine steps on to the block's end after a divergence; the summary once counted those
    # solves too, which replay (flying the logged steps) cannot re-derive: verify refused the log.
    s = scenario(FIGURE_EIGHT, tmp_path, duration=1.0, **{"abort.position_error": 0.004})
    result = run_loaded(s, fly_unflyable=True)
    assert result.outcome.status == "diverged" and 0 < result.outcome.steps < 1000
    log = read_log(s.log)
    computed = log.signal("command_computed") == 1
    assert log.summary["mpc"]["solves"] == computed.sum()
    assert log.summary["mpc"]["max_iterations"] == log.signal("mpc_iterations")[computed].max()
    assert verify(s.log, open_log(s.log)).endswith("every other record equal to the log this run writes")


def test_a_checkpoint_goes_on_bit_for_bit():
    """The warm starts and commands in flight are the flight computer's state: a loop stopped
    at a block boundary and resumed from its checkpoint flies the same bits."""
    from planquad.experiments.assemble import initial_state, plant_for
    from planquad.sim.sampled import SampledLoop

    s = scenario(FIGURE_EIGHT, duration=0.4, **{"controller.delay": 0.01})

    def loop():
        law = law_for(s)
        return SampledLoop([plant_for(s, law)], law, x0=initial_state(s)[None], max_position_error=10.0,
                           disturbances=[s.disturbances])

    whole, first, second = loop(), loop(), loop()
    states = {}
    for name, target in (("whole", whole), ("first", first)):
        blocks = []
        target.run(s.n_steps if name == "whole" else 200, lambda b: blocks.append(b.x.copy()), block_steps=100)
        states[name] = blocks
    second.restore(first.checkpoint())
    rest = []
    second.run(s.n_steps, lambda b: rest.append(b.x.copy()), block_steps=100)   # the loop reuses its buffers
    a, b = np.concatenate(states["whole"]), np.concatenate(states["first"] + rest)
    assert a.shape == b.shape == (s.n_steps, 1, 6)
    assert np.array_equal(a.view(np.int64), b.view(np.int64))


@pytest.mark.parametrize("text, field, words", [
    ("controller: {feedback: mpc}", "controller.feedback", "give controller.rate"),
    ("controller: {feedback: mpc, rate: 100, horizon: 0}", "controller.horizon", "from 1 to 200"),
    ("controller: {feedback: mpc, rate: 100, integral: true}", "controller.integral", "not with feedback: mpc"),
    ("controller: {feedback: mpc, rate: 100, gain: hover}", "controller.gain", "not with feedback: mpc"),
    ("controller: {rate: 100, horizon: 10}", "controller.horizon", "only with feedback: mpc"),
    ("controller: {feedback: mpc, rate: 100, attitude_limit: -1}", "controller.attitude_limit", "> 0"),
])
def test_mpc_fields_that_cannot_fly_are_one_line(text, field, words):
    with pytest.raises(ScenarioError) as error:
        scenario("duration: 1.0\ntrajectory: {type: hover}\n" + text + "\n")
    assert field in str(error.value) and words in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize("solver, kind", [("daqp", DaqpMpc), ("osqp", CondensedMpc)])
def test_the_thrust_rate_and_attitude_limits_hold_in_the_plan(solver, kind):
    s = scenario(FIGURE_EIGHT.replace("R: [1, 1]}", f"R: [1, 1], thrust_rate_limit: 2.0, attitude_limit: 0.3, "
                                                    f"solver: {solver}}}"))
    law = law_for(s).inner
    running = law.bind(1)
    assert isinstance(running, kind)
    row = law.lqr.tabulate(0.0, law.h, 1, per_step=1)
    dx = np.array([0.0, 0.0, -0.2, 0.0, 0.0, 0.0])
    running.previous[0] = [0.3, 0.3]
    _, cmd, _, signals = running.step(row, 0, (row.x_ref[0] + dx)[:, None], np.zeros((0, 1)),
                                      low=np.zeros(2), high=np.full(2, 0.45), step=0)
    assert signals[0, 0] == 1
    assert np.all(np.abs(cmd[:, 0] - 0.3) <= 2.0 * law.period + 1e-5)      # 0.02 N per period at most
    plan = running.plan(0)                      # the predicted δx of stages 1..N
    tau = (np.arange(1, law.options.horizon + 1)) * law.period
    theta = reference_from_flat(law.trajectory.flat(tau, 4), law.nominal)[0][:, 4] + plan[:, 4]
    assert np.all(np.abs(theta) <= 0.3 + 1e-4)


def test_the_condensed_cost_is_the_rolled_out_cost():
    """H and G of the condensed QP against the cost summed along a rollout of the model: for a
    quadratic J(x0, U), J(0, U) = ½UᵀHU and J(x0, U) − J(x0, 0) − J(0, U) = Uᵀ G x0."""
    law = law_for(scenario(FIGURE_EIGHT)).inner
    Phi, Gamma, Qd, Rd, Nd, P, _ = _stages(law, 12)
    H, G, Sx, Su = condense(Phi, Gamma, Qd, Nd, Rd, P)
    rng = np.random.default_rng(3)

    def J(x0, U):
        x, total = x0, 0.0
        for i in range(len(Phi)):
            u = U[2 * i:2 * i + 2]
            total += x @ Qd[i] @ x + 2 * x @ Nd[i] @ u + u @ Rd[i] @ u
            x = Phi[i] @ x + Gamma[i] @ u
        return total + x @ P @ x

    for _ in range(5):
        x0, U = rng.normal(size=6), rng.normal(size=2 * len(Phi))
        scale = abs(J(x0, U)) + abs(J(0 * x0, U)) + abs(J(x0, 0 * U))
        np.testing.assert_allclose(J(0 * x0, U), 0.5 * U @ H @ U, rtol=1e-12)
        assert abs(J(x0, U) - J(x0, 0 * U) - J(0 * x0, U) - U @ G @ x0) <= 1e-12 * scale
        x_N = Sx[-1] @ x0 + Su[-1] @ U
        x = x0
        for i in range(len(Phi)):
            x = Phi[i] @ x + Gamma[i] @ U[2 * i:2 * i + 2]
        np.testing.assert_allclose(x_N, x, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(H, H.T)
    assert np.linalg.eigvalsh(H).min() > 0


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_an_infeasible_plan_falls_back_to_the_clipped_lqr(solver):
    """Limits no plan can meet (a rotor held within 0.002 N of its last command, the attitude
    within 1e-4 rad of the reference, from 0.2 rad off it): DAQP (exit flag −1) or OSQP says
    infeasible (status ≠ 1), and the command is the discrete LQR's with its predictor terms,
    clipped to the rotor range."""
    s = scenario(FIGURE_EIGHT.replace("R: [1, 1]}", f"R: [1, 1], thrust_rate_limit: 0.2, attitude_limit: 0.0001, "
                                                    f"solver: {solver}}}"))
    law = law_for(s).inner
    running = law.bind(1)
    row = law.lqr.tabulate(0.0, law.h, 1, per_step=1)
    dx = np.array([0.0, 0.0, -0.2, 0.0, 0.2, 0.0])
    running.previous[0] = [0.3, 0.3]
    _, cmd, _, signals = running.step(row, 0, (row.x_ref[0] + dx)[:, None], np.zeros((0, 1)),
                                      low=np.zeros(2), high=np.full(2, 0.45), step=0)
    status, _, fallback = signals[:, 0]
    assert status != 1 and fallback == 1 and (solver == "osqp" or status == -1)
    K = law.gains.full(np.array([0.0]))[0]
    expected = np.clip(mixer(law.nominal.arm) @ (row.u_ff[0] - K[:, :6] @ dx), 0.0, 0.45)
    np.testing.assert_allclose(cmd[:, 0], expected, rtol=0, atol=1e-12)
    assert running.solve_counts.values[0, 1] == 1

@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_a_problem_the_solver_refuses_falls_back_to_the_lqr_not_a_traceback(tmp_path, solver):
    """model.arm 1e-300: the feedforward's rotor thrusts are ±1e298, so the thrust rows' bounds lie
    beyond OSQP's 1e30 "infinity", which it clamps into a lower bound above the upper: its setup
    raised OSQPException(1) out of `planquad run` (a traceback). Each such solve is now a failed
    solve: the LQR's command, mpc_status REFUSED (OSQP) or DAQP's failing exit flag, and the run
    replays bit for bit."""
    from planquad.controllers.mpc import REFUSED

    s = scenario(FIGURE_EIGHT, tmp_path, duration=0.1, **{"model.arm": 1e-300, "controller.solver": solver})
    result = run_loaded(s, fly_unflyable=True)
    log = read_log(s.log)
    computed = log.signal("command_computed") == 1
    status = log.signal("mpc_status")[computed]
    assert ((status == REFUSED).all() if solver == "osqp" else (status < 0).all())
    assert (log.signal("mpc_fallback")[computed] == 1).all()
    assert log.summary["mpc"]["fallbacks"] == log.summary["mpc"]["solves"] == 10
    assert result.outcome.status in ("completed", "diverged")
    assert "bit for bit" in verify(s.log, open_log(s.log))
