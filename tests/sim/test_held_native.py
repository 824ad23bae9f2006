"""The MPC's held steps in the flight computer's C loop (planquad.sim.native.held) against the
Python loop they replace (SampledLoop._python_steps around RunningFlightComputer.step), bit for bit.

Random Case B variants flown by the MPC: rotor limits active or not, control rates and delays,
horizons, both solvers, the thrust-rate and attitude limits, sensors with the EKF, disturbances
(wind, white force, sensor noise, a rotor loss), samples aborted mid-block, S = 1 and sweeps of a
few plants of their own mass and inertia, blocks cut anywhere, with and without records, MuJoCo
raising inside mj_step: every record, signal, verdict,
metric, solve count and the running state compared as int64 views; the C loop's per-step form
(loop=False) and its fused threads too; a log it writes verifies (replay re-simulates it in the
Python loop, record for record).
"""

import numpy as np
import pytest
from twins import assert_same_runs, resumed_in_the_other_path
from twins import bits as _bits

from planquad.errors import ControllerError
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.sampled import SampledLoop

CASE_B = ("trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}\n"
          "model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}\n")


def _random_scenario(rng):
    rate = int(rng.choice([100, 200, 50]))
    divisor = 1000 // rate
    delay = int(rng.integers(0, 2 * divisor + 1)) if rng.random() < 0.6 else 0
    limit = rng.choice(["0.3", "0.45", None], p=[0.5, 0.2, 0.3])      # 0.3 N: active from the start
    actuator = "time_constant: 0.001, gain: 0.995" + (f", thrust_min: 0.0, thrust_max: {limit}" if limit else "")
    options = [f"horizon: {int(rng.integers(3, 16))}", f"rate: {rate}", f"delay: {delay * 0.001!r}",
               "Q: [10, 10, 10, 10, 10, 10]", "R: [1, 1]"]
    if rng.random() < 0.25:
        options.append("solver: osqp")
    if rng.random() < 0.25:
        options.append("thrust_rate_limit: 20.0")
    if rng.random() < 0.2:
        options.append("attitude_limit: 0.6")
    lines = [f"duration: {float(rng.choice([0.3, 0.45]))}", CASE_B.rstrip(),
             f"plant: {{mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {{{actuator}}}}}",
             f"controller: {{feedback: mpc, {', '.join(options)}}}"]
    if rng.random() < 0.35:
        lines.append("sensors: {position: {rate: 100, std: [0.002, 0.002], seed: 1}, "
                     "rate: {rate: 500, std: 0.004, bias: 0.002, bias_walk: 0.01, seed: 3}}")
        if rng.random() < 0.6:
            lines.append("estimator: {type: kalman, rotor_time_constant: 0.001}")
    disturbances = []
    if rng.random() < 0.4:
        disturbances.append("{type: wind, force: [0.02, -0.01]}")
    if rng.random() < 0.3:
        disturbances.append(f"{{type: white_force, std: [0.01, 0.01], seed: {int(rng.integers(0, 50))}}}")
    if rng.random() < 0.3:
        disturbances.append("{type: sensor_noise, std: [0.001, 0.002, 0.001, 0.002, 0.001, 0.003], seed: 4}")
    if rng.random() < 0.2:
        disturbances.append("{type: rotor_loss, rotor: 1, fraction: 0.2, at: 0.137}")
    if disturbances:
        lines.append(f"disturbances: [{', '.join(disturbances)}]")
    if rng.random() < 0.25:             # a bound some samples cross mid-block: aborted there
        lines.append(f"abort: {{position_error: {float(rng.uniform(0.001, 0.004))!r}}}")
    text = "\n".join(lines) + "\n"
    return parse_scenario(text, source="random.yaml", defaults=default_vehicle()), text


def _plants(s, law, rng, S):
    """S plants: the scenario's, then variants of their own mass and inertia (a sweep's)."""
    plants = [plant_for(s, law, artefacts=False)]
    for _ in range(S - 1):
        variant = s.with_overrides({"plant.mass": float(rng.uniform(0.45, 0.55)),
                                    "plant.inertia": float(rng.uniform(1.5, 1.9))})
        plants.append(plant_for(variant, law, artefacts=False))
    return plants


