"""A forged summary of the same numbers in other JSON: never certified (attack31).

Up to 0.8.0 verify compared a summary's fields by value, so `false` passed for a count of 0, `2`
for the time 2.0, `0` for the delay 0.0 (and -0.0 for 0.0); the wall time and real-time factor,
never compared, could be any JSON (a text, an object). The summary record is re-written from the
log's own, so every one of these was certified as "every other record equal to the log this run
writes". Now a field is equal only of the same JSON type and, for floats, the same bits; the two
machine fields must be numbers as a run writes them.
"""

import pytest
from conftest import logged_run, verify_here
from log_records import rebuilt, records

SCENARIO = """\
name: summary_types
trajectory: {type: circle, radius: 1.0, period: 12.566}
duration: 0.3
plant: {mass: 0.5, gravity: 1.05}
"""


@pytest.fixture(scope="module")
def genuine(tmp_path_factory):
    return logged_run(tmp_path_factory.mktemp("types"), "summary_types", SCENARIO)


def _forged(genuine, target, edit):
    import orjson

    log = records(genuine.read_bytes())
    for message in log.messages:
        if message[0] == "/planquad/summary":
            summary = orjson.loads(message[3])
            edit(summary)
            message[3] = orjson.dumps(summary)
    target.write_bytes(rebuilt(log))
    return target


def test_the_genuine_log_verifies(genuine, capsys):
    assert verify_here(genuine, capsys)[0] == 0


@pytest.mark.parametrize("field, edit", [
    ("summary.error.saturated_steps: logged False, re-derived 0",
     lambda s: s["error"].update(saturated_steps=False)),
    ("summary.controller.delay: logged 0, re-derived 0.0", lambda s: s["controller"].update(delay=0)),
    ("summary.steps: logged 300.0, re-derived 300", lambda s: s.update(steps=float(s["steps"]))),
    ("summary.wall_time: logged '0.001 s, verified'", lambda s: s.update(wall_time="0.001 s, verified")),
    ("summary.real_time_factor: logged {'outcome': 'diverged'}",
     lambda s: s.update(real_time_factor={"outcome": "diverged"})),
    ("summary.wall_time: logged -1.0", lambda s: s.update(wall_time=-1.0)),
])
def test_a_summary_of_the_same_values_in_other_json_is_not_certified(genuine, tmp_path, capsys, field, edit):
    code, _, err = verify_here(_forged(genuine, tmp_path / "f.mcap", edit), capsys)
    assert code == 1 and field in err, err


def test_minus_zero_for_zero_is_not_certified(genuine, tmp_path, capsys):
    import orjson

    summary = orjson.loads(next(m for m in records(genuine.read_bytes()).messages
                                if m[0] == "/planquad/summary")[3])
    zero = [(k, v) for k, v in summary["controller"].items() if type(v) is float and v == 0.0]
    assert zero, summary["controller"]
    key = zero[0][0]
    code, _, err = verify_here(_forged(genuine, tmp_path / "z.mcap", lambda s: s["controller"].update({key: -0.0})),
                               capsys)
    assert code == 1 and f"summary.controller.{key}: logged -0.0, re-derived 0.0" in err, err
