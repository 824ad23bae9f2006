"""Logs written by planquad 0.5.0 verify bit for bit under 0.6.0, whose white_force and EKF mean
something else (planquad.version.BEFORE_HELD_NOISE; tests/data/releases/README.md): the old
behaviour is gated on the log's writer, and a new run of the same scenario differs (the white
force) or is refused with the fix (the EKF's process_noise, renamed). Likewise a 0.6.0 MPC log
under 0.7.0, whose terminal cost is solved otherwise (planquad.version.BEFORE_MPC_DOUBLING)."""

import pytest

from conftest import RELEASES, written_with_4_1_0
from planquad.cli import main
from planquad.errors import ScenarioError
from planquad.logs.reader import read_log
from planquad.scenario.loader import load_scenario
from planquad.sim.plant import default_vehicle



@written_with_4_1_0
@pytest.mark.parametrize("name", ["v050_white_force", "v050_flight_computer"])
def test_a_0_5_0_log_verifies_as_0_5_0_wrote_it(name, capsys):
    code = main(["replay", str(RELEASES / f"{name}.mcap"), "--verify"])
    out, err = capsys.readouterr()
    assert code == 0 and "all 250 logged steps reproduced bit for bit" in out \
        and "as planquad 0.5.0 wrote it" in out, err


def test_the_same_white_force_scenario_flies_differently_now(tmp_path, capsys):
    """The held force: step 0's last stage took draw 1 then, draw 0 now: the states part at step 1."""
    log = tmp_path / "now.mcap"
    assert main(["run", str(RELEASES / "v050_white_force.yaml"), "--log", str(log)]) == 0
    capsys.readouterr()
    old, new = read_log(RELEASES / "v050_white_force.mcap").steps, read_log(log).steps
    assert (old.x[0] == new.x[0]).all() and (old.x[1] != new.x[1]).any()


def test_the_old_process_noise_is_refused_with_its_density():
    with pytest.raises(ScenarioError) as error:
        load_scenario(RELEASES / "v050_flight_computer.yaml", defaults=default_vehicle())
    message = str(error.value)
    assert "\n" not in message and "estimator.process_noise: renamed in planquad 0.6.0: give " \
        "process_noise_density: [0.009, 0.009, 0.009]" in message, message


@written_with_4_1_0
def test_a_0_6_0_mpc_log_verifies_with_its_scipy_terminal_cost(capsys):
    """0.6.0 solved the MPC's terminal DARE by scipy stage by stage; 0.7.0 by doubling
    (planquad.version.BEFORE_MPC_DOUBLING): the old log re-simulates with the old solver."""
    code = main(["replay", str(RELEASES / "v060_mpc.mcap"), "--verify"])
    out, err = capsys.readouterr()
    assert code == 0 and "all 250 logged steps reproduced bit for bit" in out \
        and "as planquad 0.6.0 wrote it" in out, err


def test_the_same_mpc_scenario_flies_with_the_doubling_terminal_cost_now(tmp_path, capsys):
    """0.7.0's MPC: the doubling terminal cost (P_N to ~1e-13 relative) and the QP condensed onto
    the commands (planquad.version.BEFORE_MPC_CONDENSED), the same minimiser to OSQP's tolerance
    (eps 1e-6 on the residuals; tests/controllers/test_mpc.py holds both to cvxpy's to 1e-4 N):
    same first state, commands moved by 3.5e-6 N at most (measured)."""
    log = tmp_path / "now.mcap"
    assert main(["run", str(RELEASES / "v060_mpc.yaml"), "--force", "--log", str(log)]) == 0
    capsys.readouterr()
    old, new = read_log(RELEASES / "v060_mpc.mcap"), read_log(log)
    assert old.summary["mpc"].get("terminal") is None and new.summary["mpc"]["terminal"] == "doubling"
    assert old.summary["mpc"].get("formulation") is None and new.summary["mpc"]["formulation"] == "condensed"
    assert (old.steps.x[0] == new.steps.x[0]).all() and (old.steps.thrust_cmd != new.steps.thrust_cmd).any()
    assert abs(old.steps.thrust_cmd - new.steps.thrust_cmd).max() < 1e-4
