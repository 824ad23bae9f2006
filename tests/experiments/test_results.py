"""Results are complete (issue 23, items 2 and 3): a controller's own states in the result and the
log, a failing controller's summary and its one line, --set, progress and steps/s."""

import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

import planquad
from conftest import REPO, planquad as command
from examples.lqi import LQI

SHORT_B = REPO / "tests" / "data" / "releases" / "v040_case_b_lqi.yaml"    # Case B, 0.25 s, LQI

FAILING = '''
import numpy as np
from planquad import Command, factory


@factory
class Failing:
    """Hovers with one state (the Z error's integral) until t = `at`, then fails as told."""

    states = ("i_z",)
    signals = ("e_z",)

    def __init__(self, scenario, *, at=0.1, fault="raise"):
        self.params = {"at": at, "fault": fault}

    def __call__(self, t, x, z, reference):
        if t >= self.params["at"]:
            if self.params["fault"] == "nan":
                return np.full((len(x), 2), np.nan)
            raise RuntimeError("gain table exhausted")
        e = x[:, 2] - reference.x_ref[2]
        f = reference.u_ff[0] - 4.0 * e - 3.0 * (x[:, 3] - reference.x_ref[3]) - z[:, 0]
        return Command(np.stack([f / 2, f / 2], axis=1), state_rates=e[:, None], signals=e[:, None])
'''


@pytest.fixture
def short_b():
    return planquad.load_scenario(REPO / "scenarios" / "case_b.yaml").replace(duration=0.3)


def _cli(*args, cwd: pathlib.Path, env_path: pathlib.Path | None = None, stderr=subprocess.PIPE):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(env_path or ""), str(REPO)]))}
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=cwd, env=env,
                          stdout=subprocess.PIPE, stderr=stderr, text=True, timeout=300)


# --- the controller's own states


@pytest.mark.parametrize("sampling", ["continuous", "step"])
def test_a_controllers_states_are_in_the_result_the_log_and_its_proof(short_b, tmp_path, sampling):
    scenario = short_b.with_overrides({"controller.sampling": sampling})
    result = planquad.fly(scenario, LQI(scenario), log=tmp_path / "lqi.mcap")
    assert result.state_names == ("integral_e_x", "integral_e_z") and result.steps.states.shape == (300, 2)
    # The states MuJoCo integrated are those the controller was handed (it logs them as signals).
    np.testing.assert_array_equal(result.steps.states, result.steps.signals)
    # ... and they are the integrals of the errors: trapezoids against RK4 (or Euler's hold per step).
    e = result.steps.x[:, 2] - result.steps.x_ref[:, 2]
    rule = np.cumsum(e)[:-1] if sampling == "step" else np.cumsum(0.5 * (e[1:] + e[:-1]))
    np.testing.assert_allclose(result.state("integral_e_z")[1:], rule * 1e-3, rtol=0, atol=1e-8)
    assert "state_integral_e_z" in result.to_frame().columns
    log = planquad.read_log(tmp_path / "lqi.mcap")
    assert log.state_names == result.state_names
    np.testing.assert_array_equal(log.steps.states, result.steps.states)
    with pytest.raises(KeyError, match="no controller state 'nope'; the controller's states are integral_e_x"):
        log.state("nope")
    report = planquad.replay(tmp_path / "lqi.mcap", trust="examples.lqi")
    assert report.verified is True, report.message


def test_replay_finds_a_changed_state(short_b, tmp_path):
    from log_records import rebuilt, records

    planquad.fly(short_b, LQI(short_b), log=tmp_path / "lqi.mcap")
    log = records((tmp_path / "lqi.mcap").read_bytes())
    states = [m for m in log.messages if m[0] == "/planquad/controller_states"]
    assert len(states) == 300
    from planquad.logs import named_proto

    names = planquad.read_log(tmp_path / "lqi.mcap").state_names
    value = np.frombuffer(states[100][3], dtype=named_proto.record("planquad.ControllerStates", names).dtype).copy()
    value[f"v{1 + names.index('integral_e_z')}"] += 1e-12     # a planquad.ControllerStates, edited in place
    states[100][3] = value.tobytes()
    (tmp_path / "forged.mcap").write_bytes(rebuilt(log))
    report = planquad.replay(tmp_path / "forged.mcap", trust="examples.lqi")
    assert report.verified is False and "step 100: controller state 1 differs" in report.message


