"""Waypoint references: interpolation, smoothness, optimality, time allocation, CSV input."""

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from planquad.errors import ScenarioError
from planquad.reference.waypoints import MinimumSnap, RestToRest, _qp, from_csv

WAYPOINT_TOL = 1e-9     # m, absolute: waypoints are O(1..10) m
KNOT_TOL = 1e-6         # relative to the derivative's largest value: knot ± 1e-9 s moves it by ~1e-8
FD_STEP = 1e-5          # s, against durations >= 0.5 s (their 7th derivatives reach ~1e7)
FD_TOL = 1e-6           # relative to the derivative's largest value; the error is ~step²/6 · (k+3)th


def random_waypoints(seed: int, k: int | None = None) -> MinimumSnap:
    """k (3..8 by default) points of O(3 m) at random durations in [0.5, 3] s, from a random t0."""
    rng = np.random.default_rng(seed)
    k = k or int(rng.integers(3, 9))
    times = rng.uniform(-2, 2) + np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 3.0, k - 1))])
    return MinimumSnap(rng.normal(scale=3.0, size=(k, 2)), times)


def scale_of(trajectory, t0, t1, order=5):
    """Largest |derivative k| over a dense grid, per k. Shape (order + 1,)."""
    d = trajectory.flat(np.linspace(t0, t1, 4001), order)
    return np.abs(d).max(axis=(0, 1)) + 1e-12


SEEDS = range(6)


@pytest.mark.parametrize("seed", SEEDS)
def test_passes_through_every_waypoint(seed):
    m = random_waypoints(seed)
    np.testing.assert_allclose(m.flat(np.array(m.times), 0)[..., 0], m.points, rtol=0, atol=WAYPOINT_TOL)


@pytest.mark.parametrize("seed", SEEDS)
def test_continuous_through_derivative_5_at_interior_knots(seed):
    m = random_waypoints(seed)
    scale = scale_of(m, m.times[0], m.t_end)
    for knot in m.times[1:-1]:
        eps = 1e-9 * max(1.0, abs(knot))
        left, right = m.flat(knot - eps, 5), m.flat(knot + eps, 5)
        assert np.all(np.abs(left - right) <= KNOT_TOL * scale), (knot, left - right)


@pytest.mark.parametrize("seed", SEEDS)
def test_derivative_6_is_continuous_too(seed):
    """C^6 at interior knots, from the coefficients (flat stops at 5): tau = 1 of one, 0 of the next."""
    m = random_waypoints(seed)
    c, durations = m.coefficients, np.diff(m.times)
    for k in range(7):
        falling = np.array([math.perm(j, k) for j in range(10)], dtype=float)
        end_of_left = (c[:-1] * falling).sum(-1) / durations[:-1, None] ** k
        start_of_right = c[1:, :, k] * math.factorial(k) / durations[1:, None] ** k
        tol = 1e-8 * np.abs(end_of_left).max() + 1e-12
        np.testing.assert_allclose(end_of_left, start_of_right, rtol=0, atol=tol)


@pytest.mark.parametrize("seed", SEEDS)
def test_ends_rest_through_snap_and_hold_outside(seed):
    m = random_waypoints(seed)
    scale = scale_of(m, m.times[0], m.t_end)
    for end, point, outside in ((m.times[0], m.points[0], -1.0), (m.t_end, m.points[-1], 1.0)):
        d = m.flat(end, 5)
        assert np.all(np.abs(d[:, 1:5]) <= 1e-9 * scale[1:5])
        held = m.flat(end + outside * np.array([1e-9, 1.0, 100.0]), 5)
        np.testing.assert_array_equal(held[:, :, 0], [point] * 3)
        np.testing.assert_array_equal(held[:, :, 1:], 0.0)
        # Documented: the fifth derivative is free at the ends (C^4 joined to the held rest).
        assert np.abs(d[:, 5]).max() > 1e-6 * scale[5]


@pytest.mark.parametrize("seed", SEEDS)
def test_each_derivative_is_the_finite_difference_of_the_one_below(seed):
    m = random_waypoints(seed)
    t0, t1 = m.times[0], m.t_end
    # Away from t0 and t_end, where the fifth derivative jumps; interior knots are C^6.
    t = np.concatenate([np.linspace(t0 + 10 * FD_STEP, t1 - 10 * FD_STEP, 301), [t0 - 1, t1 + 1]])
    d = m.flat(t, 5)
    fd = (m.flat(t + FD_STEP, 5)[..., :-1] - m.flat(t - FD_STEP, 5)[..., :-1]) / (2 * FD_STEP)
    assert np.all(np.abs(fd - d[..., 1:]) <= FD_TOL * scale_of(m, t0, t1)[1:])


