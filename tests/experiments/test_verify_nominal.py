"""The nominal model verify re-designs the law with is the one the log's scenario gives.

`replay --verify` read the nominal model from the log's metadata (model.mass, ...) and put it over
whatever the attached scenario.yaml said. A log flown with `model: {mass: 0.8}` whose scenario.yaml
was swapped for one saying `model: {mass: 1.0}` (the metadata, data and every other record left as
flown) verified: the scenario a reader re-flies is not the one that produced the data.
"""

from __future__ import annotations

import pytest
from conftest import logged_run, verify_here
from log_records import rebuilt, records

FLOWN = """\
name: nominal
duration: 0.2
model: {mass: 0.8}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01}
controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
"""


def _swapped(path, text: str):
    log = records(path.read_bytes())
    for attachment in log.attachments:
        if attachment[0] == "scenario.yaml":
            attachment[2] = text.encode()
    target = path.with_name("swapped.mcap")
    target.write_bytes(rebuilt(log))
    return target


@pytest.mark.parametrize("claimed, message", [
    ("model: {mass: 1.0}\n", "nominal model.mass 0.8 is not the one its scenario.yaml gives (its model.mass: 1.0)"),
    ("", "nominal model.mass 0.8 is not the one its scenario.yaml gives (its model file's (no model.mass): 1.0)"),
])
def test_a_scenario_swapped_for_another_nominal_model_is_refused(tmp_path, capsys, claimed, message):
    genuine = logged_run(tmp_path, "nominal", FLOWN)
    code, _, err = verify_here(genuine, capsys)
    assert code == 0, err
    code, out, err = verify_here(_swapped(genuine, FLOWN.replace("model: {mass: 0.8}\n", claimed)), capsys)
    assert code == 2 and message in err and "verified" not in out, (out, err)
