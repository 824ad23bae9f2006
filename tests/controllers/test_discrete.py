"""The discrete design of the sampled law: the delayed ZOH model, the sampled cost, the DARE, the schedule.

Cross-checks are independent of the module: python-control's c2d and dlqr, a direct
simulation of the continuous system with the delayed held input (solve_ivp), a
quadrature of the cost, the Riccati difference equation iterated to convergence, and
the continuous LQR as T → 0.
"""

import itertools

import numpy as np
import pytest
from conftest import NOMINAL, PAPER_WEIGHTS
from scipy.integrate import quad_vec, solve_ivp
from scipy.linalg import expm

from planquad.controllers.discrete import (
    DiscreteGains,
    augmented,
    dlqr_gain,
    sampled_cost,
    split_delay,
    zoh_with_delay,
)
from planquad.controllers.riccati import gain_from_riccati, solve_care
from planquad.errors import DesignError
from planquad.reference.inversion import reference_from_flat
from planquad.reference.shapes import Circle
from planquad.vehicle.dynamics import jacobians

C2D_TOL = 1e-12          # relative, D = 0 against python-control
SIMULATION_TOL = 1e-9    # relative, the augmented model against the direct simulation
DLQR_TOL = 1e-9          # relative, against python-control and the Riccati iteration
INTERPOLATION_TOL = 1e-5  # relative, Catmull-Rom at 50 ms knots (as GainSchedule)
SPACING = 0.05


def _random_system(seed, n=4, r=2, lead=()):
    rng = np.random.default_rng(seed)
    return rng.normal(size=lead + (n, n)), rng.normal(size=lead + (n, r))


def _hover(vehicle=NOMINAL):
    x = np.zeros(6)
    u = np.array([vehicle.mass * vehicle.gravity, 0.0])
    return jacobians(x, u, vehicle)


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def _radius(M):
    return np.abs(np.linalg.eigvals(M)).max(axis=-1)


# --- the sampled model

def test_zoh_without_delay_matches_python_control_c2d():
    import control

    A, B = _random_system(0, n=6, lead=(3,))
    T = 0.04
    Phi, Gamma0, Gamma1, p = zoh_with_delay(A, B, T, 0.0)
    assert p == 0 and Phi.shape == (3, 6, 6) and Gamma0.shape == (3, 6, 2)
    assert not Gamma1.any()
    for k in range(3):
        sysd = control.c2d(control.ss(A[k], B[k], np.eye(6), np.zeros((6, 2))), T, "zoh")
        assert _rel(Phi[k], sysd.A) < C2D_TOL
        assert _rel(Gamma0[k], sysd.B) < C2D_TOL


@pytest.mark.parametrize("T", [0.01, 0.04, 0.1, 0.03])
@pytest.mark.parametrize("periods", [0, 1, 2, 3, 7, 10])
def test_integer_delays_have_no_fractional_part(T, periods):
    assert split_delay(T, periods * T) == (periods, 0.0)
    assert split_delay(T, sum([T] * periods)) == (periods, 0.0)   # accumulated rounding


def test_fractional_delay_split():
    m, rest = split_delay(0.1, 0.17)
    assert m == 1 and rest == pytest.approx(0.07, abs=1e-15)


def _direct_simulation(A, B, T, D, commands, x0):
    """x(t_k), k = 0..N, of ẋ = Ax + Bu(t): the command of t_j (commands[j + p], j ≥ −p) holds
    over [t_j + D, t_{j+1} + D). solve_ivp between the switches, tight tolerances."""
    n_steps = len(commands) - _past_count(T, D)
    p = _past_count(T, D)
    end = n_steps * T
    switches = np.arange(-p - 1, n_steps + 1) * T + D
    cuts = np.concatenate([np.arange(n_steps + 1) * T, switches[(switches > 0) & (switches < end)]])
    cuts = np.unique(np.round(cuts, 12))
    states = {0: x0}
    x = x0
    for a, b in itertools.pairwise(cuts):
        j = int(np.floor(((a + b) / 2 - D) / T))         # the command active mid-segment
        u = commands[j + p]
        sol = solve_ivp(lambda t, y, u=u: A @ y + B @ u, (a, b), x, method="DOP853",
                        rtol=1e-13, atol=1e-13)
        x = sol.y[:, -1]
        k = b / T
        if abs(k - round(k)) < 1e-9:
            states[round(k)] = x
    return np.stack([states[k] for k in range(n_steps + 1)])


