"""What the user33 new-user pass met: output that said less than it should."""

import planquad
from planquad.cli.text import describe, estimator_line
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


def _check_lines(text):
    from planquad.cli.text import format_report
    from planquad.scenario.loader import parse_scenario
    from planquad.vehicle.params import Vehicle

    scenario = parse_scenario(text, source="x.yaml", defaults=Vehicle(mass=0.5, gravity=9.81, inertia=0.0025, arm=0.1))
    return format_report(scenario, planquad.check(scenario)).splitlines()


def test_check_says_where_a_speed_limited_path_ends():
    """With max_speed/max_acceleration planquad picks the times; check printed no end time, and the
    first a user learnt of it was run's refusal of a 14 s run ('got one ending at t = 12.152 s')."""
    course = ("trajectory: {type: waypoints, points: [[0, 1], [2, 2], [4, 1.5], [3, 0.5], [0, 1]], max_speed: 1.5, "
              "max_acceleration: 2.0, t0: 1.0, hold_end: true}\n")
    scenario_end = planquad.parse_scenario(course + "duration: 14.0\n").trajectory.t_end
    assert 12.15 < scenario_end < 12.16
    assert f"  path: ends at t = {scenario_end:.4f} s, then holds its last point to 14 s (hold_end)" in _check_lines(
        course + "duration: 14.0\n")
    assert f"  path: ends at t = {scenario_end:.4f} s (the run stops at 10 s)" in _check_lines(course + "duration: 10.0\n")
    exact = "trajectory: {type: rest_to_rest, start: [0, 0], end: [1, 0.5], duration: 4.0}\nduration: 4.0\n"
    assert "  path: ends at t = 4.0000 s" in _check_lines(exact)
    assert not any(line.startswith("  path:") for line in _check_lines("trajectory: {type: circle}\nduration: 2.0\n"))


def test_replace_refuses_the_scenarios_own_controller_block_as_a_controller():
    """s.replace(controller=s.controller) was taken as a Python controller object and failed only in
    fly, deep in a traceback ('controller ControllerOptions: expected a callable ...')."""
    import pytest

    from planquad.errors import ScenarioError

    from conftest import REPO

    s = planquad.load_scenario(REPO / "scenarios" / "case_b.yaml")
    with pytest.raises(ScenarioError) as error:
        s.replace(controller=s.controller)
    assert str(error.value) == (
        "controller: expected a callable controller(t, x, z, reference) (the Controller protocol), got a "
        "ControllerOptions (a ControllerOptions is the scenario's parsed controller block: give the block as a "
        "file writes it, replace(controller={'feedback': 'lqr', 'rate': 100}), or a field by "
        "with_overrides({'controller.rate': 100}))")
    with pytest.raises(ScenarioError, match=r"^trajectory: expected an object with flat\(t, order\)"):
        s.replace(trajectory=object())
    fixed = s.replace(controller={"feedback": "lqr", "rate": 100})      # the fix it names
    assert fixed.controller.rate == 100
    assert s.replace(trajectory=s.trajectory).trajectory.smoothness == s.trajectory.smoothness


def test_a_log_given_as_the_scenario_says_it_is_a_log(tmp_path):
    """`planquad run logs/x.mcap` (or compare, check, sweep) said '3298660 bytes, expected a scenario
    file of at most 1048576 bytes', and a log under a megabyte was read as YAML."""
    import os
    import subprocess
    import sys

    import pytest

    from planquad.errors import ScenarioError

    (tmp_path / "s.yaml").write_text("duration: 0.01\n")
    log = tmp_path / "small.mcap"
    planquad.fly(planquad.load_scenario(tmp_path / "s.yaml"), log=log)
    assert log.stat().st_size < 1 << 20
    with pytest.raises(ScenarioError) as error:
        planquad.load_scenario(log)
    assert str(error.value) == (f"{log}: a run log (MCAP), not a scenario file: its scenario is the log's attachment "
                                f"scenario.yaml (docs/log-format.md); planquad replay {log} describes the run, "
                                f"--verify re-simulates it")
    for command in ("run", "check"):
        done = subprocess.run([sys.executable, "-m", "planquad.cli", command, "small.mcap"], cwd=tmp_path,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and done.stderr.count("\n") == 1 and "a run log (MCAP)" in done.stderr
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)              # never opened for writing: a blocking open would hang here
    with pytest.raises(ScenarioError, match="not a regular file"):
        planquad.load_scenario(fifo)


