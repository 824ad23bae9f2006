"""Finite-horizon LQR: against an independent DOP853 integration, closed forms, the ARE and the cost."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import NOMINAL, PAPER_WEIGHTS
from planquad.vehicle.dynamics import jacobians
from planquad.controllers.finite_horizon import FiniteHorizonGains, FiniteHorizonLqr
from planquad.reference.inversion import reference_from_flat
from planquad.controllers.riccati import solve_care
from planquad.controllers.schedule import GainSchedule
from planquad.reference.shapes import Circle, Hover

DOP853_RTOL, DOP853_ATOL = 1e-11, 1e-12
RICCATI_TOL = 1e-7        # relative to max |P|, at the default 5 ms spacing, off the knots
ARE_TOL = 1e-8            # relative, far (≥ 30 s ≫ 1/1.4 s) from the horizon
SCALAR_TOL = 1e-7         # relative, scalar closed form at 5 ms; Qf = 7 decays at up to 56/s
COST_TOL = 1e-7           # relative, closed-loop cost against x0ᵀ P(t0) x0


def _riccati_reference(gains, times):
    """P(times) by DOP853 on the flattened 36-vector, backward from Qf: independent of the sweep."""
    Q, R = gains.Q, gains.R

    def rhs(t, p):
        P = p.reshape(6, 6)
        A, B = (m[0] for m in gains.linearisation(np.array([t])))
        return -(P @ A + A.T @ P - P @ B @ np.linalg.solve(R, B.T) @ P + Q).ravel()

    sol = solve_ivp(rhs, (gains.tf, gains.t0), gains.Qf.ravel(), method="DOP853",
                    rtol=DOP853_RTOL, atol=DOP853_ATOL, dense_output=True)
    assert sol.success
    return sol.sol(times).T.reshape(-1, 6, 6)


@pytest.mark.parametrize("Qf", [None, PAPER_WEIGHTS.Q_matrix], ids=["Qf=0", "Qf=Q"])
def test_riccati_matches_dop853_on_a_circle(Qf):
    gains = FiniteHorizonGains(Circle(), NOMINAL, PAPER_WEIGHTS, t0=0.0, tf=10.0, Qf=Qf)
    t = np.linspace(0.0, 10.0, 777)          # mostly off the knots, both ends included
    P_ref = _riccati_reference(gains, t)
    error = np.abs(gains.P(t) - P_ref).max() / np.abs(P_ref).max()
    assert error < RICCATI_TOL


def test_P_is_symmetric_positive_definite_before_the_horizon():
    gains = FiniteHorizonGains(Circle(), NOMINAL, PAPER_WEIGHTS, t0=0.0, tf=20.0)
    t = np.linspace(0.0, 20.0, 3001)[:-1]     # P(tf) = Qf = 0 is only semi-definite
    P = gains.P(t)
    assert np.array_equal(P, np.swapaxes(P, 1, 2))
    assert np.linalg.eigvalsh(P)[:, 0].min() > 0


@pytest.mark.parametrize("Qf", [None, np.diag([1.0, 2, 3, 4, 5, 6])], ids=["Qf=0", "Qf=diag"])
def test_P_at_the_horizon_is_Qf_exactly(Qf):
    gains = FiniteHorizonGains(Circle(), NOMINAL, PAPER_WEIGHTS, t0=0.3, tf=7.7, Qf=Qf)
    expected = np.zeros((6, 6)) if Qf is None else Qf      # Drake's default Qf is zero
    assert np.array_equal(gains.P(np.array([7.7]))[0], expected)


def test_far_from_the_horizon_P_is_the_are_solution_on_hover():
    # Slowest closed-loop pole ≈ −0.71 ± 0.73j, so P(t) − P_are ~ exp(−1.4 (tf − t)).
    gains = FiniteHorizonGains(Hover((0.5, 1.0)), NOMINAL, PAPER_WEIGHTS, t0=0.0, tf=40.0)
    t = np.linspace(0.0, 10.0, 11)
    A, B = jacobians(*reference_from_flat(Hover((0.5, 1.0)).flat(t, 4), NOMINAL), NOMINAL)
    P_are = solve_care(A, B, PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix)
    error = np.abs(gains.P(t) - P_are).max() / np.abs(P_are).max()
    assert error < ARE_TOL
    schedule = GainSchedule(Hover((0.5, 1.0)), NOMINAL, PAPER_WEIGHTS, spacing=0.05)
    np.testing.assert_allclose(gains(t), schedule.exact(t), rtol=0, atol=ARE_TOL * 10)


@pytest.mark.parametrize("Qf", [0.0, 0.3, 2.0, 7.0])
def test_scalar_closed_form(Qf):
    # ẋ = u, cost q x² + r u²: with τ = tf − t, dP/dτ = q − P²/r, so P = p∞ y with
    # y = tanh(ωτ + atanh(Qf/p∞)) = (Qf/p∞ + tanh ωτ) / (1 + (Qf/p∞) tanh ωτ),
    # p∞ = √(q r), ω = √(q/r). Qf = p∞ stays put; Qf > p∞ decays down to p∞.
    q, r, t0, tf = 4.0, 0.25, -1.0, 3.0
    lqr = FiniteHorizonLqr(lambda t: (np.zeros((len(t), 1, 1)), np.ones((len(t), 1, 1))),
                           np.array([[q]]), np.array([[r]]), t0=t0, tf=tf, Qf=np.array([[Qf]]))
    t = np.linspace(t0, tf, 397)              # off the 5 ms knots, so the Hermite interpolant counts
    p_inf, omega = math.sqrt(q * r), math.sqrt(q / r)
    y0, th = Qf / p_inf, np.tanh(omega * (tf - t))
    expected = p_inf * (y0 + th) / (1 + y0 * th)
    np.testing.assert_allclose(lqr.P(t)[:, 0, 0], expected, rtol=SCALAR_TOL, atol=1e-12)
    np.testing.assert_allclose(lqr(t)[:, 0, 0], expected / r, rtol=SCALAR_TOL, atol=1e-12)


def test_closed_loop_cost_equals_the_cost_to_go():
    # The semantics: cost ∫ (Δxᵀ Q Δx + Δuᵀ R Δu) dt + Δx(tf)ᵀ Qf Δx(tf) from Δx(t0) is
    # Δx(t0)ᵀ P(t0) Δx(t0) under Δu = −K(t) Δx (no factor ½, as in Drake).
    t0, tf = 1.0, 6.0
    Qf = np.diag([3.0, 1, 3, 1, 2, 0.5])
    gains = FiniteHorizonGains(Circle(), NOMINAL, PAPER_WEIGHTS, t0=t0, tf=tf, Qf=Qf)
    Q, R = PAPER_WEIGHTS.Q_matrix, PAPER_WEIGHTS.R_matrix

    def rhs(t, z):
        dx = z[:6]
        A, B = (m[0] for m in gains.linearisation(np.array([t])))
        du = -gains(np.array([t]))[0] @ dx
        return np.concatenate([A @ dx + B @ du, [dx @ Q @ dx + du @ R @ du]])

    dx0 = np.array([0.2, -0.1, 0.3, 0.05, -0.1, 0.2])
    sol = solve_ivp(rhs, (t0, tf), np.concatenate([dx0, [0.0]]), method="DOP853",
                    rtol=DOP853_RTOL, atol=DOP853_ATOL)
    dxf, running = sol.y[:6, -1], sol.y[6, -1]
    cost = running + dxf @ Qf @ dxf
    assert cost == pytest.approx(dx0 @ gains.P(np.array([t0]))[0] @ dx0, rel=COST_TOL)


def test_gains_do_not_depend_on_how_times_are_blocked():
    gains = FiniteHorizonGains(Circle(), NOMINAL, PAPER_WEIGHTS, t0=0.0, tf=4.0)
    t = np.arange(4001) * 1e-3
    whole = gains(t)
    blocks = np.concatenate([gains(t[i:i + 333]) for i in range(0, len(t), 333)])
    assert np.array_equal(whole, blocks)
    assert whole.shape == (len(t), 2, 6)


def test_times_outside_the_horizon_are_refused_with_the_fix():
    gains = FiniteHorizonGains(Circle(), NOMINAL, PAPER_WEIGHTS, t0=0.0, tf=2.0)
    with pytest.raises(ValueError, match=r"defined on \[0.0, 2.0\].*horizon that covers the run"):
        gains(np.array([1.0, 2.5]))


@pytest.mark.parametrize("Qf, match", [(np.ones((5, 5)), "6×6"),
                                       (np.triu(np.ones((6, 6))), "symmetric"),
                                       (-np.eye(6), "semi-definite")])
def test_bad_terminal_costs_are_refused(Qf, match):
    with pytest.raises(ValueError, match=match):
        FiniteHorizonGains(Circle(), NOMINAL, PAPER_WEIGHTS, t0=0.0, tf=1.0, Qf=Qf)