def _past_count(T, D):
    m, rest = split_delay(T, D)
    return m + (rest > 0)


@pytest.mark.parametrize("delay_periods", [0.0, 0.3, 1.0, 1.7, 2.0])
def test_augmented_model_matches_direct_simulation(delay_periods):
    A, B = _random_system(3)
    A *= 0.5
    T = 0.1
    D = delay_periods * T
    Phi, Gamma0, Gamma1, p = zoh_with_delay(A, B, T, D)
    assert p == _past_count(T, D) == {0.0: 0, 0.3: 1, 1.0: 1, 1.7: 2, 2.0: 2}[delay_periods]
    assert bool(Gamma1.any()) == (delay_periods % 1 != 0)
    Ad, Bd = augmented(Phi, Gamma0, Gamma1, p)
    assert Ad.shape == (4 + 2 * p, 4 + 2 * p) and Bd.shape == (4 + 2 * p, 2)
    rng = np.random.default_rng(4)
    n_steps = 12
    commands = rng.normal(size=(p + n_steps, 2))     # δu_{−p} … δu_{−1}, then δu_0 … δu_{N−1}
    x0 = rng.normal(size=4)
    xi = np.concatenate([x0, commands[:p][::-1].ravel()])    # [δx_0; δu_{−1}; …; δu_{−p}]
    model = [x0]
    for k in range(n_steps):
        xi = Ad @ xi + Bd @ commands[p + k]
        model.append(xi[:4])
        assert np.array_equal(xi[4:], commands[k + 1:p + k + 1][::-1].ravel())   # the shift register
    direct = _direct_simulation(A, B, T, D, commands, x0)
    assert _rel(np.stack(model), direct) < SIMULATION_TOL


def test_augmented_model_is_wrong_if_delay_ignored():
    # The direct simulation can tell: the p = 0 model misses a 0.3 T delay by far more than the tolerance.
    A, B = _random_system(3)
    A *= 0.5
    T, D = 0.1, 0.03
    Phi, Gamma0, _, _ = zoh_with_delay(A, B, T, 0.0)
    commands = np.random.default_rng(4).normal(size=(1 + 12, 2))
    x0 = np.zeros(4)
    x, model = x0, [x0]
    for k in range(12):
        x = Phi @ x + Gamma0 @ commands[1 + k]
        model.append(x)
    assert _rel(np.stack(model), _direct_simulation(A, B, T, D, commands, x0)) > 1e3 * SIMULATION_TOL


# --- the sampled cost and the DARE

def test_van_loan_cost_matches_quadrature():
    A, B = _random_system(5)
    Q, R, T = np.diag([1.0, 2, 3, 4]), np.diag([0.5, 2.0]), 0.2
    Qd, Rd, Nd = sampled_cost(A, B, Q, R, T)
    M = np.zeros((6, 6))
    M[:4, :4], M[:4, 4:] = A, B
    W = np.zeros((6, 6))
    W[:4, :4], W[4:, 4:] = Q, R
    exact, _ = quad_vec(lambda s: expm(M.T * s) @ W @ expm(M * s), 0, T, epsabs=1e-14, epsrel=1e-13)
    full = np.block([[Qd, Nd], [Nd.T, Rd]])
    assert _rel(full, exact) < 1e-11


