"""Logs written by planquad 0.6.0 verify bit for bit under 0.7.0, whose EKF solves for its gain and
NEES by a fixed-order LDLᵀ (planquad.version.BEFORE_FIXED_SOLVE; tests/data/releases/README.md):
the log's writer keeps numpy's LAPACK solve, and a new run of the same scenario moves the
filter's figures by rounding only."""

import numpy as np
from conftest import RELEASES, written_with_4_1_0

from planquad.avionics.estimator import EstimatorOptions
from planquad.cli import main
from planquad.logs.reader import read_log
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle


@written_with_4_1_0
def test_a_0_6_0_flight_computer_log_verifies_as_0_6_0_wrote_it(capsys):
    code = main(["replay", str(RELEASES / "v060_flight_computer.mcap"), "--verify"])
    out, err = capsys.readouterr()
    assert code == 0 and "all 250 logged steps reproduced bit for bit" in out \
        and "as planquad 0.6.0 wrote it" in out, err


def test_the_writer_chooses_the_solve():
    """numpy's solve for the logs of 0.6.0 and earlier (0.5.0's scenario is its own, in
    process_noise), the fixed one for 0.7.0's and for a new scenario."""
    for name, writer, numpy_solve in (("v050_flight_computer", "0.5.0", True), ("v060_flight_computer", "0.6.0", True),
                                      ("v060_flight_computer", "0.7.0", False), ("v060_flight_computer", None, False)):
        text = (RELEASES / f"{name}.yaml").read_text()
        scenario = parse_scenario(text, source=f"{name}.yaml", defaults=default_vehicle(), writer=writer)
        assert scenario.estimator.numpy_solve is numpy_solve, writer
    assert EstimatorOptions().numpy_solve is False


@written_with_4_1_0
def test_the_same_scenario_now_moves_the_filter_by_rounding_only(tmp_path, capsys):
    """Measured over the 250 steps, each signal's largest change over its largest size: the NEES
    2.3e-15, the variances ≤ 1.2e-15, ρ_F 5.0e-16, ρ_M 8.6e-16, the gyro bias 3.1e-15, the
    plant's state 1.4e-17; bits move in every estimate (the writer's gate is what verifies)."""
    log = tmp_path / "now.mcap"
    assert main(["run", str(RELEASES / "v060_flight_computer.yaml"), "--log", str(log)]) == 0
    capsys.readouterr()
    old, new = read_log(RELEASES / "v060_flight_computer.mcap"), read_log(log)
    moved = 0
    for name in old.signal_names:
        a, b = old.signal(name), new.signal(name)
        moved += int((a != b).sum())
        assert np.abs(a - b).max() <= 1e-14 * np.abs(a).max(), name       # of the signal's size
    assert moved > 0
    assert np.abs(old.steps.x - new.steps.x).max() <= 1e-14 * np.abs(old.steps.x).max()
