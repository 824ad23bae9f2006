"""A log written by planquad 0.7.0's MPC (OSQP on the condensed QP, its stage data in chunks of 32
control steps) verifies bit for bit under 0.8.0, which solves the MPC by DAQP on the rotor
thrusts (planquad.version.BEFORE_MPC_FAST; tests/data/releases/README.md); `controller.solver:
osqp` flies 0.7.0's bits today, and the default (daqp) the same plan to the solvers' tolerance."""

import numpy as np
import pytest
from conftest import RELEASES, written_with_4_1_0

from planquad.cli import main
from planquad.errors import ScenarioError
from planquad.logs.reader import read_log
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle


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


@written_with_4_1_0
def test_a_0_7_0_run_that_missed_a_warning_verifies_as_it_stopped(tmp_path, capsys, monkeypatch):
    """v070_warning.mcap: 0.7.0 read MuJoCo's warnings by their lastinfo, missed the gust's BADQACC
    at DOF 0 and stopped the run on the position bound (BEFORE_WARNING_COUNT). Its log verifies
    (reason and step re-derived with 0.7.0's reading); read by the count, its reason would not be
    reproduced; the same scenario flown today stops at the same step on the warning, and verifies."""
    from planquad.scenario import loader

    old = read_log(RELEASES / "v070_warning.mcap")
    assert old.summary["outcome"] == "diverged" and len(old.steps) == 21
    assert old.summary["reason"].startswith("position error 1e+294 m at t = 0.0210 s")
    assert main(["replay", str(RELEASES / "v070_warning.mcap"), "--verify"]) == 0
    out, err = capsys.readouterr()
    assert "all 21 logged steps reproduced bit for bit" in out and "as planquad 0.7.0 wrote it" in out, err
    with monkeypatch.context() as patched:      # without the gate: 0.8.0's reading for a 0.7.0 log
        patched.setattr(loader, "BEFORE_WARNING_COUNT", ())
        assert main(["replay", str(RELEASES / "v070_warning.mcap"), "--verify"]) == 1
        assert "summary.reason" in capsys.readouterr().err
    log = tmp_path / "now.mcap"
    assert main(["run", str(RELEASES / "v070_warning.yaml"), "--force", "--log", str(log)]) == 1
    new = read_log(log)
    assert new.summary["reason"].startswith("MuJoCo warning: mjWARN_BADQACC in the step before t = 0.0210 s")
    np.testing.assert_array_equal(new.steps.x.view(np.int64), old.steps.x.view(np.int64))
    capsys.readouterr()
    assert main(["replay", str(log), "--verify"]) == 0, capsys.readouterr().err
