"""What the user33 new-user pass met: output that said less than it should."""

import planquad
from planquad.cli.text import describe
from planquad.logs.reader import read_log

MPC_AT_ITS_LIMIT = """\
duration: 0.5
trajectory: {type: hover, position: [0, 1]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.0025, arm: 0.1}
plant: {mass: 0.6, actuator: {thrust_min: 0.0, thrust_max: 3.0}}
controller: {feedback: mpc, rate: 100, horizon: 5}
"""


def test_replay_says_why_an_mpc_log_counts_no_saturated_step(tmp_path):
    """`run` explained an MPC run's `steps with a saturated rotor: 0`; `replay` of its log printed
    the bare 0 (a 0.6 kg plant on 3 N rotors, which the MPC holds at its limit)."""
    (tmp_path / "s.yaml").write_text(MPC_AT_ITS_LIMIT)
    path = tmp_path / "mpc.mcap"
    planquad.fly(planquad.load_scenario(tmp_path / "s.yaml"), log=path)
    log = read_log(path)
    assert log.summary["feedback"] == "mpc" and log.summary["error"]["saturated_steps"] == 0
    assert log.steps.thrust_cmd.max() == 3.0          # it rode the limit
    row = next(line for line in describe(path, log).splitlines() if "saturated rotor" in line)
    assert row.endswith("steps with a saturated rotor: 0 (the MPC never commands past the rotor limits, it "
                        "rides them, so none count; docs/controllers.md, \"MPC\")")