def _fly(s, law, plants, x0, *, native, loop=None, record=True, block_steps=2000, nthread=1, per_thread=None):
    S = len(plants)
    run = SampledLoop(plants, law, x0, max_position_error=min(0.5, s.abort_position_error),
                      disturbances=[s.disturbances] * S, native=native,
                      record=record, loop=loop, nthread=nthread)
    if per_thread is not None:
        run.loop.set_threads(nthread, per_thread=per_thread)
    blocks = []

    def keep(b):
        if b.x is not None:
            blocks.append([a.copy() for a in (b.x, b.u, b.cmd, b.thrust, b.saturated, b.alive, b.signals)])
    error = None
    try:
        run.run(s.n_steps, keep, block_steps=block_steps)
    except ControllerError as failed:       # a filter's failure: both paths at the same step
        error = str(failed)
    return run, blocks, error


def _same(a, b, text):
    (run_a, blocks_a, error_a), (run_b, blocks_b, error_b) = a, b
    assert error_a == error_b, text
    assert_same_runs(run_a, run_b, text)
    np.testing.assert_array_equal(run_a.law.inner.solve_counts.values, run_b.law.inner.solve_counts.values)
    if not blocks_a:         # a sweep's C loop keeps nothing per step (checked by the caller)
        return
    assert len(blocks_a) == len(blocks_b), text
    for x, y in zip(blocks_a, blocks_b):
        for field, u, v in zip(("x", "u", "cmd", "thrust", "saturated", "alive", "signals"), x, y):
            np.testing.assert_array_equal(_bits(u), _bits(v), err_msg=f"{field}\n{text}")


@pytest.mark.parametrize("seed", range(16))
def test_the_held_steps_in_c_are_the_python_loop_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    s, text = _random_scenario(rng)
    law = law_for(s)
    S = 1 if seed % 2 == 0 else int(rng.integers(2, 4))
    plants = _plants(s, law, rng, S)
    x0 = initial_state(s) + rng.normal(0, 0.01, (S, 6)) * (rng.random() < 0.6)
    block_steps = int(rng.integers(37, 400))
    record = seed % 5 != 4
    held = _fly(s, law, plants, x0, native=None, record=record, block_steps=block_steps)
    python = _fly(s, law, plants, x0, native=False, record=record, block_steps=block_steps)
    assert type(held[0].native).__name__ == "HeldFlightBatchLaw" and held[0].loop is not None, text
    assert python[0].native is None
    assert len(held[1]) == (len(python[1]) if record else 0) and len(python[1]) > 0, text
    _same(held, python, text)
    if seed % 4 == 1:       # the C step one Python call a physics step (PLANQUAD_STEP_LOOP=python)
        _same(_fly(s, law, plants, x0, native=None, loop=False, record=record, block_steps=block_steps), python, text)


@pytest.mark.parametrize("seed", [3, 7])
def test_the_fused_threads_stop_at_every_tick_and_give_the_same_bits(seed):
    """S = 5 over 3 threads (a thread's share down to one sample): the fused loop stops at each
    control step for the law (planquad_loop_run's flight_steps) as the single-threaded one does."""
    rng = np.random.default_rng(seed)
    s, text = _random_scenario(rng)
    law = law_for(s)
    plants = _plants(s, law, rng, 5)
    x0 = initial_state(s) + rng.normal(0, 0.01, (5, 6))
    fused = _fly(s, law, plants, x0, native=None, block_steps=173, nthread=3, per_thread=1)
    _same(fused, _fly(s, law, plants, x0, native=False, block_steps=173), text)