def _riccati_iteration(Ad, Bd, Qd, Rd, Nd, steps=20000):
    """The gain of the Riccati difference equation iterated to convergence (from P = Qd)."""
    P = Qd.copy()
    for _ in range(steps):
        K = np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Nd.T)
        P_next = Qd + Ad.T @ P @ Ad - (Ad.T @ P @ Bd + Nd) @ K
        if np.abs(P_next - P).max() < 1e-14 * np.abs(P).max():
            break
        P = (P_next + P_next.T) / 2
    return np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Nd.T)


@pytest.mark.parametrize("delay_periods", [0.0, 0.3, 1.0, 2.0])
def test_dlqr_gain_matches_python_control_and_the_riccati_iteration(delay_periods):
    import control

    A, B = _hover()
    T = 0.04
    Phi, Gamma0, Gamma1, p = zoh_with_delay(A, B, T, delay_periods * T)
    Ad, Bd = augmented(Phi, Gamma0, Gamma1, p)
    Qd, Rd, Nd = sampled_cost(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix, T, p)
    K = dlqr_gain(Ad, Bd, Qd, Rd, Nd)
    assert K.shape == (2, 6 + 2 * p)
    K_ref, _, _ = control.dlqr(Ad, Bd, Qd, Rd, Nd)
    assert _rel(K, K_ref) < DLQR_TOL
    assert _rel(K, _riccati_iteration(Ad, Bd, Qd, Rd, Nd)) < DLQR_TOL
    assert _radius(Ad - Bd @ K) < 1
    # batched: the same gain at each of several copies
    np.testing.assert_array_equal(dlqr_gain(np.stack([Ad] * 3), np.stack([Bd] * 3), Qd, Rd, Nd),
                                  np.stack([K] * 3))


def test_dlqr_gain_with_cross_term_matches_python_control_on_random_systems():
    import control

    A, B = _random_system(7, n=5, lead=(4,))
    Q, R, T = np.diag([1.0, 2, 3, 4, 5]), np.diag([0.5, 2.0]), 0.1
    Phi, Gamma0, _, _ = zoh_with_delay(A, B, T)
    Qd, Rd, Nd = sampled_cost(A, B, Q, R, T)
    assert np.abs(Nd).max() > 1e-3                   # the cross term matters
    K = dlqr_gain(Phi, Gamma0, Qd, Rd, Nd)
    for k in range(4):
        K_ref, _, _ = control.dlqr(Phi[k], Gamma0[k], Qd[k], Rd[k], Nd[k])
        assert _rel(K[k], K_ref) < DLQR_TOL


def test_discrete_gain_tends_to_the_continuous_lqr_like_T():
    A, B = _hover()
    Q, R = PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix
    K_c = gain_from_riccati(B[None], solve_care(A[None], B[None], Q, R), R)[0]
    errors = []
    for T in (1e-2, 1e-3, 1e-4):
        Phi, Gamma0, _, _ = zoh_with_delay(A, B, T)
        errors.append(_rel(dlqr_gain(Phi, Gamma0, *sampled_cost(A, B, Q, R, T)), K_c))
    assert errors[0] > errors[1] > errors[2]
    assert 8 < errors[0] / errors[1] < 12.5
    assert 8 < errors[1] / errors[2] < 12.5


def test_undesignable_model_raises_design_error():
    Ad = np.diag([1.5, 0.5])                        # an unstable mode the input cannot reach
    Bd = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match="discrete ARE has no stabilising solution"):
        dlqr_gain(Ad, Bd, np.eye(2), np.eye(1))


def test_non_stabilising_riccati_solution_raises_design_error(monkeypatch):
    # Should the solver return a P whose gain does not stabilise, the closed-loop check refuses it.
    import scipy.linalg

    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", lambda a, b, q, r, s=None: np.zeros_like(a))
    Ad = np.diag([1.5, 0.5])
    Bd = np.array([[1.0], [0.0]])
    with pytest.raises(DesignError, match="spectral radius is 1.5"):
        dlqr_gain(Ad, Bd, np.eye(2), np.eye(1))


# --- delay compensation on the hover model

