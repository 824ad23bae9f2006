"""Analytic derivatives of the references against finite differences and closed forms."""

import math

import numpy as np
import pytest

from planquad.reference.shapes import Circle, FigureEight, Hover

TRAJECTORIES = [Hover((0.3, -1.0)), Circle(), Circle(radius=2.5, period=3.0, center=(1, 2), phase=0.7),
                FigureEight(), FigureEight(width=3.0, height=0.5, period=5.0, center=(-1, 0.5))]
FD_STEP = 1e-4
FD_TOL = 1e-6   # relative to the derivative's scale; central differences are O(step²)


@pytest.mark.parametrize("trajectory", TRAJECTORIES, ids=repr)
def test_each_derivative_is_the_finite_difference_of_the_one_below(trajectory):
    t = np.linspace(-1.0, 7.0, 37)
    d_plus = trajectory.flat(t + FD_STEP, 5)
    d_minus = trajectory.flat(t - FD_STEP, 5)
    d = trajectory.flat(t, 5)
    fd = (d_plus[..., :-1] - d_minus[..., :-1]) / (2 * FD_STEP)
    scale = np.abs(d[..., 1:]).max(axis=0, keepdims=True) + 1e-9
    assert np.all(np.abs(fd - d[..., 1:]) <= FD_TOL * scale + 1e-9)


def test_shapes_follow_t():
    c = Circle()
    assert c.flat(0.5, 4).shape == (2, 5)
    assert c.flat(np.zeros(7), 3).shape == (7, 2, 4)
    assert c.flat(np.zeros((3, 4)), 5).shape == (3, 4, 2, 6)


def test_circle_closed_form():
    c = Circle(radius=2.0, period=4 * math.pi, center=(1.0, -1.0))
    t = np.linspace(0, 10, 11)
    d = c.flat(t, 2)
    np.testing.assert_allclose(d[:, 0, 0], 1 + 2 * np.cos(0.5 * t), atol=1e-15)
    np.testing.assert_allclose(d[:, 1, 0], -1 + 2 * np.sin(0.5 * t), atol=1e-15)
    # Centripetal acceleration r w^2 toward the center.
    np.testing.assert_allclose(np.hypot(d[:, 0, 2], d[:, 1, 2]), 2 * 0.25, atol=1e-15)


def test_figure_eight_crosses_itself_at_the_center():
    f = FigureEight(center=(0.5, 2.0))
    d = f.flat(np.array([0.0, f.period / 2]), 1)
    np.testing.assert_allclose(d[:, :, 0], [[0.5, 2.0], [0.5, 2.0]], atol=1e-15)
    assert d[0, 0, 1] > 0 and d[0, 1, 1] > 0


def test_order_out_of_range_is_refused():
    with pytest.raises(ValueError, match="order"):
        Circle().flat(0.0, 8)
