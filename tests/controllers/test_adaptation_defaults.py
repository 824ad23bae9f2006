"""Adaptation that needs no tuning: `adaptation: true` on the issue's targets (bounds at the
figures measured by bench/bench_adaptation.py, with margin)."""

import numpy as np
import pytest

from conftest import REPO
from planquad.api import fly, sweep
from planquad.controllers.tracking import Adaptation
from planquad.scenario.loader import load_resolved
from planquad.vehicle.params import Vehicle

CASE_B_RMS = 1.0e-3          # m, the target (measured 6.4e-4)
FIGURE_EIGHT_PAPER = 0.2061  # m, the paper's law's max error there (measured with adaptation: 0.157)


def _last_half_rms(result) -> float:
    e = result.steps.x[:, [0, 2]] - result.steps.x_ref[:, [0, 2]]
    return float(np.sqrt(np.sum(e[len(e) // 2:] ** 2, axis=1).mean()))


def _adaptive(name: str, **overrides):
    return load_resolved(REPO / "scenarios" / f"{name}.yaml").with_overrides(
        {"controller.adaptation": True, **overrides})


def test_case_b_reaches_a_millimetre_at_the_defaults():
    result = fly(_adaptive("case_b"))
    assert result.outcome.status == "completed" and _last_half_rms(result) <= CASE_B_RMS


def test_the_aggressive_figure_eight_stays_bounded_and_beats_the_papers_law():
    result = fly(_adaptive("figure_eight_aggressive"))
    assert result.outcome.status == "completed"
    assert result.summary.error.max_position_error < FIGURE_EIGHT_PAPER


def test_a_crazyflie_with_model_error_adapts_in_si_units():
    """The rates are 1/s in the vehicle's own scales: the same defaults on a 30 g vehicle."""
    plain = fly(load_resolved(REPO / "scenarios" / "crazyflie.yaml").with_overrides(
        {"plant.mass": 0.036, "plant.inertia": 1.9e-5}))
    adapted = fly(_adaptive("crazyflie", **{"plant.mass": 0.036, "plant.inertia": 1.9e-5}))
    assert _last_half_rms(adapted) < 2e-3 < 0.1 < _last_half_rms(plain)


@pytest.mark.parametrize("name, samples", [("case_b_monte_carlo", 100), ("case_b_adaptive_sweep", None)])
def test_every_sample_tracks(name, samples):
    """The Monte Carlo's first 100 plants (the whole 1,000: bench/bench_adaptation.py) and the whole
    13 × 11 mass × inertia grid."""
    result = sweep(_adaptive(name, duration=10.0), samples=samples)
    assert result.summary()["success_rate"] == 1.0


def test_the_rates_are_unit_free():
    """For the unit vehicle with R = I the scaled rates are the rates; scaling lengths by c leaves
    every adaptation time constant unchanged (ρ̂ and σ̂ are ratios, δĝ scales with g)."""
    a = Adaptation()
    assert a.scaled_rates(Vehicle(mass=1, gravity=1, inertia=1, arm=1), (1.0, 1.0)) == a.rates
    c = 100.0
    unit = a.scaled_rates(Vehicle(mass=0.03, gravity=9.81, inertia=1.4e-5, arm=0.046), (3.0, 5.0))
    scaled = a.scaled_rates(Vehicle(mass=0.03, gravity=9.81 * c, inertia=1.4e-5 * c**2, arm=0.046 * c),
                            (3.0 / c**2, 5.0 / c**4))
    # ρ̂ and σ̂: u·s is a cost, R(m g)² and R(ℓ m g)² are costs: unchanged. δĝ̇ = γ P[3, :] e: P e
    # scales as 1/c and δĝ (an acceleration) as c, so its rate constant takes c².
    np.testing.assert_allclose(scaled, [unit[0], unit[1] * c**2, unit[2]], rtol=1e-12)
