"""A log relabelled as an older release cannot hold a scenario field that release did not read.

Each release's schema, walked at its last commit (tests/data/releases/README.md lists them), accepts
these fields or values first in the release named: a scenario that names one in a log that claims an
earlier writer is one no such release could have flown (its loader refused the key), so `replay
--verify` must refuse it rather than certify it "as planquad <older> wrote it". Before this, a 0.8.0
log of a rest-to-rest reference with `t0:` dressed as 0.6.0 (metadata, header, summary, JSON steps)
verified.
"""

from __future__ import annotations

import re

import pytest
from conftest import logged_run, verify_here
from log_records import rebuilt, records

# field path (as the error names it), the scenario lines that give it, the release it came with
NEWER = {
    "controller.adaptation.gravity_bound": ("controller: {adaptation: {gravity_bound: 0.2}}\n", "0.3.0"),
    "plant.actuator.model": ("plant: {actuator: {model: lag, time_constant: 0.01}}\n", "0.6.0"),
    "trajectory.t0": ("trajectory: {type: rest_to_rest, start: [0, 0], end: [1, 0], duration: 1.0, t0: 0.0}\n",
                      "0.7.0"),
    "trajectory.t0 (waypoints)": (("trajectory: {type: waypoints, points: [[0, 0], [1, 0]], max_speed: 1.0, "
                                   "max_acceleration: 1.0, t0: 0.0}\n"), "0.7.0"),
    "trajectory.reference.t0": (("trajectory: {type: retimed, reference: {type: rest_to_rest, start: [0, 0], "
                                 "end: [1, 0], duration: 1.0, t0: 0.0}, duration: 1.0, rates: [1.0]}\n"), "0.7.0"),
    "sensors": ("sensors: null\n", "0.8.0"),
}
RELEASES = ("0.1.0", "0.2.0", "0.3.0", "0.4.0", "0.5.0", "0.6.0", "0.7.0", "0.8.0")


@pytest.mark.parametrize("field", sorted(NEWER))
def test_a_log_naming_an_earlier_writer_cannot_hold_a_newer_field(field):
    from planquad.errors import ScenarioError
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    body, came = NEWER[field]
    text = "duration: 1.0\n" + body
    name = field.split(" ")[0]
    for writer in RELEASES:
        if RELEASES.index(writer) >= RELEASES.index(came):      # that release and later read it
            parse_scenario(text, source="log.mcap:scenario.yaml", defaults=default_vehicle(), writer=writer)
            continue
        # The release just before names this field; an earlier one may name a field older still
        # (a retimed reference came with 0.6.0).
        last = RELEASES.index(writer) == RELEASES.index(came) - 1
        match = f"scenario.yaml:2: {name}: .*came with planquad {came}" if last else "came with"
        with pytest.raises(ScenarioError, match=match) as error:
            parse_scenario(text, source="log.mcap:scenario.yaml", defaults=default_vehicle(), writer=writer)
        assert "\n" not in str(error.value) and (not last or f"planquad {writer} as its writer" in str(error.value))


def _dressed(log, version: str):
    """As tests/test_evidence.py's: the metadata, header and summary of planquad `version`."""
    import orjson

    from planquad.experiments.replay import summary_as_written_by

    for message in log.messages:
        if message[0] == "/planquad/summary":
            message[3] = orjson.dumps(summary_as_written_by(orjson.loads(message[3]), version))
    log.metadata[0][1]["planquad"] = version
    log.header[1] = f"planquad {version}"
    return log


@pytest.mark.parametrize("version, body, options", [
    ("0.6.0", "trajectory: {type: rest_to_rest, start: [0, 0], end: [0, 0.5], duration: 2.0, t0: 0.0}\n",
     ("--log-encoding", "json")),     # 0.6.0 wrote JSON steps
    ("0.7.0", "sensors: null\n", ()),
    ("0.1.0", "disturbances: [{type: dryden, seed: 1}]\n", ("--log-encoding", "json")),
])
def test_a_log_dressed_as_an_earlier_release_with_a_newer_field_is_refused(tmp_path, capsys, version, body, options):
    text = "name: dressed\nduration: 0.2\n" + body
    genuine = logged_run(tmp_path, "dressed", text, *options)
    code, _, err = verify_here(genuine, capsys)
    assert code == 0, err
    dressed = tmp_path / "dressed_old.mcap"
    dressed.write_bytes(rebuilt(_dressed(records(genuine.read_bytes()), version)))
    code, out, err = verify_here(dressed, capsys)
    assert code == 2 and f"came with planquad 0.{int(version[2]) + 1}.0" in err and "verified" not in out, (out, err)


CAME_WITH_0_2 = {
    "sensors": "sensors: {position: {rate: 100, std: [0.001, 0.001]}}\ncontroller: {rate: 100}\n",
    "disturbances[0].type": "disturbances: [{type: dryden, seed: 1}]\n",
    "disturbances[1].type": "disturbances: [{type: wind, force: [0.1, 0.0]}, {type: white_force, std: [0.1, 0.1]}]\n",
    "controller.gain": "controller: {gain: discrete, rate: 100}\n",
    "controller.rate": "controller: {rate: 100}\n",
    "controller.type": "controller: {type: tracking}\n",
}


@pytest.mark.parametrize("field", sorted(CAME_WITH_0_2))
def test_a_log_naming_0_1_0_cannot_hold_what_came_with_0_2_0(field):
    """0.1.0's scenario (pydantic models, planquad/scenario.py at 2872ed8^) had no sensors,
    estimator, Dryden or white-force disturbance, discrete design, control rate or delay, controller
    type, factory or params; a 0.1.0 log that names one is a newer log relabelled."""
    from planquad.errors import ScenarioError
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    text = "duration: 1.0\n" + CAME_WITH_0_2[field]
    for writer in ("0.2.0", None):
        parse_scenario(text, source="log.mcap:scenario.yaml", defaults=default_vehicle(), writer=writer)
    with pytest.raises(ScenarioError, match=re.escape(field) + r": .*came with planquad 0\.2\.0: a log naming planquad 0\.1\.0"):
        parse_scenario(text, source="log.mcap:scenario.yaml", defaults=default_vehicle(), writer="0.1.0")
