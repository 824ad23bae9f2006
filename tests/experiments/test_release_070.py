"""A log written by planquad 0.7.0's MPC (OSQP on the condensed QP, its stage data in chunks of 32
control steps) verifies bit for bit under 0.8.0, which solves the MPC by DAQP on the rotor
thrusts (planquad.version.BEFORE_MPC_FAST; tests/data/releases/README.md); `controller.solver:
osqp` flies 0.7.0's bits today, and the default (daqp) the same plan to the solvers' tolerance."""

import numpy as np
import pytest

from conftest import REPO
from planquad.cli import main
from planquad.errors import ScenarioError
from planquad.logs.reader import read_log
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

RELEASES = REPO / "tests" / "data" / "releases"
written_with_4_1_0 = pytest.mark.skipif(__import__("mujoco").__version__ != "4.1.0",
                                        reason="written with MuJoCo 4.1.0, whose MJB another MuJoCo does not compile")


@written_with_4_1_0
def test_a_0_7_0_mpc_log_verifies_with_osqp(capsys):
    code = main(["replay", str(RELEASES / "v070_mpc.mcap"), "--verify"])
    out, err = capsys.readouterr()
    assert code == 0 and "all 400 logged steps reproduced bit for bit" in out \
        and "as planquad 0.7.0 wrote it" in out, err


@written_with_4_1_0
def test_solver_osqp_flies_0_7_0s_bits_and_daqp_the_same_plan(tmp_path, capsys):
    """The same scenario now: with solver: osqp every rotor command has 0.7.0's bits; with the
    default DAQP (an exact active set where OSQP stops at eps 1e-6) they move by under 1e-6 N
    (measured 2.1e-8 N), the summary saying which solver flew."""
    old = read_log(RELEASES / "v070_mpc.mcap")
    runs = {}
    for solver in ("osqp", "daqp"):
        log = tmp_path / f"{solver}.mcap"
        assert main(["run", str(RELEASES / "v070_mpc.yaml"), "--force", "--log", str(log),
                     "--set", f"controller.solver={solver}"]) == 0
        runs[solver] = read_log(log)
    capsys.readouterr()
    assert old.summary["mpc"].get("solver") is None
    assert runs["osqp"].summary["mpc"]["solver"] == "osqp" and runs["daqp"].summary["mpc"]["solver"] == "daqp"
    np.testing.assert_array_equal(runs["osqp"].steps.thrust_cmd.view(np.int64), old.steps.thrust_cmd.view(np.int64))
    np.testing.assert_array_equal(runs["osqp"].steps.x.view(np.int64), old.steps.x.view(np.int64))
    moved = np.abs(runs["daqp"].steps.thrust_cmd - old.steps.thrust_cmd).max()
    assert 0 < moved < 1e-6, moved
    assert runs["daqp"].summary["mpc"]["settings"]["iter_limit"] == 1000


def test_a_0_7_0_log_cannot_name_a_solver():
    text = ("duration: 1.0\ntrajectory: {type: hover}\n"
            "controller: {feedback: mpc, rate: 100, solver: daqp}\n")
    with pytest.raises(ScenarioError) as error:
        parse_scenario(text, source="s.yaml", defaults=default_vehicle(), writer="0.7.0")
    message = str(error.value)
    assert "controller.solver" in message and "0.8.0" in message and "\n" not in message
    assert parse_scenario(text, source="s.yaml", defaults=default_vehicle()).controller.mpc.solver == "daqp"
