"""A log without its summary is held to what a cut of its run's file holds (experiments/cut_logs.py):
every topic the run writes, as far as the cut that left its steps leaves it. A channel deleted from
a cut or finished log is named, never taken for the cut; every genuine cut still verifies."""

import pathlib

import pytest

from conftest import REPO, logged_run, verify_here as _verify
from log_records import records, rebuilt
from planquad.logs.reader import log_digest

SCENARIO = """\
name: cut
duration: 5.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""
FLIGHT_COMPUTER = REPO / "tests" / "data" / "releases" / "v060_flight_computer.yaml"   # 250 steps, signals


@pytest.fixture(scope="module")
def long_run(tmp_path_factory) -> pathlib.Path:
    """5,000 steps: three of the engine's blocks (2,000 steps each)."""
    return logged_run(tmp_path_factory.mktemp("cut"), "cut", SCENARIO)


@pytest.fixture(scope="module")
def signalled(tmp_path_factory) -> pathlib.Path:
    return logged_run(tmp_path_factory.mktemp("cut_fc"), "fc", FLIGHT_COMPUTER.read_text())


def _without(data: bytes, topic: str, *, chunk_size: int = 128 * 1024) -> bytes:
    """The log rebuilt, every message on `topic` deleted (its channel kept)."""
    log = records(data)
    log.messages[:] = [m for m in log.messages if m[0] != topic]
    return rebuilt(log, chunk_size=chunk_size)


def _counts(path) -> dict[str, int]:
    return {topic: n for topic, (n, _) in log_digest(path)["messages"].items()}


def test_genuine_cuts_of_a_run_of_several_blocks_verify(long_run, tmp_path, capsys):
    data = long_run.read_bytes()
    seen = set()
    for fraction in (0.3, 0.55, 0.75, 0.9):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:int(len(data) * fraction)])
        counts = _counts(cut)
        seen.add((counts.get("/planquad/step", 0) > 2000, counts.get("/tf", 0) > 0))
        code, out, err = _verify(cut, capsys)
        assert code == 0 and "no summary (cut short)" in out, (fraction, counts, err)
    assert (True, True) in seen            # the cuts met steps past the first block and its /tf


@pytest.mark.parametrize("fraction", [0.6, 0.8])
def test_a_cut_log_without_its_tf_is_refused_naming_it(long_run, tmp_path, capsys, fraction):
    """Before: each topic was held only to be a prefix of its own messages, and 0 messages is one."""
    forged = _without(long_run.read_bytes(), "/tf")
    cut = tmp_path / "cut_no_tf.mcap"
    cut.write_bytes(forged[:int(len(forged) * fraction)])
    assert _counts(cut)["/planquad/step"] > 2000 and "/tf" not in _counts(cut)
    code, _, err = _verify(cut, capsys)
    assert code == 1 and "not reproduced: its '/tf' messages (0) are not those a log cut short" in err, err


def test_a_finished_log_without_its_summary_is_refused_naming_it(long_run, tmp_path, capsys):
    """A finished file of a run that ended holds its summary: deleted, it verified as 'cut short'."""
    forged = tmp_path / "no_summary.mcap"
    forged.write_bytes(_without(long_run.read_bytes(), "/planquad/summary"))
    code, _, err = _verify(forged, capsys)
    assert code == 1 and "its '/planquad/summary' message is missing" in err, err


def test_a_cut_between_a_blocks_steps_and_its_signals_verifies(signalled, tmp_path, capsys):
    """The steps every topic has are fewer than the file's step messages there: verify re-simulated
    only the former, and refused the genuine cut ('its /planquad/step messages (250) are not those
    its steps give (17)')."""
    data = rebuilt(records(signalled.read_bytes()), chunk_size=16 * 1024)
    met = False
    for fraction in (0.5, 0.6, 0.7, 0.8, 0.9):
        cut = tmp_path / "cut_fc.mcap"
        cut.write_bytes(data[:int(len(data) * fraction)])
        counts = _counts(cut)
        met |= 0 < counts.get("/planquad/controller", 0) < counts.get("/planquad/step", 0)
        code, _, err = _verify(cut, capsys)
        assert code == 0, (fraction, counts, err)
    assert met


def test_a_cut_log_without_its_signals_but_with_its_tf_is_refused(signalled, tmp_path, capsys):
    """/tf is written after the block's controller signals: a cut that holds the one holds the other."""
    forged = _without(signalled.read_bytes(), "/planquad/controller")
    log = records(forged)
    log.messages[:] = [m for m in log.messages if m[0] != "/planquad/summary"]
    cut = tmp_path / "fc_no_signals.mcap"
    cut.write_bytes(rebuilt(log)[:-40])            # the footer cut off: a killed run's file
    assert _counts(cut).get("/tf", 0) > 0
    code, _, err = _verify(cut, capsys)
    assert code == 1 and "its '/planquad/controller' messages (0)" in err, err


def test_a_killed_gym_episode_cut_in_its_own_blocks_verifies(tmp_path, capsys):
    """An episode's log is written EPISODE_BLOCK (1,000) steps at a time, not in the engine's
    2,000: a cut after its first block holds that block's /tf, which a run's cut there would not."""
    pytest.importorskip("gymnasium")
    import numpy as np

    import planquad.gym
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    text = (REPO / "scenarios" / "case_b.yaml").read_text().replace("duration: 20.0", "duration: 3.0")
    s = parse_scenario(text, source="case_b.yaml", defaults=default_vehicle())
    env = planquad.gym.TrackEnv(s.with_overrides({"controller.sampling": "step"}), residual=True,
                                log_dir=tmp_path)
    env.reset()
    for _ in range(2700):
        env.step(np.zeros(2))
    env.reset()                                      # the episode cut short: its log finished, no summary
    env.close()
    data = (tmp_path / "episode-0000.mcap").read_bytes()
    met = False
    for fraction in (0.45, 0.6, 0.8, 0.95):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:int(len(data) * fraction)])
        counts = _counts(cut)
        met |= 1000 <= counts.get("/planquad/step", 0) < 2000 and counts.get("/tf", 0) > 0
        code, _, err = _verify(cut, capsys)
        assert code == 0, (fraction, counts, err)
    assert met
