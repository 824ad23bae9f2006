"""The pre-flight check on a coarse grid (issue 25, item 3): the same report as every grid point.

planquad.reference.coarse_check evaluates a coarse grid and proves the points between from a
bound on each checked quantity's rate, refining only where a bound or an extreme can be
reached. Against feasibility's full-grid evaluation, kept as the reference: the first violation
(time, field, value) and every extreme (value and time) equal bit for bit, on references of
every shape with random parameters, flyable and not.
"""

import math

import numpy as np
import pytest

from planquad.reference import coarse_check, feasibility
from planquad.reference.shapes import Circle, FigureEight, Hover
from planquad.reference.waypoints import MinimumSnap, RestToRest
from planquad.vehicle.params import Actuator, Vehicle

NOMINAL = Vehicle(mass=1.0, gravity=1.0, inertia=1.0, arm=1.0)
DRAWS = 12          # references per shape


def full_grid(monkeypatch, trajectory, vehicle, **kw):
    with monkeypatch.context() as m:
        m.setattr(feasibility, "node_stride", lambda *a: None)
        return feasibility.check(trajectory, vehicle, **kw)


def assert_same_violation(coarse, full, label):
    if full.violation is None:
        assert coarse.violation is None, (label, coarse.violation)
    else:
        assert coarse.violation is not None, (label, full.violation)
        for field in ("time", "what", "singular"):
            assert getattr(coarse.violation, field) == getattr(full.violation, field), (label, field)
        assert np.float64(coarse.violation.value).view(np.int64) == \
            np.float64(full.violation.value).view(np.int64), label
        assert coarse.violation.message() == full.violation.message(), label


def assert_same_report(coarse, full, label):
    assert coarse.evaluated is not None and full.evaluated is not None, label
    assert_same_violation(coarse, full, label)
    for c, f in zip(coarse.extremes, full.extremes, strict=True):
        got = np.array([c.low, c.t_low, c.high, c.t_high]).view(np.int64)
        want = np.array([f.low, f.t_low, f.high, f.t_high]).view(np.int64)
        assert (got == want).all(), (label, c, f)


def references(rng):
    """(label, trajectory, duration) of every shape, some flyable, some not (free fall, negative
    thrust: fast or large moves for the nominal g = 1)."""
    for k in range(DRAWS):
        period = rng.uniform(3.0, 40.0)
        yield (f"circle {k}", Circle(radius=rng.uniform(0.1, 4.0) ** 1.5, period=period * rng.choice([-1, 1]),
                                     center=tuple(rng.normal(size=2)), phase=rng.uniform(-math.pi, math.pi)),
               rng.uniform(0.3, 1.9) * period)
        period = rng.uniform(3.0, 40.0)
        yield (f"figure-eight {k}", FigureEight(width=rng.uniform(0.1, 6.0), height=rng.uniform(0.1, 4.0),
                                                period=period, center=tuple(rng.normal(size=2))),
               rng.uniform(0.3, 1.9) * period)
        points = np.cumsum(rng.normal(scale=rng.uniform(0.3, 3.0), size=(int(rng.integers(2, 7)), 2)), axis=0)
        times = np.concatenate([[rng.uniform(0, 2)], rng.uniform(1.0, 8.0, size=len(points) - 1)]).cumsum()
        yield (f"waypoints {k}", MinimumSnap(tuple(map(tuple, points)), tuple(times)), times[-1] + rng.uniform(0, 3))
        duration = rng.uniform(2.0, 15.0)
        yield (f"rest-to-rest {k}", RestToRest(tuple(rng.normal(size=2)), tuple(rng.normal(scale=3.0, size=2)),
                                               duration, t0=rng.uniform(0, 2)), duration + rng.uniform(0, 4))
    yield "hover", Hover((0.3, -2.0)), 7.0


