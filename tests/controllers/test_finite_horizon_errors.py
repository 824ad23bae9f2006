"""A finite-horizon design whose Riccati sweep overflows (Q = 1e20·I: e^{−Ω} of the Hamiltonian
leaves the floats) is a one-line DesignError: it printed numpy's RuntimeWarnings, then flew with
non-finite gains to a 'diverged' run at t = 0."""

import warnings

import pytest

from conftest import planquad
from planquad.errors import DesignError

TEXT = """\
duration: 0.2
trajectory: {type: figure_eight, width: 3.0, height: 1.0, period: 13.0}
controller: {gain: finite_horizon, Q: [%s], R: [1, 1]}
"""


@pytest.mark.parametrize("q", ["1e20", "1e300"])
def test_an_overflowing_sweep_is_one_line(tmp_path, q):
    (tmp_path / "s.yaml").write_text(TEXT % ", ".join([q] * 6))
    result = planquad("run", tmp_path / "s.yaml", "--log", tmp_path / "s.mcap")
    assert result.returncode == 1 and result.stderr.count("\n") == 1, result.stderr
    assert "finite-horizon LQR cannot be designed" in result.stderr and "Warning" not in result.stderr


def test_the_design_raises_before_any_warning():
    from planquad.experiments.assemble import law_for
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    scenario = parse_scenario(TEXT % ", ".join(["1e20"] * 6), source="s.yaml", defaults=default_vehicle())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DesignError, match=r"Riccati sweep backward .* at t = 0\.195 s"):
            law_for(scenario)