def _hover_designs(T, D):
    A, B = _hover()
    Q, R = PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix
    Phi, Gamma0, Gamma1, p = zoh_with_delay(A, B, T, D)
    Ad, Bd = augmented(Phi, Gamma0, Gamma1, p)
    K = dlqr_gain(Ad, Bd, *sampled_cost(A, B, Q, R, T, p))
    Phi0, Gamma00, _, _ = zoh_with_delay(A, B, T)
    K0 = dlqr_gain(Phi0, Gamma00, *sampled_cost(A, B, Q, R, T))
    ignoring = np.concatenate([K0, np.zeros((2, 2 * p))], axis=1)
    return _radius(Ad - Bd @ K), _radius(Ad - Bd @ ignoring)


@pytest.mark.parametrize("periods", [1, 2, 6])
def test_delay_compensation_beats_ignoring_the_delay(periods):
    T = 0.04
    compensated, ignoring = _hover_designs(T, periods * T)
    assert compensated < 1
    assert compensated < ignoring
    if periods == 6:
        assert ignoring > 1                        # ignoring 0.24 s of latency destabilises hover


@pytest.mark.parametrize("periods", [1, 2])
def test_integer_delay_design_keeps_the_undelayed_poles(periods):
    # A pure delay of m periods: the optimal law is the undelayed LQR of the same (rectangle) cost
    # applied to the predicted state, so the closed loop's characteristic polynomial is
    # z^{2m} times that of Φ − Γ0 K0.
    A, B = _hover()
    Q, R, T = PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix, 0.04
    Phi, Gamma0, _, _ = zoh_with_delay(A, B, T)
    K0 = dlqr_gain(Phi, Gamma0, Q * T, R * T)
    Phi, Gamma0, Gamma1, p = zoh_with_delay(A, B, T, periods * T)
    Ad, Bd = augmented(Phi, Gamma0, Gamma1, p)
    K = dlqr_gain(Ad, Bd, *sampled_cost(A, B, Q, R, T, p))
    expected = np.concatenate([np.poly(Phi - Gamma0 @ K0), np.zeros(2 * p)])
    np.testing.assert_allclose(np.poly(Ad - Bd @ K), expected, rtol=0, atol=1e-10)


# --- the schedule along a circle

@pytest.mark.parametrize("period", [0.01, 0.04])
@pytest.mark.parametrize("delay_periods", [0.0, 0.3, 1.0, 2.0])
def test_discrete_gains_along_a_circle(period, delay_periods):
    trajectory = Circle()
    gains = DiscreteGains(trajectory, NOMINAL, PAPER_WEIGHTS, period=period,
                          delay=delay_periods * period, spacing=SPACING)
    p = gains.p
    assert p == {0.0: 0, 0.3: 1, 1.0: 1, 2.0: 2}[delay_periods]
    assert gains.period == period and gains.delay == delay_periods * period
    t = np.arange(0, 200) * period * 0.37              # times off the knots
    Kx, Ku = gains(t), gains.past(t)
    assert Kx.shape == (len(t), 2, 6) and Ku.shape == (len(t), 2, 2 * p)
    exact = gains.exact(t)
    full = np.concatenate([Kx, Ku], axis=-1)
    rel = np.abs(full - exact).max(axis=(1, 2)) / np.abs(exact).max(axis=(1, 2))
    assert rel.max() < INTERPOLATION_TOL
    knots = np.arange(0, 40) * SPACING
    np.testing.assert_allclose(gains.full(knots), gains.exact(knots), rtol=0, atol=1e-12)
    # the interpolated gains stabilise the sampled linearisation at these times
    x_ref, u_ff = reference_from_flat(trajectory.flat(t, 4), NOMINAL)
    A, B = jacobians(x_ref, u_ff, NOMINAL)
    Ad, Bd = augmented(*zoh_with_delay(A, B, period, gains.delay))
    assert _radius(Ad - Bd @ full).max() < 1