def test_replay_says_how_the_ekf_did(tmp_path):
    """A flight-computer log holds the EKF's estimate and NEES at every step; nothing printed them, so
    a filter 4x overconfident (NEES 22 against 6, a 0.5 kg vehicle in wind) read like a good one."""
    import re

    import numpy as np
    from conftest import REPO

    scenario = planquad.load_scenario(REPO / "scenarios" / "flight_computer.yaml").replace(duration=3.0)
    path = tmp_path / "fc.mcap"
    planquad.fly(scenario, log=path)
    log = read_log(path)
    row = next(line for line in describe(path, log).splitlines() if line.startswith("  estimator:"))
    numbers = [float(v) for v in re.findall(r"(?<=[ ])-?[0-9.]+(?:e-?[0-9]+)?(?= m| rad| \()", row)]
    x = log.steps.x
    expected = [np.sqrt(np.mean((log.signal(f"estimate_{n}") - x[:, i]) ** 2)) for n, i in (("X", 0), ("Z", 2),
                                                                                             ("theta", 4))]
    expected.append(np.mean(log.signal("nees")))
    assert np.allclose(numbers, expected, rtol=5e-3), (row, expected)
    assert 3.0 < expected[3] < 9.0          # the shipped tuning is consistent (README: 5.95 over 50 seeds)
    assert row.endswith("(a consistent filter's: 6, the six states; docs/flight_computer.md)")
    assert estimator_line(read_log(tmp_path / "fc.mcap")) == row
    (tmp_path / "s.yaml").write_text("duration: 0.01\n")
    planquad.fly(planquad.load_scenario(tmp_path / "s.yaml"), log=tmp_path / "plain.mcap")
    assert estimator_line(read_log(tmp_path / "plain.mcap")) is None


def test_the_sweep_table_names_the_samples_that_diverged():
    """`success rate 95.0% (38 of 40)` named no sample, time or reason, nor how to look at them."""
    import numpy as np

    from planquad.cli.text import diverged_line, format_sweep

    columns = {"sample": np.arange(12), "status": np.array(["ok"] * 2 + ["diverged"] * 10),
               "diverged_at": np.r_[np.nan, np.nan, np.arange(10) + 0.5],
               "reason": np.array([""] * 2 + [f"position error beyond abort.position_error {k}" for k in range(10)])}
    assert diverged_line(columns) == (
        "  diverged samples            10 (2, 3, 4, 5, 6, 7, 8, 9, ... (2 more)); sample 2 at t = 0.5 s: position "
        "error beyond abort.position_error 0; their logs: --logs failures, one alone: --export-sample 2")
    ok = {**columns, "status": np.array(["ok"] * 12)}
    assert diverged_line(ok) is None
    summary = {"samples": 12, "flown": 12, "success_rate": 2 / 12, "success": "completed"}
    lines = format_sweep(summary, 1.0, ["t.csv"], columns=columns).splitlines()
    assert lines[-2].startswith("  diverged samples") and lines[-1] == "  written: t.csv"
    assert not any("diverged" in line for line in format_sweep(summary, 1.0, ["t.csv"]).splitlines())


def test_a_delay_off_the_step_grid_suggests_the_two_nearest_it_takes():
    """`controller.delay: 0.0105` said '10.5 steps' without the delays it would take, as duration does."""
    import pytest

    from planquad.errors import ScenarioError

    for timestep, delay, near in ((0.001, 0.0105, ("0.01", "0.011")), (0.001, 0.0004, ("0.0", "0.001")),
                                  (0.0007, 0.01, ("0.0098", "0.0105"))):
        text = f"timestep: {timestep}\nduration: 1.4\ncontroller:\n  delay: {delay}\n"
        with pytest.raises(ScenarioError) as error:
            planquad.parse_scenario(text, source="x.yaml")
        assert str(error.value).startswith("x.yaml:4: controller.delay: expected whole physics steps of ")
        assert str(error.value).endswith(f"; e.g. delay {near[0]} or {near[1]}")
        for value in near:                   # each one suggested is taken
            taken = planquad.parse_scenario(text.replace(f"delay: {delay}", f"delay: {value}"), source="x.yaml")
            assert taken.controller.delay == float(value)


def test_an_actuator_field_refused_by_the_vehicle_is_named_by_its_path_on_its_line():
    """It read 'plant.actuator: thrust_min: expected ...' on the block's line."""
    import pytest

    from planquad.errors import ScenarioError

    text = "plant:\n  actuator:\n    thrust_max: 4.0\n    thrust_min: 5.0\n"
    with pytest.raises(ScenarioError) as error:
        planquad.parse_scenario(text, source="x.yaml")
    assert str(error.value) == ("x.yaml:4: plant.actuator.thrust_min: expected 0 <= thrust_min < thrust_max = 4.0, "
                                "got 5.0")