def axis_cost(H, c):
    return float(c @ (H @ c))


@pytest.mark.parametrize("seed", SEEDS)
def test_no_feasible_perturbation_lowers_the_snap(seed):
    """Adding any vector of the constraints' null space keeps every constraint and raises the cost."""
    m = random_waypoints(seed)
    H, A, b = _qp(np.array(m.times), np.array(m.points))
    A = A.toarray()
    null = scipy.linalg.null_space(A)
    n_segments = len(m.times) - 1
    assert null.shape[1] == 2 * (n_segments - 1)     # 10 n unknowns, 8 n + 2 constraints
    rng = np.random.default_rng(100 + seed)
    for axis in (0, 1):
        c = m.coefficients[:, axis, :].ravel()
        np.testing.assert_allclose(A @ c, b[:, axis], rtol=0, atol=1e-9 * np.abs(A).max())
        best = axis_cost(H, c)
        # First-order optimality: the gradient has no component along the feasible directions.
        assert np.abs(null.T @ (H @ c)).max() <= 1e-8 * np.abs(H @ c).max() + 1e-12
        for size in (1e-3, 1e-1, 10.0):
            z = rng.normal(size=null.shape[1])
            worse = axis_cost(H, c + size * np.abs(c).max() * null @ z / np.linalg.norm(z))
            assert worse > best


@pytest.mark.parametrize("seed", SEEDS)
def test_snap_cost_is_the_integral_of_snap_squared(seed):
    m = random_waypoints(seed)

    def snap_squared(t):
        return float(np.sum(m.flat(t, 4)[:, 4] ** 2))

    integral = sum(scipy.integrate.quad(snap_squared, a, b, epsabs=0, epsrel=1e-12, limit=200)[0]
                   for a, b in zip(m.times[:-1], m.times[1:]))
    assert m.snap_cost() == pytest.approx(integral, rel=1e-9)
    # And the QP's objective is the same number in its units (time in mean durations).
    H, _, _ = _qp(np.array(m.times), np.array(m.points))
    mean = np.diff(m.times).mean()
    qp = sum(axis_cost(H, m.coefficients[:, a, :].ravel()) for a in (0, 1)) / mean ** 7
    assert qp == pytest.approx(integral, rel=1e-9)


def test_two_points_give_the_degree_9_rest_to_rest_step():
    """One segment: its 10 end conditions fix it, the step 126 t^5 - 420 t^6 + 540 t^7 - 315 t^8 + 70 t^9."""
    m = MinimumSnap([(1.0, -1.0), (3.0, 2.0)], [0.5, 2.5])
    tau = np.linspace(0, 1, 11)
    s = 126 * tau**5 - 420 * tau**6 + 540 * tau**7 - 315 * tau**8 + 70 * tau**9
    expected = np.array([1.0, -1.0]) + np.outer(s, [2.0, 3.0])
    np.testing.assert_allclose(m.flat(0.5 + 2 * tau, 0)[..., 0], expected, rtol=0, atol=1e-12)


def grid_peaks(m, n=200_001):
    d = m.flat(np.linspace(m.times[0], m.t_end, n), 2)
    return np.hypot(d[:, 0, 1], d[:, 1, 1]).max(), np.hypot(d[:, 0, 2], d[:, 1, 2]).max()


LIMIT_CASES = {
    "zigzag": np.array([[0, 0], [2, 1], [4, -1], [6, 1], [8, 0]], dtype=float),
    "short hop": np.array([[0, 0], [0.05, 0.02]]),
    "random": np.random.default_rng(7).normal(scale=5.0, size=(7, 2)),
    "square": np.array([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]], dtype=float),
}


@pytest.mark.parametrize("name", LIMIT_CASES)
def test_from_limits_keeps_speed_and_acceleration_within_limits(name):
    v, a = 1.5, 0.8
    m = MinimumSnap.from_limits(LIMIT_CASES[name], max_speed=v, max_acceleration=a, t0=3.0)
    assert m.times[0] == 3.0
    speed, accel = grid_peaks(m)
    assert speed <= v and accel <= a
    assert max(speed / v, accel / a) > 1 - 1e-6   # and one of them binds: not needlessly slow
    # from_limits aims 1e-9 inside (2e-9 for the acceleration, which scales with time squared).
    assert max(m.max_norm(1) / v, m.max_norm(2) / a) == pytest.approx(1.0, abs=3e-9)