@pytest.mark.skipif(__import__("mujoco").__version__ != "4.1.0",
                    reason="written with MuJoCo 4.1.0, whose MJB another MuJoCo does not compile")
def test_a_log_of_0_4_0_without_states_still_verifies_as_it_was_written():
    """tests/data/releases/v040_case_b_lqi.mcap: 0.4.0 wrote no /planquad/controller_states."""
    path = REPO / "tests" / "data" / "releases" / "v040_case_b_lqi.mcap"
    log = planquad.read_log(path)
    assert log.state_names == () and log.steps.states is None and log.signal_names
    report = planquad.replay(path, trust="examples.lqi")
    assert report.verified is True and "as planquad 0.4.0 wrote it" in report.message, report.message


# --- a controller that fails


@pytest.mark.parametrize("sampling", ["continuous", "step"])
@pytest.mark.parametrize("fault, said", [("raise", "raised RuntimeError: gain table exhausted"),
                                         ("nan", "returned a non-finite thrust")])
def test_a_failing_controller_writes_its_summary_and_the_cli_names_the_partial_log(tmp_path, sampling, fault,
                                                                                  said):
    (tmp_path / "failing.py").write_text(FAILING)
    (tmp_path / "f.yaml").write_text(
        f"name: f\nduration: 0.3\ntrajectory: {{type: hover, position: [0.0, 1.0]}}\n"
        f"controller: {{type: python, factory: 'failing:Failing', params: {{at: 0.1, fault: {fault}}}, "
        f"sampling: {sampling}}}\n")
    ran = _cli("run", "f.yaml", "--log", "f.mcap", "--trust", "failing", cwd=tmp_path, env_path=tmp_path)
    assert ran.returncode == 1 and "Traceback" not in ran.stderr
    line = ran.stderr.strip()
    assert len(line.splitlines()) == 1 and said in line and "at t = 0.1000 s (step 100)" in line, line
    assert f"the log {pathlib.Path('f.mcap')} holds the" in line
    steps = 99 if sampling == "continuous" else 100     # RK4's last stage of step 99 is at t = 0.1
    log = planquad.read_log(tmp_path / "f.mcap")
    assert log.summary["outcome"] == "failed" and said in log.summary["reason"]
    assert log.summary["steps"] == len(log.steps) == steps and log.steps.states.shape == (steps, 1)
    told = _cli("replay", "f.mcap", cwd=tmp_path, env_path=tmp_path)
    assert told.returncode == 0 and f"outcome: failed at t = {steps / 1000:.4g} s: controller " in told.stdout
    assert said in told.stdout and "killed or" not in told.stdout
    verified = _cli("replay", "f.mcap", "--verify", "--trust", "failing", cwd=tmp_path, env_path=tmp_path)
    assert verified.returncode == 0 and f"verified: all {steps} logged steps" in verified.stdout, verified.stderr


def test_a_diverging_run_says_where_too(tmp_path):
    (tmp_path / "d.yaml").write_text("name: d\nduration: 2.0\nplant: {mass: 0.3}\n"
                                     "controller: {feedback: none}\nabort: {position_error: 0.05}\n")
    ran = command("run", tmp_path / "d.yaml", "--log", tmp_path / "d.mcap")
    assert ran.returncode == 1 and "run diverged: " in ran.stderr and str(tmp_path / "d.mcap") in ran.stderr
    told = command("replay", tmp_path / "d.mcap")
    assert re.search(r"outcome: diverged at t = [\d.]+ s: ", told.stdout), told.stdout


# --- --set


def test_set_changes_what_flies_and_the_log_attaches_what_flew(tmp_path):
    ran = command("run", "scenarios/case_b.yaml", "--set", "duration=0.2", "--set", "controller.Q[2]=5",
                  "--set", "plant.mass=0.6", "--log", tmp_path / "b.mcap")
    assert ran.returncode == 0, ran.stderr
    log = planquad.read_log(tmp_path / "b.mcap")
    flown = planquad.parse_scenario(log.attachments["scenario.yaml"].decode())
    assert len(log.steps) == 200 and flown.plant.mass == 0.6 and flown.weights.Q[2] == 5
    assert log.attachments["scenario.yaml"].decode().startswith(
        "# scenarios/case_b.yaml, with --set duration=0.2 --set controller.Q[2]=5 --set plant.mass=0.6\n")
    assert command("replay", tmp_path / "b.mcap", "--verify").returncode == 0
    # The same flight from Python, by the same paths: the same steps, bit for bit.
    same = planquad.fly(planquad.load_scenario("scenarios/case_b.yaml").with_overrides(
        {"duration": 0.2, "controller.Q[2]": 5, "plant.mass": 0.6}))
    np.testing.assert_array_equal(same.steps.x, log.steps.x)


