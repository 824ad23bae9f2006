"""The law and the mixer: closed forms, and the tabulated fast path against the plain law."""

import numpy as np

from conftest import NOMINAL, PAPER_WEIGHTS, TABLE1_REAL
from planquad.controllers.tracking import TrackingLaw
from planquad.vehicle.mixer import input_from_thrust, mixer, thrust_from_input
from planquad.controllers.schedule import GainSchedule
from planquad.reference.shapes import FigureEight


def test_mixer_inverts_equation_1():
    rng = np.random.default_rng(2)
    thrust = rng.uniform(0, 2, (10, 2))
    for arm in (1.0, 1.01, 0.2):
        np.testing.assert_allclose(thrust_from_input(input_from_thrust(thrust, arm), arm), thrust,
                                   rtol=0, atol=1e-14)
    np.testing.assert_array_equal(mixer(2.0), [[0.5, 0.25], [0.5, -0.25]])


def _law(feedback=True):
    trajectory = FigureEight()
    gains = GainSchedule(trajectory, NOMINAL, PAPER_WEIGHTS, spacing=0.05) if feedback else None
    return TrackingLaw(trajectory, NOMINAL, gains)


def test_table_equals_the_plain_law_on_its_grid():
    law = _law()
    table = law.tabulate(3.0, 5e-4, 1001)
    t = table.t0 + np.arange(1001) * table.dt
    rng = np.random.default_rng(4)
    x = table.x_ref + rng.normal(0, 0.1, (1001, 6))
    from_table = table.u_ff - np.einsum("nij,nj->ni", table.K, x - table.x_ref)
    np.testing.assert_allclose(from_table, law.evaluate(t, x)[0], rtol=0, atol=1e-12)


def test_on_the_reference_the_law_is_the_feedforward():
    law = _law()
    table = law.tabulate(0.0, 1e-3, 50)
    t = np.arange(50) * 1e-3
    np.testing.assert_array_equal(law.evaluate(t, table.x_ref)[0], table.u_ff)


def test_feedforward_only_ignores_the_state():
    law = _law(feedback=False)
    t = np.linspace(0, 5, 7)
    x = np.random.default_rng(0).normal(size=(7, 6))
    np.testing.assert_array_equal(law.evaluate(t, x)[0], law.evaluate(t, np.zeros((7, 6)))[0])
    assert not law.tabulate(0.0, 1e-3, 5).K.any()


def test_thrusts_use_the_nominal_arm():
    trajectory = FigureEight()
    nominal = TrackingLaw(trajectory, NOMINAL, None)
    other = TrackingLaw(trajectory, TABLE1_REAL, None)
    t = np.array([1.0])
    u, cmd, _ = nominal.evaluate(t, np.zeros((1, 6)))
    np.testing.assert_array_equal(cmd, thrust_from_input(u, NOMINAL.arm))
    assert not np.allclose(cmd, other.evaluate(t, np.zeros((1, 6)))[1])