def test_from_limits_along_a_long_path_is_within_2x_of_length_over_speed():
    points = np.column_stack([np.linspace(0, 200, 41), np.zeros(41)])
    m = MinimumSnap.from_limits(points, max_speed=2.0, max_acceleration=1.0)
    assert grid_peaks(m)[0] <= 2.0
    assert 200 / 2.0 < m.t_end < 2 * 200 / 2.0


def test_from_limits_lone_long_segment_takes_its_closed_form_time():
    """Speed binds; the degree-9 step's slope peaks at 630/256, so T = 630/256 L / v."""
    m = MinimumSnap.from_limits([(0, 0), (30, 40)], max_speed=2.0, max_acceleration=10.0)
    assert m.t_end == pytest.approx(630 / 256 * 50 / 2.0, rel=1e-8)


def test_from_limits_refuses_repeated_points_and_bad_limits():
    with pytest.raises(ValueError, match=r"points\[2\]: equals points\[1\]"):
        MinimumSnap.from_limits([(0, 0), (1, 0), (1, 0)], max_speed=1, max_acceleration=1)
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="max_speed: expected a finite number > 0"):
            MinimumSnap.from_limits([(0, 0), (1, 0)], max_speed=bad, max_acceleration=1)


# --- RestToRest

MOVE = RestToRest(start=(1.0, -2.0), end=(4.0, 2.0), duration=2.5, t0=0.5)


def test_rest_to_rest_endpoints_and_rest_through_derivative_5():
    scale = scale_of(MOVE, 0.5, 3.0)
    for t, point in ((0.5, MOVE.start), (3.0, MOVE.end)):
        d = MOVE.flat(t, 5)
        np.testing.assert_allclose(d[:, 0], point, rtol=0, atol=1e-12)
        assert np.all(np.abs(d[:, 1:]) <= 1e-10 * scale[1:])
        for side in (-1e-9, 1e-9):
            assert np.all(np.abs(MOVE.flat(t + side, 5) - d) <= KNOT_TOL * scale)
    np.testing.assert_array_equal(MOVE.flat(-5.0, 5)[:, 0], MOVE.start)
    np.testing.assert_array_equal(MOVE.flat(9.0, 5)[:, 1:], 0.0)


def test_rest_to_rest_is_symmetric_about_its_midpoint_with_the_closed_form_speed():
    s = np.linspace(0, 1.25, 26)
    mid = np.add(MOVE.start, MOVE.end) / 2
    ahead, behind = MOVE.flat(1.75 + s, 5), MOVE.flat(1.75 - s, 5)
    np.testing.assert_allclose(ahead[:, :, 0] - mid, -(behind[:, :, 0] - mid), atol=1e-12)
    sign = (-1.0) ** np.arange(1, 6)          # odd derivatives even in s, even ones odd
    np.testing.assert_allclose(ahead[:, :, 1:], -sign * behind[:, :, 1:], rtol=1e-9, atol=1e-9)
    tau = np.linspace(0, 1, 21)
    speed = np.hypot(*MOVE.flat(0.5 + 2.5 * tau, 1)[:, :, 1].T)
    np.testing.assert_allclose(speed, 5.0 / 2.5 * 2772 * tau**5 * (1 - tau) ** 5, rtol=0, atol=1e-10)


def test_rest_to_rest_derivatives_are_finite_differences():
    t = np.linspace(0.5 + 10 * FD_STEP, 3.0 - 10 * FD_STEP, 101)
    d = MOVE.flat(t, 5)
    fd = (MOVE.flat(t + FD_STEP, 5)[..., :-1] - MOVE.flat(t - FD_STEP, 5)[..., :-1]) / (2 * FD_STEP)
    assert np.all(np.abs(fd - d[..., 1:]) <= FD_TOL * scale_of(MOVE, 0.5, 3.0)[1:])


def test_rest_to_rest_refuses_bad_fields():
    with pytest.raises(ValueError, match="duration: expected a finite number > 0"):
        RestToRest((0, 0), (1, 1), 0.0)
    with pytest.raises(ValueError, match=r"start, end\[1\]: expected finite numbers"):
        RestToRest((0, 0), (1, math.nan), 1.0)


# --- CSV