@pytest.mark.parametrize("setting, said", [
    ("plant.mas=1", "plant.mas: unknown field"),
    ("plant.mass=abc", "plant.mass: expected a number > 0, got 'abc'"),
    ("controller.Q[9]=5", "controller.Q[9]: no item 9 in controller.Q"),
    ("plant..mass=1", "--set 'plant..mass': expected a field path"),
    ("plant.mass", "--set 'plant.mass': expected PATH=VALUE"),
    ("plant.mass=[1,", "--set plant.mass: its value [1, is not YAML"),
    # Hostile values and paths get a scenario file's limits: no memory blow-up, no RecursionError.
    ("controller.params={l0: &l0 [1, 2], " + ", ".join(f"l{i}: &l{i} [*l{i - 1}, *l{i - 1}]" for i in range(1, 26))
     + "}", "more than 50000 values once its aliases are expanded"),
    ("duration=" + "[" * 5000, "nested deeper than 32 levels"),
    ("a" + ".a" * 2999 + "=1", "3000 levels deep; a scenario's fields are at most 32"),
])
@pytest.mark.parametrize("cmd", ["run", "check", "compare", "sweep"])
def test_a_bad_set_is_one_line_and_exit_2(tmp_path, setting, said, cmd):
    extra = {"run": ["--log", tmp_path / "x.mcap"], "check": [], "compare": ["-o", tmp_path / "c"],
             "sweep": ["-o", tmp_path / "s"]}[cmd]
    scenario = "scenarios/case_b_monte_carlo.yaml" if cmd == "sweep" else "scenarios/case_b.yaml"
    ran = command(cmd, scenario, "--set", setting, *extra)
    assert ran.returncode == 2 and said in ran.stderr and len(ran.stderr.strip().splitlines()) == 1, ran.stderr
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "s").exists()


def test_set_on_check_compare_and_sweep(tmp_path):
    slow = command("check", "scenarios/case_b.yaml", "--set", "trajectory.period=60")
    fast = command("check", "scenarios/case_b.yaml", "--set", "trajectory.period=0.5")
    assert slow.returncode == 0 and "verdict: flyable" in slow.stdout
    assert fast.returncode == 1 and "NOT flyable" in fast.stdout
    compared = command("compare", "scenarios/case_b.yaml", "--set", "duration=0.1", "--controllers",
                       "paper,ff_only", "-o", tmp_path / "c")
    assert compared.returncode == 0, compared.stderr
    assert len(planquad.read_log(tmp_path / "c" / "case_b-paper.mcap").steps) == 100
    assert re.search(r"^  200 steps in [\d.]+ s: [\d,]+ steps/s$", compared.stdout, re.M), compared.stdout
    swept = command("sweep", "scenarios/case_b_monte_carlo.yaml", "--set", "duration=0.1", "--set",
                    "sweep.samples=3", "-o", tmp_path / "s")
    assert swept.returncode == 0, swept.stderr
    assert len((tmp_path / "s" / "results.csv").read_text().splitlines()) == 4
    assert re.search(r"^  300 steps in [\d.]+ s: [\d,]+ steps/s$", swept.stdout, re.M), swept.stdout
    assert swept.stderr == ""          # not a terminal: no bar


# --- progress and throughput


def _monotone_to(calls, total):
    done = [d for d, _ in calls]
    assert calls and all(t == total for _, t in calls) and done == sorted(done) and done[-1] == total
    assert all(isinstance(d, int) for d in done)


