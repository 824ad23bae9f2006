"""`planquad check --retime` says when it chose the time-varying re-timing for a plant that is not
the model its margin is kept on: with Case B's model error that re-timing of the aggressive
figure-eight diverges on 0-0.6 N rotors where the uniform one flies (docs/trajectories.md,
"Re-timing"), and the command wrote it without a word."""

from conftest import REPO, planquad
from planquad.cli.text import retime_advice
from planquad import load_scenario


def test_the_varying_retiming_of_a_mismatched_plant_points_to_uniform():
    mismatched = load_scenario(REPO / "scenarios" / "figure_eight_aggressive.yaml")
    advice = retime_advice(mismatched, "varying")
    assert advice.startswith("  note: the margin is the nominal model's") and "--retime uniform" in advice
    assert "mass 0.5 against 1" in advice and "inertia 1.7 against 1" in advice
    assert retime_advice(mismatched, "uniform") is None
    exact = mismatched.with_overrides({"model.mass": 0.5, "model.gravity": 1.05, "model.inertia": 1.7,
                                       "model.arm": 1.01})
    assert retime_advice(exact, "varying") is None


def test_check_prints_it():
    result = planquad("check", "scenarios/figure_eight_aggressive.yaml", "--set", "plant.actuator.thrust_max=0.6",
                      "--retime")
    assert result.returncode == 0, result.stderr
    assert "  varying: 1.9253x" in result.stdout and "--retime uniform (or a larger --margin)" in result.stdout
