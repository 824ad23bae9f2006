"""A summary that says the law ran natively where no machine runs it natively is a forgery, not a
log "not provable here".

`replay --verify` maps the summary's `law` onto the engine's `native` argument; a law that runs in
Python everywhere (the discrete design's gains on the commands in flight, a planquad 0.6.0 log's
LAPACK filter) raised NativeUnavailable inside the engine, and verify answered exit 3, "has no
native twin here ... not possible on this machine", as if another machine could prove it. Only a
compiled controller (numba missing here) is native elsewhere.
"""

from __future__ import annotations

import orjson
from conftest import logged_run, verify_here
from log_records import rebuilt, records

DISCRETE = """\
name: discrete_claim
duration: 0.2
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
controller: {gain: discrete, rate: 100, sampling: step}
"""
FLIGHT = """\
name: ekf_claim
duration: 0.2
controller: {rate: 100, sampling: step}
sensors:
  position: {rate: 100, std: [0.002, 0.002], seed: 1}
  attitude: {rate: 100, std: 0.002, seed: 2}
  rate: {rate: 100, std: 0.005, seed: 3}
estimator: {type: kalman}
"""


def _edited(path, *, law=None, version=None):
    from planquad.experiments.replay import summary_as_written_by

    log = records(path.read_bytes())
    for message in log.messages:
        if message[0] == "/planquad/summary":
            summary = orjson.loads(message[3])
            if law is not None:
                summary["law"] = law
            if version is not None:
                summary = summary_as_written_by(summary, version)
            message[3] = orjson.dumps(summary)
    if version is not None:
        log.metadata[0][1]["planquad"] = version
        log.header[1] = f"planquad {version}"
    target = path.with_name(path.stem + ".edited.mcap")
    target.write_bytes(rebuilt(log))
    return target


def test_a_discrete_design_log_claiming_the_native_law_is_not_reproduced(tmp_path, capsys):
    genuine = logged_run(tmp_path, "discrete", DISCRETE)
    code, _, err = verify_here(genuine, capsys)
    assert code == 0 and orjson.loads(records(genuine.read_bytes()).messages[-1][3])["law"] == "python", err
    code, out, err = verify_here(_edited(genuine, law="native"), capsys)
    assert code == 1 and "summary.law: logged 'native', re-derived 'python'" in err and "discrete" in err, (out, err)


def test_a_native_ekf_log_dressed_as_0_6_0_is_not_reproduced(tmp_path, capsys):
    """0.6.0's filter (numpy's LAPACK solve) has no C twin: a 0.8.0 log whose EKF ran in C, dressed as
    0.6.0, claims a native loop no 0.6.0 run had."""
    genuine = logged_run(tmp_path, "ekf", FLIGHT, "--log-encoding", "json")
    code, _, err = verify_here(genuine, capsys)
    summary = next(orjson.loads(m[3]) for m in records(genuine.read_bytes()).messages if m[0] == "/planquad/summary")
    assert code == 0 and summary["law"] == "native", err
    code, out, err = verify_here(_edited(genuine, version="0.6.0"), capsys)
    assert code == 1 and "summary.law: logged 'native', re-derived 'python'" in err and "LAPACK" in err, (out, err)
