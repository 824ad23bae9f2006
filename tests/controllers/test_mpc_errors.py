"""Hostile MPC weights and rates end in the design's one line, and nothing else: scipy's expm and
DARE overflowing on them printed numpy's RuntimeWarnings (with their source lines) before it."""

import warnings

import pytest

from conftest import planquad
from planquad.errors import DesignError

BASE = """\
duration: 0.2
trajectory: {type: figure_eight, width: 3.0, height: 1.0, period: 13.0}
controller: {feedback: mpc, rate: 100, Q: [%s], R: [%s]}
"""
HOSTILE = {
    "Q 1e100 (e^{CT} overflows)": ("1e100, 1, 1, 1, 1, 1", "1, 1"),
    "Q and R 1e300 (expm, then the DARE's cast)": (", ".join(["1e300"] * 6), "1e300, 1e300"),
    "Q 1e-200, R 1e200 (the DARE's cast)": (", ".join(["1e-200"] * 6), "1e200, 1e200"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_an_undesignable_mpc_is_one_line_on_the_terminal(tmp_path, case):
    (tmp_path / "s.yaml").write_text(BASE % HOSTILE[case])
    result = planquad("run", tmp_path / "s.yaml", "--log", tmp_path / "s.mcap")
    assert result.returncode == 1, result.stderr
    assert result.stderr.count("\n") == 1 and "Warning" not in result.stderr, result.stderr
    assert result.stderr.startswith("planquad: error: the discrete LQR cannot be designed"), result.stderr


def test_the_design_raises_design_error_with_warnings_as_errors():
    """In-process as well: no RuntimeWarning escapes before the DesignError (warnings as errors
    would have turned the first into the exception)."""
    from planquad.experiments.run import fly
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    scenario = parse_scenario(BASE % HOSTILE["Q 1e100 (e^{CT} overflows)"], source="s.yaml",
                              defaults=default_vehicle())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DesignError, match="discrete ARE has no stabilising solution"):
            fly(scenario)


@pytest.mark.parametrize("command", ["run", "check"])
def test_an_mpc_delay_beyond_its_predictor_is_refused_on_its_line(tmp_path, command):
    """controller.delay 0.5 s at 1000 Hz (500 periods, the predictor holds 100): the loader checked
    it for gain: discrete only, and the MPC's DiscreteGains raised ValueError: a traceback."""
    (tmp_path / "s.yaml").write_text("duration: 0.2\ncontroller: {feedback: mpc, rate: 1000, delay: 0.5}\n")
    result = planquad(command, tmp_path / "s.yaml", *(("--log", tmp_path / "s.mcap") if command == "run" else ()))
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert result.stderr.strip() == ("planquad: error: " + str(tmp_path / "s.yaml") + ":2: controller.delay: expected "
                                     "at most 100 control periods (0.1 s at 1000 Hz) for feedback: mpc, got 0.5 s"), \
        result.stderr