def write(tmp_path, text, name="waypoints.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_round_trip_with_columns_in_any_order(tmp_path):
    points, times = [(0.0, 1.0), (2.0, 1.5), (3.0, -1.0)], [0.0, 1.5, 4.0]
    rows = "".join(f"{z!r}, {t!r}, {x!r}\n" for (x, z), t in zip(points, times))
    m = from_csv(write(tmp_path, "Z,t,X\n" + rows + "\n"))
    assert m == MinimumSnap(points, times)
    t = np.linspace(-1, 5, 61)
    np.testing.assert_array_equal(m.flat(t, 5), MinimumSnap(points, times).flat(t, 5))


BAD_CSV = {
    "missing column": ("t,X\n0,1\n1,2\n", r":1: missing column Z"),
    "extra column": ("t,X,Z,Y\n0,1,2,3\n", r":1: column 'Y': expected each of t, X, Z once"),
    "duplicate column": ("t,X,X\n", r":1: column 'X': expected each of t, X, Z once"),
    "not a number": ("t,X,Z\n0,0,0\n1,abc,0\n", r":3: X: expected a number, got 'abc'"),
    "time goes back": ("t,X,Z\n0,0,0\n1.0,1,0\n0.9,2,0\n", r":4: t: times must increase \(0.9 after 1.0\)"),
    "time repeats": ("t,X,Z\n0,0,0\n0,1,0\n", r":3: t: times must increase \(0.0 after 0.0\)"),
    "one row": ("t,X,Z\n0,0,0\n", r":2: expected at least 2 waypoint rows after the header, got 1"),
    "no rows": ("t,X,Z\n", r":1: expected at least 2 waypoint rows after the header, got 0"),
    "nan": ("t,X,Z\n0,0,0\n1,0,nan\n", r":3: Z: expected a finite number, got 'nan'"),
    "short row": ("t,X,Z\n0,0,0\n\n1,0\n", r":4: expected 3 fields \(t, X, Z\), got 2"),
    "empty file": ("", r":1: missing header"),
}


@pytest.mark.parametrize("case", BAD_CSV)
def test_csv_problems_name_file_line_and_field(tmp_path, case):
    text, message = BAD_CSV[case]
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match="^" + str(path).replace("\\", "\\\\") + message) as info:
        from_csv(path)
    assert info.value.exit_code == 2


def test_csv_missing_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read waypoints"):
        from_csv(tmp_path / "nope.csv")


# --- Interface and validation

@pytest.mark.parametrize("trajectory", [random_waypoints(0), MOVE], ids=["waypoints", "rest_to_rest"])
def test_shapes_follow_t_and_order_is_bounded(trajectory):
    assert trajectory.flat(0.5, 4).shape == (2, 5)
    assert trajectory.flat(np.zeros(7), 0).shape == (7, 2, 1)
    assert trajectory.flat(np.zeros((3, 4)), 5).shape == (3, 4, 2, 6)
    with pytest.raises(ValueError, match="order"):
        trajectory.flat(0.0, 8)


@pytest.mark.parametrize("points, times, message", [
    ([(0, 0)], [0.0], r"points: expected shape \(k, 2\) with k >= 2"),
    ([0, 1, 2], [0, 1, 2], r"points: expected shape \(k, 2\)"),
    ([(0, 0), (1, math.inf)], [0, 1], r"points\[1\]: expected finite numbers"),
    ([(0, 0), (1, 1)], [0, 1, 2], r"times: expected shape \(2,\), one per point"),
    ([(0, 0), (1, 1), (2, 2)], [0, 1, 1], r"times\[2\]: times must increase strictly \(1.0 after 1.0\)"),
    ([(0, 0), (1, 1)], [0, math.nan], r"times\[1\]: expected a finite number"),
])
def test_bad_fields_are_refused_by_name_and_index(points, times, message):
    with pytest.raises(ValueError, match=message):
        MinimumSnap(points, times)


def test_frozen_hashable_and_read_only():
    a = MinimumSnap(np.array([[0, 0], [1, 2], [3, 1]]), np.array([0, 1, 2]))
    b = MinimumSnap([(0.0, 0.0), (1.0, 2.0), (3.0, 1.0)], (0.0, 1.0, 2.0))
    assert a == b and hash(a) == hash(b) and a.points == ((0.0, 0.0), (1.0, 2.0), (3.0, 1.0))
    with pytest.raises(AttributeError):
        a.times = (0.0, 1.0, 3.0)
    with pytest.raises(ValueError):
        a.coefficients[0, 0, 0] = 1.0
    assert hash(MOVE) == hash(RestToRest((1, -2), (4, 2), 2.5, 0.5))
