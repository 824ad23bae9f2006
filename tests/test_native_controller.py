"""A user's controller at native speed, as a researcher uses it (issue 23, item 4; docs/api.md).

examples/cascaded_native.py flies, logs its signals, is identified in the log by its
factory and parameters, replays bit for bit (only with consent to import its module),
runs from a scenario file and the CLI, and sweeps; every number is the plain-numpy
examples/cascaded.py's, bit for bit (its kernel does the same operations in the same order).
"""

import numpy as np
import pytest
from conftest import REPO
from conftest import planquad as planquad_command

import planquad
from examples.cascaded import Cascaded
from examples.cascaded_native import CascadedNative

pytest.importorskip("numba")

CASE_B = REPO / "scenarios" / "case_b.yaml"


@pytest.fixture(scope="module")
def short_b():
    return planquad.load_scenario(CASE_B).replace(duration=2.0)


def test_it_flies_natively_logs_and_replays_bit_for_bit(short_b, tmp_path):
    result = planquad.fly(short_b, CascadedNative(short_b, kp=5.0), log=tmp_path / "n.mcap")
    assert result.summary.outcome == "completed" and result.summary.law == "native"
    who = result.summary.controller
    assert who["factory"] == "examples.cascaded_native:CascadedNative" and who["params"]["kp"] == 5.0
    assert who["compiled"] == "numba" and len(who["source_sha256"]) == 64
    plain = planquad.fly(short_b, Cascaded(short_b, kp=5.0))
    assert plain.summary.law == "python"
    np.testing.assert_array_equal(result.steps.x, plain.steps.x)         # the numpy law's bits
    np.testing.assert_array_equal(result.signal("theta_desired"), plain.signal("theta_desired"))
    log = planquad.read_log(tmp_path / "n.mcap")
    assert log.signal_names == ("theta_desired", "thrust_total")
    np.testing.assert_array_equal(log.signal("thrust_total"), result.signal("thrust_total"))
    with pytest.raises(planquad.UntrustedCode, match="module 'examples.cascaded_native'"):
        planquad.replay(tmp_path / "n.mcap")           # the log names the module: consent first
    report = planquad.replay(tmp_path / "n.mcap", trust="examples.cascaded_native")
    assert report.verified is True, report.message


def test_a_scenario_file_names_it_and_the_cli_runs_and_verifies_it(tmp_path):
    scenario = tmp_path / "n.yaml"
    scenario.write_text("duration: 1.0\nplant: {mass: 0.5}\n"
                        "controller: {type: python, factory: 'examples.cascaded_native:make', "
                        "params: {kd: 3.5}}\n")
    refused = planquad_command("run", scenario, "--log", tmp_path / "n.mcap")
    assert refused.returncode == 2 and "names code" in refused.stderr
    done = planquad_command("run", scenario, "--log", tmp_path / "n.mcap", "--trust", "examples.cascaded_native")
    assert done.returncode == 0, done.stderr
    assert "feedback python, compiled by numba)" in done.stdout       # the header says which code flew
    log = planquad.read_log(tmp_path / "n.mcap")
    assert log.summary["law"] == "native" and log.summary["controller"]["params"] == {
        "kp": 4.0, "kd": 3.5, "k_theta": 60.0, "k_omega": 14.0}
    verified = planquad_command("replay", tmp_path / "n.mcap", "--verify", "--trust", "examples.cascaded_native")
    assert verified.returncode == 0, verified.stdout + verified.stderr


def test_a_sweep_of_it_is_the_numpy_controllers_sweep_bit_for_bit(short_b):
    spec = {"samples": 8, "seed": 3, "vary": {"plant.mass": {"uniform": [0.3, 1.2]},
                                              "plant.inertia": {"normal": [1.7, 0.2]}}}
    native = planquad.sweep(short_b, spec, controller=CascadedNative(short_b)).columns
    plain = planquad.sweep(short_b, spec, controller=Cascaded(short_b)).columns
    assert (native["status"] == "ok").all()
    for name in ("rms_position_error", "max_position_error", "rms_X", "rms_Z", "rms_theta", "max_abs_theta",
                 "saturated_steps", "peak_thrust", "steps"):
        np.testing.assert_array_equal(native[name], plain[name], err_msg=name)


def test_its_log_replayed_where_numba_is_missing_is_one_line_exit_3(short_b, tmp_path, monkeypatch, capsys):
    """Verify needs the kernel compiled; without numba that is not possible here: one line."""
    from planquad.cli import main
    from planquad.controllers import compiled

    planquad.fly(short_b.replace(duration=0.2), CascadedNative(short_b), log=tmp_path / "n.mcap")
    monkeypatch.setattr(compiled, "numba_available", lambda: False)
    code = main(["replay", str(tmp_path / "n.mcap"), "--verify", "--trust", "examples.cascaded_native"])
    told = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and len(told) == 1, told
    assert "numba is not installed" in told[0] and "not possible on this machine" in told[0]


def test_a_python_controllers_log_claiming_the_native_law_is_not_reproduced(short_b, tmp_path):
    """Only a law with a native twin can have flown natively: a Python controller's log whose
    summary says law 'native' is a forgery (exit 1), not 'not provable here' (exit 3)."""
    import json

    from log_records import rebuilt, records

    from examples.lqi import LQI

    planquad.fly(short_b.replace(duration=0.2), LQI(short_b), log=tmp_path / "py.mcap")
    log = records((tmp_path / "py.mcap").read_bytes())
    for message in log.messages:
        if message[0] == "/planquad/summary":
            summary = json.loads(message[3])
            assert summary["law"] == "python"
            message[3] = json.dumps({**summary, "law": "native"}).encode()
    (tmp_path / "forged.mcap").write_bytes(rebuilt(log))
    report = planquad.replay(tmp_path / "forged.mcap", trust="examples.lqi")
    assert report.verified is False
    assert ("not reproduced: summary.law: logged 'native', re-derived 'python' ('PythonLaw(examples.lqi:LQI)' "
            "has no native twin on any machine" in report.message)
