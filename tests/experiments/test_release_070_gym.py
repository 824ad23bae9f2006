"""A gym episode that a MuJoCo warning ended, logged by planquad 0.7.0, verifies under 0.8.0.

0.7.0's gym worded the episode's reason "MuJoCo warning in the step before t = …", without the
warnings' names, where the sampled engine that verify re-simulates (and 0.8.0's gym) writes
"MuJoCo warning: mjWARN_BADQACC in the step before t = …"; verify refused every such 0.7.0
episode on summary.reason. It now words the re-derived reason as the log's release did for logs
of those releases only (planquad.version.BEFORE_NAMED_GYM_WARNINGS): the time and state in it
are still compared, and a 0.8.0 log must name its warnings.
tests/data/releases/v070_gym_warning.mcap: written by 0.7.0 (e7f4860), README.md beside it.
"""

import orjson
from conftest import RELEASES, written_with_4_1_0
from log_records import rebuilt, records

from planquad.cli import main
from planquad.logs.reader import read_log

FIXTURE = RELEASES / "v070_gym_warning.mcap"


def _with_reason(source, target, edit):
    """source's records with its summary's reason replaced by edit(reason), written to target."""
    log = records(source.read_bytes())
    for message in log.messages:
        if message[0] == "/planquad/summary":
            summary = orjson.loads(message[3])
            summary["reason"] = edit(summary["reason"])
            message[3] = orjson.dumps(summary)
    target.write_bytes(rebuilt(log))
    return target


def _verify(path, capsys) -> tuple[int, str, str]:
    code = main(["replay", str(path), "--verify"])
    out, err = capsys.readouterr()
    return code, out, err


@written_with_4_1_0
def test_a_0_7_0_gym_episode_a_warning_ended_verifies(capsys, monkeypatch):
    from planquad.experiments import replay

    log = read_log(FIXTURE)
    assert log.summary["outcome"] == "diverged" and len(log.steps) == 21
    assert log.summary["reason"].startswith("MuJoCo warning in the step before t = 0.0210 s (x = [0.999893, ")
    code, out, err = _verify(FIXTURE, capsys)
    assert code == 0 and "all 21 logged steps reproduced bit for bit" in out and \
        "as planquad 0.7.0 wrote it" in out, err
    monkeypatch.setattr(replay, "BEFORE_NAMED_GYM_WARNINGS", ())       # as before: 0.8.0's wording only
    code, _, err = _verify(FIXTURE, capsys)
    assert code == 1 and "summary.reason: logged 'MuJoCo warning in the step before" in err \
        and "re-derived 'MuJoCo warning: mjWARN_" in err, err


@written_with_4_1_0
def test_a_0_7_0_log_holds_either_wording_but_its_time_and_state_are_proved(tmp_path, capsys):
    """0.7.0's sampled engine named the warnings (its run logs): that wording verifies too; a time
    or a state changed in the unnamed wording does not."""
    named = _with_reason(FIXTURE, tmp_path / "named.mcap", lambda r: r.replace(
        "MuJoCo warning in", "MuJoCo warning: mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC in"))
    code, out, err = _verify(named, capsys)
    assert code == 0 and "as planquad 0.7.0 wrote it" in out, err
    for wrong in (lambda r: r.replace("t = 0.0210 s", "t = 0.0220 s"), lambda r: r.replace("0.999893", "0.999894"),
                  lambda r: r.replace("MuJoCo warning in", "MuJoCo warning: mjWARN_BADQACC in")):
        code, _, err = _verify(_with_reason(FIXTURE, tmp_path / "wrong.mcap", wrong), capsys)
        assert code == 1 and "summary.reason" in err, err


def test_a_0_8_0_episode_log_must_name_its_warnings(tmp_path, capsys):
    """The same episode flown by 0.8.0's gym names the warning and verifies; worded as 0.7.0's
    gym worded it, it is refused: the gate is 0.7.0's and earlier's."""
    import numpy as np

    import planquad.gym
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    s = parse_scenario((RELEASES / "v070_gym_warning.yaml").read_text(), source="v070_gym_warning.yaml",
                       defaults=default_vehicle())
    env = planquad.gym.TrackEnv(s, residual=True, log_dir=tmp_path)
    env.reset()
    for _ in range(s.n_steps):
        *_, terminated, truncated, _ = env.step(np.zeros(2))
        if terminated or truncated:
            break
    env.close()
    episode = tmp_path / "episode-0000.mcap"
    log = read_log(episode)
    assert len(log.steps) == 21 and log.summary["reason"].startswith(
        "MuJoCo warning: mjWARN_BADQACC in the step before t = 0.0210 s"), log.summary["reason"]
    code, out, err = _verify(episode, capsys)
    assert code == 0 and "all 21 logged steps reproduced bit for bit" in out, err
    unnamed = _with_reason(episode, tmp_path / "unnamed.mcap",
                           lambda r: r.replace("MuJoCo warning: mjWARN_BADQACC in", "MuJoCo warning in"))
    code, _, err = _verify(unnamed, capsys)
    assert code == 1 and "summary.reason: logged 'MuJoCo warning in the step before" in err, err


def test_the_unnamed_wording_is_of_the_releases_whose_gym_wrote_it():
    """0.3.0 (the gym's first release) to 0.7.0 only: 0.1.0 and 0.2.0 had no gym, 0.8.0 names them."""
    from planquad.experiments.replay import summary_as_written_by
    from planquad.version import RELEASES

    reason = "MuJoCo warning: mjWARN_BADQACC in the step before t = 0.0210 s (x = [1, 2, 3, 4, 5, 6])"
    unnamed = "MuJoCo warning in the step before t = 0.0210 s (x = [1, 2, 3, 4, 5, 6])"
    for version in RELEASES:
        shaped = summary_as_written_by({"reason": reason}, version, {"reason": unnamed})
        gym = version not in ("0.1.0", "0.2.0", "0.8.0")
        assert shaped["reason"] == (unnamed if gym else reason), version
        assert summary_as_written_by({"reason": reason}, version, {"reason": reason})["reason"] == reason
        assert summary_as_written_by({"reason": reason}, version)["reason"] == reason