def test_progress_callbacks_are_monotone_and_reach_the_total(short_b, capsys):
    calls = []
    result = planquad.fly(short_b.replace(duration=5.0), progress=lambda done, total: calls.append((done, total)))
    _monotone_to(calls, 5000)
    assert len(calls) == 3                                  # after each block of 2,000 steps, and the last
    assert result.steps_per_second == pytest.approx(5000 / result.throughput.seconds)
    calls.clear()
    compared = planquad.compare(short_b, ["paper", "hover_lqr"], progress=lambda d, t: calls.append((d, t)))
    _monotone_to(calls, 600)
    assert compared.steps_per_second > 0
    calls.clear()
    spec = {"samples": 4, "seed": 3, "vary": {"plant.mass": {"uniform": [0.4, 0.6]}}}
    swept = planquad.sweep(short_b, spec, progress=lambda d, t: calls.append((d, t)))
    _monotone_to(calls, 4 * 300)
    assert swept.throughput.steps == 1200 and swept.steps_per_second > 0
    assert capsys.readouterr().err == ""                    # a callback replaces the bar
    with pytest.raises(TypeError, match="progress: expected None, True, False or a callable"):
        planquad.fly(short_b, progress="yes")


def test_the_run_command_reports_steps_per_second_and_draws_a_bar_only_on_a_terminal(tmp_path):
    import fcntl
    import pty
    import struct
    import termios

    plain = command("run", "scenarios/case_b.yaml", "--set", "duration=3", "--log", tmp_path / "a.mcap")
    assert plain.returncode == 0 and plain.stderr == ""
    assert re.search(r"^  3,000 steps in [\d.]+ s: [\d,]+ steps/s$", plain.stdout, re.M), plain.stdout
    leader, follower = pty.openpty()          # stderr a terminal: tqdm draws there
    # A terminal of 100 columns (a fresh pty has 0, where tqdm draws nothing).
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-m", "planquad.cli", "run", "scenarios/case_b.yaml", "--set",
                              "duration=3", "--log", tmp_path / "b.mcap"], cwd=REPO, env=env,
                             stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    drawn = b""
    try:
        while True:
            try:
                chunk = os.read(leader, 65536)      # EIO once the child has closed the terminal
            except OSError:
                break
            if not chunk:
                break
            drawn += chunk
    finally:
        os.close(leader)
    assert child.wait(timeout=300) == 0 and re.search(rb"case_b: +\d+%", drawn), drawn


# --- the documented readers


def _topic_snippets() -> dict[str, str]:
    """docs/log-format.md's reader of each topic: {topic: code}, under "One topic at a time"."""
    text = (REPO / "docs" / "log-format.md").read_text()
    part = text[text.index("### One topic at a time\n"):text.index("## Open a log in Foxglove")]
    return dict(re.findall(r"^`(/[\w/]+)`[^\n]*\n\n```python\n(.*?)```", part, re.M | re.S))