def test_discrete_gains_do_not_depend_on_how_times_are_blocked():
    gains = DiscreteGains(Circle(), NOMINAL, PAPER_WEIGHTS, period=0.01, delay=0.013, spacing=SPACING)
    t = np.arange(0, 401) * 0.01
    whole, past = gains(t), gains.past(t)
    fresh = DiscreteGains(Circle(), NOMINAL, PAPER_WEIGHTS, period=0.01, delay=0.013, spacing=SPACING)
    np.testing.assert_array_equal(whole, np.concatenate([fresh(t[:123]), fresh(t[123:300]), fresh(t[300:])]))
    np.testing.assert_array_equal(past, np.concatenate([fresh.past(t[:200]), fresh.past(t[200:])]))


def test_zero_delay_schedule_is_the_van_loan_design():
    gains = DiscreteGains(Circle(), NOMINAL, PAPER_WEIGHTS, period=0.02, spacing=SPACING)
    t = np.array([0.0, 1.0])
    x_ref, u_ff = reference_from_flat(Circle().flat(t, 4), NOMINAL)
    A, B = jacobians(x_ref, u_ff, NOMINAL)
    Phi, Gamma0, _, _ = zoh_with_delay(A, B, 0.02)
    K = dlqr_gain(Phi, Gamma0, *sampled_cost(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix, 0.02))
    np.testing.assert_allclose(gains(t), K, rtol=0, atol=1e-12)
    assert gains.p == 0 and gains.past(t).shape == (2, 2, 0)


@pytest.mark.parametrize("period", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_period_is_refused(period):
    with pytest.raises(ValueError, match="controller.rate"):
        DiscreteGains(Circle(), NOMINAL, PAPER_WEIGHTS, period=period, spacing=SPACING)


@pytest.mark.parametrize("delay", [-0.001, float("nan"), float("inf"), 1.0001])
def test_bad_delay_is_refused(delay):
    with pytest.raises(ValueError, match="controller.delay"):
        DiscreteGains(Circle(), NOMINAL, PAPER_WEIGHTS, period=0.01, delay=delay, spacing=SPACING)


def test_fifty_periods_of_delay_are_allowed():
    gains = DiscreteGains(Circle(), NOMINAL, PAPER_WEIGHTS, period=0.01, delay=0.5, spacing=SPACING)
    assert gains.p == 50 and gains.past(np.array([0.3])).shape == (1, 2, 100)


@pytest.mark.parametrize("delay_periods", [1.0, 2.0, 0.3, 1.7])   # more: a zero eigenvalue of multiplicity 2p is computed only to eps^(1/2p)
def test_the_predictor_keeps_the_delay_free_poles_and_adds_zeros(delay_periods):
    """The augmented plant under predictor_gains has the delay-free closed loop's eigenvalues
    and p·r more at zero (finite spectrum assignment), whole periods or not."""
    from planquad.controllers.discrete import predictor_gains

    T = 0.04
    A, B = jacobians(np.zeros(6), np.array([NOMINAL.mass * NOMINAL.gravity, 0.0]), NOMINAL)
    Phi, Gamma, _, _ = zoh_with_delay(A, B, T)
    K0 = dlqr_gain(Phi, Gamma, *sampled_cost(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix, T))
    Phi_d, Gamma0, Gamma1, p = zoh_with_delay(A, B, T, delay_periods * T)
    Ad, Bd = augmented(Phi_d, Gamma0, Gamma1, p)
    eig = np.linalg.eigvals(Ad - Bd @ predictor_gains(A, B, K0, T, delay_periods * T))
    free = np.linalg.eigvals(Phi - Gamma @ K0)
    nonzero = eig[np.abs(eig) > 1e-6]
    assert len(nonzero) == 6 and np.sum(np.abs(eig) <= 1e-6) == 2 * p
    np.testing.assert_allclose(np.sort_complex(nonzero), np.sort_complex(free), rtol=0, atol=1e-9)
