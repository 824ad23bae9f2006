"""0.8.0's MPC path (planquad.controllers.mpc_fast): its batched exponential, stage data and
backward condensing against the references they replace (scipy's expm, discrete.zoh_with_delay
and sampled_cost, 0.7.0's stacked condensing, a rollout of the cost), the frozen doubling against
scipy's DARE, and DAQP's solves as pure functions of their data (a sample's answer whatever the
others solved, a checkpoint's warm start)."""

import numpy as np
import pytest
import scipy.linalg

from planquad.controllers.discrete import sampled_cost, zoh_with_delay
from planquad.controllers.doubling import dare_doubling
from planquad.controllers.mpc_condensed import condense
from planquad.controllers.mpc_fast import DaqpMpc, condense_chunk, condense_thrust, expm_batched, sampled_stages
from planquad.errors import ScenarioError
from planquad.experiments.assemble import law_for
from controllers.test_mpc import FIGURE_EIGHT, _stages, scenario


def test_the_batched_exponential_is_scipys():
    """Padé [13/13] with each member's own scaling: scipy's expm to 1e-12 relative over norms
    from 1e-3 to ~200 (scaled and squared up to 6 times), and a member's bits its own."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 8, 8)) * np.geomspace(1e-3, 25, 40)[:, None, None]
    E = expm_batched(X)
    for i in range(len(X)):
        reference = scipy.linalg.expm(X[i])
        assert np.abs(E[i] - reference).max() <= 1e-12 * np.abs(reference).max()
    np.testing.assert_array_equal(expm_batched(X[7:8])[0], E[7])
    np.testing.assert_allclose(expm_batched(np.zeros((1, 3, 3)))[0], np.eye(3), rtol=0, atol=2e-16)


def test_the_stage_data_are_the_discrete_designs():
    """One exponential gives the ZOH model and Van Loan's cost: equal to zoh_with_delay and
    sampled_cost (two exponentials, scipy's) to 1e-14 relative, along the figure-eight."""
    law = law_for(scenario(FIGURE_EIGHT)).inner
    from planquad.vehicle.dynamics import jacobians

    _, x_ref, u_ff = law.lqr.reference(np.arange(64) * law.period)
    A, B = jacobians(x_ref, u_ff, law.nominal)
    Q, R = law.weights.Q_matrix, law.weights.R_matrix
    fast = sampled_stages(A, B, Q, R, law.period)
    Phi, Gamma, _, _ = zoh_with_delay(A, B, law.period, 0.0)
    Qd, Rd, Nd = sampled_cost(A, B, Q, R, law.period, 0)
    for got, want in zip(fast, (Phi, Gamma, Qd, Rd, Nd)):
        assert np.abs(got - want).max() <= 1e-14 * np.abs(want).max()


def test_the_frozen_doubling_is_scipys_dare_and_each_member_its_own():
    law = law_for(scenario(FIGURE_EIGHT)).inner
    st = law.stages
    Phi, Gamma, Qd, Rd, Nd = (st.get(name, 0, 40) for name in ("Phi", "Gamma", "Qd", "Rd", "Nd"))
    P, ok = dare_doubling(Phi, Gamma, Qd, Rd, Nd, fused=True)
    assert ok.all()
    for i in (0, 17, 39):
        reference = scipy.linalg.solve_discrete_are(Phi[i], Gamma[i], Qd[i], Rd[i], s=Nd[i])
        assert np.abs(P[i] - reference).max() <= 1e-10 * np.abs(reference).max()
    alone, _ = dare_doubling(Phi[17:18], Gamma[17:18], Qd[17:18], Rd[17:18], Nd[17:18], fused=True)
    np.testing.assert_array_equal(alone[0], P[17])
    # An unstabilisable pair (an unstable mode no input reaches, unweighted) is not converged.
    bad_Phi = np.diag([1.2, 0.5])[None]
    P, ok = dare_doubling(bad_Phi, np.array([[[0.0], [1.0]]]), np.diag([0.0, 1.0])[None], np.eye(1)[None],
                          np.zeros((1, 2, 1)), fused=True)
    assert not ok[0]


def test_the_thrust_condensing_is_the_stacked_one_on_the_thrusts():
    """H, G by the backward recursion equal 0.7.0's stacked sums with δu = mix⁻¹δT substituted
    (Mᵀ H M, Mᵀ G) to 1e-12 relative; the attitude rows are the θ rows of the prediction; and the
    cost of a rollout in thrusts is ½δTᵀHδT + δTᵀGx₀ + const."""
    law = law_for(scenario(FIGURE_EIGHT)).inner
    Phi, Gamma, Qd, Rd, Nd, P, _ = _stages(law, 12)
    N = len(Phi)
    unmix = np.linalg.inv(law.mix)
    H, G, Sx_theta, Su_theta = condense_thrust(*(a[None] for a in (Phi, Gamma, Qd, Nd, Rd, P)), unmix)
    H, G, Sx_theta, Su_theta = H[0], G[0], Sx_theta[0], Su_theta[0]
    H0, G0, Sx, Su = condense(Phi, Gamma, Qd, Nd, Rd, P)
    M = np.kron(np.eye(N), unmix)
    assert np.abs(H - M.T @ H0 @ M).max() <= 1e-12 * np.abs(H).max()
    assert np.abs(G - M.T @ G0).max() <= 1e-12 * np.abs(G).max()
    np.testing.assert_allclose(Sx_theta, Sx[1:, 4], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(Su_theta, Su[1:, 4] @ M, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(H, H.T)
    assert np.linalg.eigvalsh(H).min() > 0
    rng = np.random.default_rng(5)

    def J(x0, T):
        x, total = x0, 0.0
        for i in range(N):
            u = unmix @ T[2 * i:2 * i + 2]
            total += x @ Qd[i] @ x + 2 * x @ Nd[i] @ u + u @ Rd[i] @ u
            x = Phi[i] @ x + Gamma[i] @ u
        return total + x @ P @ x

    for _ in range(3):
        x0, T = rng.normal(size=6), rng.normal(size=2 * N)
        scale = abs(J(x0, T)) + abs(J(0 * x0, T)) + abs(J(x0, 0 * T))
        np.testing.assert_allclose(J(0 * x0, T), 0.5 * T @ H @ T, rtol=1e-12)
        assert abs(J(x0, T) - J(x0, 0 * T) - J(0 * x0, T) - T @ G @ x0) <= 1e-12 * scale


def test_condensing_chunks_are_bounded():
    assert condense_chunk(20) == 64 and condense_chunk(200) == 6 and condense_chunk(1) == 64
    assert all(condense_chunk(N) * (2 * N) ** 2 * 8 <= 8.1e6 for N in range(1, 201) if condense_chunk(N) > 1)


def _solve_at(running, law, k, dx, sample):
    s = k * law.divisor
    row = law.lqr.tabulate(s * law.h, law.h, 1, per_step=1)
    seen = np.repeat((row.x_ref[0])[:, None], running.S, axis=1) + dx.T
    return running.step(row, 0, seen, np.zeros((0, running.S)), low=np.zeros(2), high=np.full(2, 0.45), step=s)


def test_a_samples_solve_does_not_depend_on_the_others():
    """DAQP's stateless solve: sample 1 of a loop of three gets the bits it gets alone, though
    sample 0 (solved just before it) has another active set; so does a warm start carried in a
    checkpoint (state / set_state)."""
    law = law_for(scenario(FIGURE_EIGHT)).inner
    rng = np.random.default_rng(2)
    dxs = [rng.normal(scale=[0.1, 0.05, 0.1, 0.05, 0.03, 0.05], size=(3, 6)) for _ in range(4)]
    three, one = DaqpMpc(law, 3), DaqpMpc(law, 1)
    for k, dx in enumerate(dxs):
        _, cmd3, _, sig3 = _solve_at(three, law, k, dx, 1)
        _, cmd1, _, sig1 = _solve_at(one, law, k, dx[1:2], 0)
        assert sig3[0, 1] == 1 and sig1[0, 0] == 1
        np.testing.assert_array_equal(cmd3[:, 1], cmd1[:, 0])
        np.testing.assert_array_equal(sig3[:, 1], sig1[:, 0])
    resumed = DaqpMpc(law, 1)
    resumed.set_state(one.state())
    dx = rng.normal(scale=0.05, size=(1, 6))
    a, b = _solve_at(one, law, 4, dx, 0), _solve_at(resumed, law, 4, dx, 0)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[3], b[3])


@pytest.mark.parametrize("text, words", [
    ("controller: {rate: 100, solver: daqp}", "only with feedback: mpc"),
    ("controller: {feedback: mpc, rate: 100, solver: cvxpy}", "daqp"),
])
def test_a_solver_field_that_cannot_fly_is_one_line(text, words):
    with pytest.raises(ScenarioError) as error:
        scenario("duration: 1.0\ntrajectory: {type: hover}\n" + text + "\n")
    message = str(error.value)
    assert "controller.solver" in message and words in message and "\n" not in message


def test_daqps_workspace_answers_as_the_stateless_solve_whatever_it_solved_before():
    """The structural update (A passed) resets DAQP's workspace: a sequence of least-distance QPs
    with their own working sets, solved in three orders on one workspace, has the stateless
    daqp.solve's bits and iterations for each (the sweep's samples share the workspace)."""
    import daqp

    from planquad.controllers.mpc_options import DAQP_SETTINGS

    law = law_for(scenario(FIGURE_EIGHT)).inner
    running = DaqpMpc(law, 1)
    data = running._data(3)
    A, n = data["A"], data["A"].shape[1]
    rng = np.random.default_rng(4)
    upper, lower = (0.45 - data["thrust_ff"]).ravel(), (0.0 - data["thrust_ff"]).ravel()
    fs = [data["Gz"] @ rng.normal(scale=0.1, size=6) for _ in range(6)]
    senses = [(rng.random(n) < 0.3) * rng.choice([1, 3], size=n).astype(np.intc) for _ in range(6)]
    alone = [daqp.solve(np.eye(n), f, A, upper, lower, s.astype(np.intc), **DAQP_SETTINGS) for f, s in zip(fs, senses)]
    for order in (range(6), range(5, -1, -1), (3, 1, 0, 5, 2, 4)):
        running.model = None
        for i in order:
            x, flag, info = running._daqp(fs[i], A, upper, lower, senses[i].astype(np.intc))
            assert flag == alone[i][2] == 1 and info["iterations"] == alone[i][3]["iterations"]
            np.testing.assert_array_equal(x, alone[i][0])


def test_a_preset_replaces_the_solver_with_the_other_mpc_fields():
    """controller.solver is one of the fields a preset sets (planquad.experiments.choice): a
    scenario that names `solver: osqp` flown by the paper's law was refused ("controller.solver:
    only with feedback: mpc"); the mpc preset gives the default solver, as it gives the horizon."""
    from planquad.experiments.choice import with_controller

    s = scenario(FIGURE_EIGHT.replace("R: [1, 1]}", "R: [1, 1], solver: osqp}"))
    assert s.controller.mpc.solver == "osqp"
    assert with_controller(s, "paper").feedback == "lqr"
    assert with_controller(s, "mpc").controller.mpc.solver == "daqp"