@pytest.mark.parametrize("seed", [0, 1])
def test_the_coarse_check_gives_the_report_of_every_grid_point(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    violations, coarse_runs = 0, 0
    for label, trajectory, duration in references(rng):
        vehicle = Vehicle(mass=rng.uniform(0.3, 3.0), gravity=rng.uniform(0.5, 10.0),
                          inertia=rng.uniform(0.05, 3.0), arm=rng.uniform(0.1, 1.5))
        timestep = float(rng.choice([5e-4, 1e-3, 2e-3]))
        kw = {"duration": duration, "timestep": timestep}
        full = full_grid(monkeypatch, trajectory, vehicle, **kw)
        report = feasibility.check(trajectory, vehicle, **kw)
        assert_same_report(report, full, label)
        # `planquad run`'s pre-flight: refined for the bounds alone, the same first violation.
        assert_same_violation(feasibility.check(trajectory, vehicle, **kw, verdict_only=True), full, label)
        if report.evaluated < full.evaluated:
            coarse_runs += 1
        violations += report.violation is not None
        # Rotor limits between the full grid's extremes: a limit crossed somewhere.
        f1 = full.extremes[0]
        if math.isfinite(f1.low) and f1.high > f1.low:
            for limits in ((0.0, f1.low + rng.uniform(0.2, 0.99) * (f1.high - f1.low)),
                           (f1.low + rng.uniform(0.01, 0.9) * (f1.high - f1.low), f1.high * 2 + 1)):
                if limits[0] >= 0 and limits[1] > limits[0]:
                    kw["actuator"] = Actuator(thrust_min=limits[0], thrust_max=limits[1])
                    limited = feasibility.check(trajectory, vehicle, **kw)
                    expected = full_grid(monkeypatch, trajectory, vehicle, **kw)
                    assert_same_report(limited, expected, f"{label} {limits}")
                    assert_same_violation(feasibility.check(trajectory, vehicle, **kw, verdict_only=True),
                                          expected, f"{label} {limits}")
                    violations += limited.violation is not None
    print(f"{violations} violations; {coarse_runs} of {4 * DRAWS + 1} on the coarse grid")
    assert violations >= 20 and coarse_runs >= 30     # both kinds exercised, mostly on the coarse grid


def test_a_limit_grazed_between_nodes_is_found_at_its_grid_time(monkeypatch):
    # thrust_max a hair under the full grid's largest rotor thrust, which falls between nodes:
    # only the refinement can see it.
    circle, kw = Circle(radius=1.0, period=12.566370614359172), {"duration": 10.0, "timestep": 1e-3}
    full = full_grid(monkeypatch, circle, NOMINAL, **kw)
    high = max(full.extremes[0].high, full.extremes[1].high)
    kw["actuator"] = Actuator(thrust_max=high * (1 - 1e-15))
    report = feasibility.check(circle, NOMINAL, **kw)
    expected = full_grid(monkeypatch, circle, NOMINAL, **kw)
    assert not report.flyable and "above thrust_max" in report.violation.what
    assert_same_report(report, expected, "grazed")
    t_high = full.extremes[0].t_high if full.extremes[0].high == high else full.extremes[1].t_high
    assert round(report.violation.time / 5e-4) % coarse_check.STRIDE != 0 or report.violation.time == t_high


def test_the_coarse_check_evaluates_a_fraction_of_the_grid():
    kw = {"duration": 20.0, "timestep": 1e-3}
    report = feasibility.check(Circle(radius=1.0, period=12.566370614359172), NOMINAL, **kw)
    verdict = feasibility.check(Circle(radius=1.0, period=12.566370614359172), NOMINAL, **kw,
                                verdict_only=True)
    n = 40_001
    # The extremes' gaps get nodes around each predicted extreme (1,577 points; 2,772 with
    # every flagged gap split 16 ways).
    assert report.flyable and report.evaluated < n / 20
    assert verdict.flyable and verdict.evaluated < report.evaluated      # no extremes refined


def test_references_without_a_time_scale_and_the_drag_aware_check_use_every_grid_point():
    class Plain:           # a user's reference: no time_scale()
        smoothness = math.inf

        def flat(self, t, order=4):
            return Circle().flat(t, order)

    assert coarse_check.node_stride(Plain(), None, 5e-4) is None
    assert coarse_check.node_stride(Circle(), object(), 5e-4) is None        # an inversion given
    assert coarse_check.node_stride(Circle(period=0.05), None, 5e-4) is None  # nodes too close to gain
    assert coarse_check.node_stride(Hover(), None, 5e-4) == coarse_check.STRIDE
    report = feasibility.check(Plain(), NOMINAL, duration=2.0, timestep=1e-3)
    assert report.evaluated == 4001


def test_a_non_finite_reference_falls_back_to_every_grid_point(monkeypatch):
    # A period so short that its derivatives overflow: the nodes are not finite.
    circle = Circle(radius=1.0, period=1e-100)
    monkeypatch.setattr(coarse_check, "node_stride", lambda *a: 8)
    monkeypatch.setattr(feasibility, "node_stride", lambda *a: 8)
    with np.errstate(all="ignore"):
        report = feasibility.check(circle, NOMINAL, duration=1.0, timestep=1e-3)
    assert not report.flyable and report.evaluated == 2001


def test_each_shape_says_its_time_scale():
    # The time over which each reference changes: one radian of its fastest sinusoid, a
    # polynomial piece's duration over its degree; the coarse grid puts >= 10 nodes in it.
    assert Circle(period=-6.0).time_scale() == pytest.approx(6.0 / (2 * math.pi))
    assert FigureEight(period=6.0).time_scale() == pytest.approx(6.0 / (4 * math.pi))
    assert MinimumSnap(((0, 0), (1, 1), (2, 0)), (0.0, 3.0, 4.5)).time_scale() == pytest.approx(1.5 / 9)
    assert RestToRest((0, 0), (1, 1), 5.5).time_scale() == pytest.approx(0.5)
    assert math.isinf(Hover().time_scale())
    dt = 5e-4
    assert coarse_check.node_stride(Circle(period=6.0), None, dt) == coarse_check.STRIDE
    assert coarse_check.node_stride(MinimumSnap(((0, 0), (1, 1), (2, 0)), (0.0, 3.0, 4.5)), None, dt) == \
        int(1.5 / 9 / (coarse_check.SCALE_POINTS * dt))


def test_a_reference_near_a_bound_everywhere_costs_no_more_than_the_full_grid(monkeypatch):
    """thrust_min 1e-9 below a slow rest-to-rest's thrust for all of its 200 s: the bands touched the
    bound in every gap and the refinement evaluated 365,618 of the 400,001 points in 5.6x the full
    grid's time (2000 s: 21 s against 4 s; the step limit's 1e8 steps, ~15 min). Past MAX_SHARE of
    the grid it hands over to the full grid: the same report."""
    import time

    trajectory = RestToRest((0.0, 0.0), (0.0, 1e-3), 200.0)
    kw = {"duration": 200.0, "timestep": 1e-3,
          "actuator": Actuator(thrust_min=0.5 * (1 - 1e-9), thrust_max=0.5 * (1 + 1e-9))}
    started = time.perf_counter()
    expected = full_grid(monkeypatch, trajectory, NOMINAL, **kw)
    full_time = time.perf_counter() - started
    started = time.perf_counter()
    report = feasibility.check(trajectory, NOMINAL, **kw)
    coarse_time = time.perf_counter() - started
    assert_same_report(report, expected, "near a bound everywhere")
    assert coarse_time < 2.5 * full_time, (coarse_time, full_time)


def test_the_tangent_bound_is_the_largest_of_the_smaller_taylor_parabola():
    # q over [0, h] with |q''| <= bound (a cubic: q'' = c0 + c1 s): the closed form (the gap's ends
    # and the parabolas' crossing) equals a dense evaluation of max_s min(P_a(s), P_b(s)), the two
    # ends' Taylor parabolas of curvature `bound`, and bounds q.
    rng = np.random.default_rng(3)
    m = 2000
    qa, ra = rng.normal(size=(2, m))
    bound, h = rng.uniform(0.0, 3.0, size=m), rng.uniform(0.01, 2.0, size=m)
    c0 = rng.uniform(-1, 1, size=m) * bound / 2
    c1 = rng.uniform(-1, 1, size=m) * bound / 2 / h       # |c0 + c1 s| <= bound on [0, h]
    s = np.linspace(0.0, 1.0, 20001)[:, None] * h
    q = qa + ra * s + c0 * s * s / 2 + c1 * s ** 3 / 6
    qb, rb = q[-1], ra + c0 * h + c1 * h * h / 2
    got = coarse_check._tangent_bound(qa, qb, ra, rb, bound, h)
    dense = np.minimum(qa + ra * s + bound * s * s / 2, qb - rb * (h - s) + bound * (h - s) ** 2 / 2).max(axis=0)
    assert (got >= q.max(axis=0) - 1e-12).all()
    assert (got >= dense - 1e-12).all()
    # The dense grid misses a kinked peak by at most its spacing times the steeper slope.
    miss = (np.abs(ra) + np.abs(rb) + 2 * bound * h) * h / 20000
    assert (np.abs(got - dense) <= miss + 1e-12).all()
    assert (got < np.maximum(qa, qb) + bound * h * h / 8 + np.maximum(np.abs(ra), np.abs(rb)) * h / 2 + 1e-12).all()


def test_a_gap_whose_largest_value_is_at_its_end_is_bounded_there():
    """Regression: the tangent bound took the parabolas' crossing alone when it lay inside the gap,
    below the gap's end (a thrust falling through thrust_min: the verdict found it 11 grid points
    late in tests' seed 0, waypoints 3)."""
    qa, qb, ra, rb = -1.29299923, -1.27953408, 0.29815742, 0.28721936
    bound, h = 2 * 0.24964956, 0.046
    assert coarse_check._tangent_bound(qa, qb, ra, rb, bound, h) >= qb


def test_piecewise_references_say_where_their_pieces_join():
    course = MinimumSnap(((0, 0), (1, 1), (2, 0)), (0.5, 3.0, 4.5))
    assert course.joins().tolist() == [0.5, 3.0, 4.5]
    assert RestToRest((0, 0), (1, 1), 5.5, t0=1.0).joins().tolist() == [1.0, 6.5]


@pytest.mark.parametrize("name, most", [("case_b", 2_000), ("waypoint_course", 3_000)])
def test_the_shipped_scenarios_reports_are_the_full_grids_in_two_rounds(monkeypatch, name, most):
    """Case B and the waypoint course (its thrust rates' extremes right beside its first and last
    waypoint, where the course joins its rests): the full grid's report from 1,800 / 2,656 points
    in two rounds of evaluation (2,772 / 4,626 in three with 16-way splits)."""
    from conftest import REPO

    from planquad.experiments.run import check
    from planquad.scenario.loader import load_resolved

    scenario = load_resolved(REPO / "scenarios" / f"{name}.yaml")
    rounds = []
    real_add = coarse_check._Points.add
    monkeypatch.setattr(coarse_check._Points, "add", lambda self, index: rounds.append(real_add(self, index)))
    report = check(scenario)
    monkeypatch.setattr(coarse_check._Points, "add", real_add)
    expected = full_grid(monkeypatch, scenario.trajectory, scenario.model, duration=scenario.duration,
                         timestep=scenario.timestep, actuator=scenario.actuator)
    assert_same_report(report, expected, name)
    assert report.evaluated <= most and len(rounds) == 2, (report.evaluated, len(rounds))
