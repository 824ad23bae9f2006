"""A run that diverges on MuJoCo warnings verifies: its reason names the warnings its sample had
raised by the end of the engine's block (the sample is stepped to the block's end), and verify
re-simulated only to the step after the log's last, so its reason named fewer ('MuJoCo warning:
mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC' logged, 'mjWARN_BADQVEL, mjWARN_BADQACC' re-derived):
`planquad run`'s own log was 'not reproduced'. Verify now re-simulates to the end of that block."""

import pytest

from conftest import planquad, verify_here
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle

SCENARIO = """\
name: d
duration: 3.0
plant: {{inertia: 1e-6}}
controller: {{feedback: lqr, sampling: {sampling}, Q: [1e6, 1e6, 1e6, 1e6, 1e6, 1e6], R: [1e-6, 1e-6]}}
abort: {{position_error: 1e300}}
"""


@pytest.mark.parametrize("sampling", ["step", "continuous"])
def test_a_run_that_diverged_on_mujoco_warnings_verifies(tmp_path, capsys, sampling):
    (tmp_path / "d.yaml").write_text(SCENARIO.format(sampling=sampling))
    log = tmp_path / "d.mcap"
    result = planquad("run", tmp_path / "d.yaml", "--log", log, "--force")
    assert result.returncode == 1 and "run diverged: MuJoCo warning" in result.stderr, result.stderr
    code, out, err = verify_here(log, capsys)
    assert code == 0 and "verified" in out, err


def test_the_block_ends_are_the_engines():
    from planquad.experiments.replay import _block_end

    text = ("name: b\nduration: 5.0\ndisturbances:\n  - {type: rotor_loss, rotor: 1, at: 2.5, fraction: 0.1}\n")
    scenario = parse_scenario(text, source="b.yaml", defaults=default_vehicle())
    assert [_block_end(scenario, k) for k in (0, 1999, 2000, 2499, 2500, 4499, 4500, 4999, 10**9)] == \
        [2000, 2000, 2500, 2500, 4500, 4500, 5000, 5000, 5000]