def test_set_controller_rate_null_takes_the_flight_computer_rate_out():
    """A flight-computer file could not be flown at every physics step by --set: sensors=null and
    estimator=null were taken, controller.rate=null refused ('expected a number > 0, got null')."""
    from conftest import REPO

    base = planquad.load_scenario(REPO / "scenarios" / "flight_computer.yaml")
    off = base.with_overrides({"controller.rate": None, "controller.delay": 0, "sensors": None, "estimator": None})
    assert base.flight_computer is not None and off.flight_computer is None
    assert base.controller.sampling == "step" and off.controller.sampling == "continuous"   # every RK4 stage
    given, omitted = (planquad.parse_scenario(text, source="x.yaml").controller
                      for text in ("controller: {rate: null}\n", "controller: {}\n"))
    assert given == omitted


def test_verify_names_the_earliest_differing_step_and_a_command_not_the_laws(tmp_path):
    """A gym episode with a residual failed verify at 'step 1: x[2] logged ...' though its command
    already differed at step 0 (the first field in a block of 1,000 steps was named, not the first
    step), and nothing said the commands were not the law's (docs/gym.md: the policy is not in the log)."""
    import dataclasses
    import subprocess
    import sys

    import numpy as np

    import planquad.gym
    from planquad.experiments.replay import first_difference

    (tmp_path / "s.yaml").write_text("duration: 0.2\n")
    steps = planquad.fly(planquad.load_scenario(tmp_path / "s.yaml")).steps
    later_x, earlier_u = steps.x.copy(), steps.u.copy()
    later_x[7, 2] += 1e-9
    earlier_u[3, 1] += 1e-9
    moved = dataclasses.replace(steps, x=later_x, u=earlier_u)
    assert first_difference(moved, steps).startswith(f"step 3 (t = 0.0030 s): u[1] logged {float(earlier_u[3, 1])!r}")
    assert "the command is not: it is not what the scenario's law computes" in first_difference(moved, steps)
    only_x = dataclasses.replace(steps, x=later_x)
    assert first_difference(only_x, steps) == (f"step 7 (t = 0.0070 s): x[2] logged {float(later_x[7, 2])!r}, "
                                               f"re-simulated {float(steps.x[7, 2])!r}")
    assert first_difference(steps, steps) is None

    env = planquad.gym.TrackEnv(planquad.load_scenario(tmp_path / "s.yaml").replace(duration=0.05),
                                residual=True, log_dir=tmp_path)
    env.reset(seed=0)
    while not any(env.step(np.full(2, 0.01, dtype=np.float32))[2:4]):
        pass
    env.close()
    done = subprocess.run([sys.executable, "-m", "planquad.cli", "replay", "episode-0000.mcap", "--verify"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and done.stderr.count("\n") == 1, done.stderr
    assert "not reproduced: step 0 (t = 0.0000 s): u[0] logged" in done.stderr
    assert "(a gym agent's episode, whose policy is not in the log: docs/gym.md; or a law whose code changed)" \
        in done.stderr


def test_an_argument_too_many_names_the_command_and_what_it_takes():
    """`planquad compare a.mcap b.mcap -o x` printed the top level's 'usage: planquad [-h] COMMAND ...'
    and 'unrecognized arguments: b.mcap', nothing of compare's."""
    import subprocess
    import sys

    def stderr(*words):
        done = subprocess.run([sys.executable, "-m", "planquad.cli", *words], capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 2
        return done.stderr

    assert stderr("compare", "a.mcap", "b.mcap", "-o", "x") == (
        "planquad compare: error: unrecognized arguments: b.mcap (it takes one SCENARIO and its options: planquad "
        "compare --help; to compare runs already flown, planquad plot or report LOG...)\n")
    assert stderr("replay", "a.mcap", "--bogus") == (
        "planquad replay: error: unrecognized arguments: --bogus (it takes one LOG and its options: planquad "
        "replay --help)\n")


def test_a_retimed_scenario_says_so_in_its_description():
    """unflyable.yaml re-timed kept 'A circle too fast for gravity: refused by check and run', which
    its flyable re-timed file is not."""
    from conftest import REPO

    report = planquad.retime(planquad.load_scenario(REPO / "scenarios" / "unflyable.yaml"))
    assert report.scenario.description == (
        f"A circle too fast for gravity: refused by check and run (re-timed by planquad check --retime: "
        f"{report.chosen.kind}, {report.chosen.ratio:.4f}x the duration)")
    assert planquad.check(report.scenario).flyable