def test_the_docs_read_every_topic_of_a_log_without_planquad(short_b, tmp_path, monkeypatch, capsys):
    from planquad.logs.format import SCENE_TOPIC, SIGNALS_TOPIC, STATES_TOPIC, STEP_TOPIC, SUMMARY_TOPIC, TF_TOPIC

    snippets = _topic_snippets()
    assert set(snippets) == {STEP_TOPIC, SIGNALS_TOPIC, STATES_TOPIC, SUMMARY_TOPIC, TF_TOPIC, SCENE_TOPIC}
    (tmp_path / "logs").mkdir()
    case_b = planquad.fly(short_b, log=tmp_path / "logs" / "case_b.mcap")
    lqi = planquad.fly(short_b, LQI(short_b), log=tmp_path / "logs" / "lqi.mcap")
    monkeypatch.chdir(tmp_path)
    ran = {}
    for topic, code in snippets.items():
        assert not re.search(r"(import|from) planquad", code) and len(code.strip().splitlines()) <= 10, topic
        ran[topic] = {}
        exec(code, ran[topic])
    assert ran[STEP_TOPIC]["X"] == case_b.steps.x[:, 0].tolist()
    assert ran[STEP_TOPIC]["F1"] == case_b.steps.thrust[:, 0].tolist()
    assert ran[SIGNALS_TOPIC]["names"] == list(lqi.signal_names)
    assert ran[SIGNALS_TOPIC]["values"]["integral_e_z"] == lqi.signal("integral_e_z").tolist()
    assert list(ran[STATES_TOPIC]["z"]) == list(lqi.state_names)
    assert ran[STATES_TOPIC]["z"]["integral_e_x"] == lqi.state("integral_e_x").tolist()
    assert ran[SUMMARY_TOPIC]["summary"]["outcome"] == "completed"
    assert ran[SUMMARY_TOPIC]["summary"]["steps"] == 300
    tf_steps = case_b.steps.x[::10]                        # /tf at 100 Hz, a step of 1 ms
    np.testing.assert_allclose(ran[TF_TOPIC]["X"], tf_steps[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ran[TF_TOPIC]["theta"], tf_steps[:, 4], rtol=0, atol=1e-12)
    assert len(ran[SCENE_TOPIC]["path"]) == 2000
    np.testing.assert_allclose(ran[SCENE_TOPIC]["path"][0], case_b.steps.flat_X[0, 0:1].tolist()
                               + case_b.steps.flat_Z[0, 0:1].tolist(), atol=1e-12)
    printed = capsys.readouterr().out
    assert "300 steps" in printed and "['integral_e_x', 'integral_e_z']" in printed


def test_the_docs_plain_reader_reads_a_controllers_signals_and_states(short_b, tmp_path, monkeypatch):
    text = (REPO / "docs" / "log-format.md").read_text()
    after = text[text.index("## Read a log without planquad\n"):]
    snippet = re.search(r"```python\n(.*?)```", after, re.DOTALL).group(1)
    (tmp_path / "logs").mkdir()
    lqi = planquad.fly(short_b, LQI(short_b), log=tmp_path / "logs" / "case_b.mcap")
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(snippet, namespace)
    assert [s.integral_e_z for s in namespace["signals"]] == lqi.signal("integral_e_z").tolist()
    assert [s.integral_e_x for s in namespace["states"]] == lqi.state("integral_e_x").tolist()
    assert namespace["summary"][0]["outcome"] == "completed"


def test_replay_verify_reports_its_progress(short_b, tmp_path):
    planquad.fly(short_b, log=tmp_path / "b.mcap")
    calls = []
    report = planquad.replay(tmp_path / "b.mcap", progress=lambda done, total: calls.append((done, total)))
    assert report.verified is True
    _monotone_to(calls, 300)           # re-simulated as far as the log holds (its 300 steps)


class _WrongShape:
    """Three thrusts for two rotors: refused at its very first call (the rotors' initial command)."""

    def __call__(self, t, x, z, reference):
        return np.zeros((len(x), 3))


def test_a_controller_failing_at_its_first_call_raises_and_its_log_says_why(short_b, tmp_path):
    with pytest.raises(planquad.ControllerError, match=r"returned thrust of shape \(1, 3\)") as error:
        planquad.fly(short_b, _WrongShape(), log=tmp_path / "w.mcap")
    log = planquad.read_log(tmp_path / "w.mcap")
    assert len(log.steps) == 0 and log.summary["outcome"] == "failed"
    told = str(error.value)                          # the reason, then where the log is
    assert told == f"{log.summary['reason']}; the log {tmp_path / 'w.mcap'} holds its summary (no steps flew)"
    assert log.summary["steps"] == 0


# --- what a new user met (issue 23's new-user pass)


class _Clashing:
    """Signals named like the vehicle's own columns (X, theta) and like a state column."""

    signals = ("X", "theta", "state_i", "e_x")

    def __init__(self, scenario):
        self.params = {}

    def __call__(self, t, x, z, reference):
        hover = np.full((len(x), 2), reference.u_ff[0] / 2)
        return planquad.Command(hover, signals=np.full((len(x), 4), 7.0))


def test_a_signal_named_like_a_column_never_overwrites_it(short_b):
    pytest.importorskip("pandas")
    result = planquad.fly(short_b, _Clashing(short_b))
    frame = result.to_frame()
    np.testing.assert_array_equal(frame["X"], result.steps.x[:, 0])          # the vehicle's X
    np.testing.assert_array_equal(frame["theta"], result.steps.x[:, 4])
    for name in ("signal_X", "signal_theta", "signal_state_i", "e_x"):     # the signals, renamed
        assert (frame[name] == 7.0).all(), name
    np.testing.assert_array_equal(result.signal("X"), np.full(300, 7.0))     # by its own name


def test_a_summary_reads_as_a_mapping(short_b):
    summary = planquad.fly(short_b).summary
    assert "outcome" in summary and "resimulable" not in summary
    assert dict(summary) == summary.as_dict() and list(summary) == list(summary.as_dict())
    assert dict(summary.items())["outcome"] == "completed" and bool(summary)