def test_case_b_mpc_held_in_c_is_the_python_loop():
    """The shipped scenario (rotors limited to 0.3 N: the limits active from t = 0), 2 s, and with
    20 ms of delay."""
    from planquad import load_scenario

    for delay in (0.0, 0.02):
        s = load_scenario("scenarios/case_b_mpc.yaml").with_overrides({"duration": 2.0, "controller.delay": delay})
        law = law_for(s)
        plants = [plant_for(s, law, artefacts=False)]
        held = _fly(s, law, plants, initial_state(s), native=None)
        python = _fly(s, law, plants, initial_state(s), native=False)
        assert (held[1][0][2] == 0.3).any()         # a rotor at its limit (the MPC's commands stay in range)
        _same(held, python, f"case_b_mpc, delay {delay}")


def test_a_checkpoint_goes_on_in_the_other_path_bit_for_bit():
    s = parse_scenario(CASE_B + "duration: 0.5\nplant: {actuator: {thrust_min: 0.0, thrust_max: 0.3}}\n"
                       "controller: {feedback: mpc, horizon: 8, rate: 100, delay: 0.013}\n",
                       source="s.yaml", defaults=default_vehicle())
    law = law_for(s)
    plants = [plant_for(s, law, artefacts=False)]
    whole = _fly(s, law, plants, initial_state(s), native=False, block_steps=100)
    for first, then in ((None, False), (False, None)):
        resumed = resumed_in_the_other_path(plants, law, initial_state(s), [s.disturbances], first=first,
                                            then=then, n_steps=s.n_steps, block_steps=100, max_position_error=0.5)
        for name in ("sum_sq", "max_abs", "final", "peak", "steps"):
            np.testing.assert_array_equal(_bits(getattr(resumed.stats, name)), _bits(getattr(whole[0].stats, name)))


def test_a_log_written_with_the_held_steps_in_c_verifies(tmp_path):
    """Written by the C loop (summary.law stays "python": the MPC ran in Python); verify re-simulates
    it (on the held path too) and finds every record equal."""
    from planquad import load_scenario
    from planquad.experiments.replay import verify
    from planquad.experiments.run import run_loaded
    from planquad.logs.reader import open_log, read_log

    s = load_scenario("scenarios/case_b_mpc.yaml").with_overrides(
        {"duration": 1.0, "controller.delay": 0.01, "log": str(tmp_path / "s.mcap"),
         "disturbances": [{"type": "white_force", "std": [0.01, 0.01], "seed": 5}]})
    result = run_loaded(s, fly_unflyable=True)
    assert result.outcome.status == "completed" and result.outcome.law == "python"
    log = read_log(s.log)
    assert log.summary["law"] == "python" and log.summary["mpc"]["solves"] == 100
    assert verify(s.log, open_log(s.log)).endswith("every other record equal to the log this run writes")


def test_what_stays_in_python_says_why():
    from planquad.sim.native.held import not_held_because

    s = parse_scenario(CASE_B + "duration: 0.1\ncontroller: {rate: 100, gain: discrete, delay: 0.01}\n",
                       source="s.yaml", defaults=default_vehicle())
    law = law_for(s)
    running = law.bind([None], initial_state(s)[None])
    assert "held_between_ticks" in not_held_because(running)
    assert not_held_because(law) == "not a flight computer"


@pytest.mark.parametrize("step_loop", [None, "python"])
def test_a_mujoco_error_in_a_held_step_is_one_line(tmp_path, step_loop):
    """MuJoCo raising inside mj_step (a model_file whose stack overflows) under the MPC: one line,
    exit 2, from the C loop and from its per-step form, as for the built-in law."""
    import os
    import subprocess
    import sys

    from sim.test_mujoco_error_in_step import MODEL, _one_line

    (tmp_path / "small_stack.xml").write_text(MODEL)
    (tmp_path / "s.yaml").write_text("name: s\nduration: 0.2\nmodel_file: small_stack.xml\n"
                                     "controller: {feedback: mpc, rate: 100, horizon: 5}\nlog: s.mcap\n")
    env = {k: v for k, v in os.environ.items() if k != "PLANQUAD_STEP_LOOP"}
    if step_loop:
        env["PLANQUAD_STEP_LOOP"] = step_loop
    result = subprocess.run([sys.executable, "-c", "import sys; from planquad.cli import main; sys.exit(main())",
                             "run", "s.yaml"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
                            check=False)
    _one_line(result)
