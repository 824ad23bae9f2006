"""The flight computer's loop in C (planquad/sim/native/avionics.c) against its Python reference
(planquad.avionics.flight_computer.RunningFlightComputer in SampledLoop._python_steps), bit for bit.

Random control rates, delays, sensor sets (rates, σ, biases, bias walks, seeds, per sample),
initial states, integral action, sensor noise and saturating rotors, S = 1 and S > 1, blocks cut
anywhere: every record and every signal compared as int64 views; whole runs of the shipped
flight-computer scenarios native against Python; a native-written log replays with --verify.
"""

import numpy as np
import pytest

from planquad.avionics.sensors import Channel, Sensors
from planquad.errors import NativeUnavailable
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad import load_scenario
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.sampled import SampledLoop
from twins import assert_same_runs, bits as _bits, resumed_in_the_other_path

RATES = (1000, 500, 250, 200, 100, 50)


def _channel_text(rng, name):
    n = 2 if name == "position" else 1
    parts = [f"rate: {rng.choice(RATES)}"] if rng.random() < 0.8 else []
    vector = lambda scale: (f"[{', '.join(str(float(v)) for v in rng.uniform(0, scale, n))}]" if n == 2  # noqa: E731
                            else str(float(rng.uniform(0, scale))))
    parts.append(f"std: {vector(0.01)}")
    if rng.random() < 0.6:
        parts.append(f"bias: {vector(0.005)}")
    if rng.random() < 0.6:
        parts.append(f"bias_walk: {vector(0.05)}")
    parts.append(f"seed: {int(rng.integers(0, 1000))}")
    return f"{name}: {{{', '.join(parts)}}}"


def _random_scenario(rng):
    rate = int(rng.choice(RATES))
    divisor = 1000 // rate
    delay = int(rng.integers(0, 3 * divisor + 2))
    lines = ["duration: 0.6", "plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, "
             f"actuator: {{time_constant: 0.001, gain: 0.995{', thrust_max: 0.45' if rng.random() < 0.3 else ''}}}}}",
             f"controller: {{rate: {rate}, delay: {delay * 0.001!r}, integral: {str(rng.random() < 0.4).lower()}}}"]
    names = [n for n in ("position", "attitude", "rate") if rng.random() < 0.7]
    if names:
        lines.append("sensors:")
        lines += [f"  {_channel_text(rng, n)}" for n in names]
    if names and rng.random() < 0.5:
        options = [f"gyro_bias: {str(rng.random() < 0.7).lower()}"]
        if rng.random() < 0.5:
            options.append("model_error: true")
        if rng.random() < 0.5:
            options.append("rotor_time_constant: 0.001")
        if rng.random() < 0.3:
            options.append("process_noise_density: [2.0e-6, 1.0e-5, 1.0e-6]")
        lines.append(f"estimator: {{type: kalman, {', '.join(options)}}}")
    if rng.random() < 0.4:
        lines.append("disturbances:\n  - {type: sensor_noise, std: [0.001, 0.002, 0.001, 0.002, 0.001, 0.003], "
                     f"seed: {int(rng.integers(0, 100))}}}\n  - {{type: wind, force: [0.02, -0.01]}}")
    text = "\n".join(lines) + "\n"
    return parse_scenario(text, source="random.yaml", defaults=default_vehicle()), text


def _sample_sensors(rng, sensors, S):
    """S variants of the design's sensors: their own σ, bias, walk and seed (the same rates)."""
    if sensors is None:
        return None
    out = []
    for i in range(S):
        channels = {}
        for name, c in sensors.channels().items():
            scale = rng.uniform(0.5, 2.0)
            channels[name] = Channel(std=tuple(v * scale for v in c.std), rate=c.rate,
                                     bias=tuple(v * rng.uniform(-2, 2) for v in c.bias),
                                     bias_walk=tuple(v * scale for v in c.bias_walk), seed=c.seed + 7 * i)
        out.append(Sensors(**channels))
    return out


def _fly(plants, law, x0, disturbances, sensors, *, native, record, n_steps, block_steps):
    loop = SampledLoop(plants, law, x0, max_position_error=1.0, disturbances=disturbances, native=native,
                       record=record, sensors=sensors)
    blocks = []

    def keep(b):
        if b.x is not None:
            blocks.append([b.x.copy(), b.u.copy(), b.cmd.copy(), b.thrust.copy(), b.alive.copy(),
                           b.signals.copy()])
    loop.run(n_steps, keep, block_steps=block_steps)
    return loop, blocks


@pytest.mark.parametrize("seed", range(24))
def test_the_native_loop_is_the_python_flight_computer_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    s, text = _random_scenario(rng)
    law = law_for(s)
    S = 1 if seed % 3 == 0 else int(rng.integers(2, 5))
    plants = [plant_for(s, law, artefacts=False) for _ in range(S)]
    x0 = initial_state(s) + rng.normal(0, 0.02, (S, 6)) * (rng.random() < 0.7)
    sensors = _sample_sensors(rng, s.sensors, S)
    block_steps = int(rng.integers(37, 400))
    record = seed % 4 != 3
    runs = {native: _fly(plants, law, x0, [s.disturbances] * S, sensors, native=native, record=record,
                         n_steps=s.n_steps, block_steps=block_steps) for native in (True, False)}
    (loop_n, blocks_n), (loop_p, blocks_p) = runs[True], runs[False]
    assert loop_n.native is not None and loop_p.native is None, text
    # Metrics and the running state the C loop hands back (checkpoints): the Python loop's, bit for bit.
    assert_same_runs(loop_n, loop_p, text)
    # A sweep's native loop keeps nothing per step (the Python loop records all the same).
    assert len(blocks_n) == (len(blocks_p) if record else 0)
    assert len(blocks_p) == len(range(0, s.n_steps, block_steps))
    for a, b in zip(blocks_n, blocks_p):
        for field, x, y in zip(("x", "u", "cmd", "thrust", "alive", "signals"), a, b):
            np.testing.assert_array_equal(_bits(x), _bits(y), err_msg=f"{field}\n{text}")


def test_a_checkpoint_taken_native_goes_on_in_python_and_back_bit_for_bit():
    s = parse_scenario("duration: 0.5\ncontroller: {rate: 200, delay: 0.007}\n"
                       "sensors: {position: {rate: 100, std: [0.003, 0.002], bias_walk: [0.01, 0.02], seed: 3},"
                       " rate: {rate: 500, std: 0.004, bias: 0.002, bias_walk: 0.03, seed: 4}}\n",
                       source="s.yaml", defaults=default_vehicle())
    law = law_for(s)
    plants = [plant_for(s, law, artefacts=False) for _ in range(2)]
    whole, _ = _fly(plants, law, initial_state(s), [s.disturbances] * 2, None, native=True, record=False,
                    n_steps=s.n_steps, block_steps=100)
    for first, then in ((True, False), (False, True)):
        resumed = resumed_in_the_other_path(plants, law, initial_state(s), [s.disturbances] * 2, first=first,
                                            then=then, n_steps=s.n_steps, block_steps=100, max_position_error=1.0,
                                            record=False)
        for name in ("sum_sq", "max_abs", "final", "steps"):
            np.testing.assert_array_equal(_bits(getattr(resumed.stats, name)), _bits(getattr(whole.stats, name)))


def test_what_stays_in_python_says_why():
    s = parse_scenario("duration: 0.1\ncontroller: {rate: 100, gain: discrete, delay: 0.01}\n",
                       source="s.yaml", defaults=default_vehicle())
    law = law_for(s)
    with pytest.raises(NativeUnavailable, match="discrete design"):
        SampledLoop([plant_for(s, law, artefacts=False)], law, initial_state(s), max_position_error=1.0,
                    disturbances=[s.disturbances], native=True)


@pytest.mark.parametrize("name", ["case_b_rates", "flight_computer"])
def test_shipped_flight_computer_scenarios_native_and_python_agree(name):
    s = load_scenario(f"scenarios/{name}.yaml").with_overrides({"duration": 2.0})
    law = law_for(s)
    plants = [plant_for(s, law, artefacts=False)]
    runs = {native: _fly(plants, law, initial_state(s), [s.disturbances], None, native=native, record=True,
                         n_steps=s.n_steps, block_steps=2000) for native in (True, False)}
    for a, b in zip(runs[True][1], runs[False][1]):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


def test_a_native_written_flight_computer_log_replays_bit_for_bit(tmp_path):
    """Sensors with a bias walk, the EKF with the gyro bias, the model error and the rotors' lag,
    100 Hz, 10 ms late, in a white force: written by the native loop, verified by re-simulation."""
    from planquad.experiments.replay import verify
    from planquad.experiments.run import run_loaded
    from planquad.logs.reader import open_log, read_log

    s = parse_scenario(
        "duration: 0.4\ncontroller: {rate: 100, delay: 0.01}\n"
        "sensors: {position: {rate: 100, std: [0.002, 0.002], seed: 1}, attitude: {rate: 500, std: 0.002, seed: 2},"
        " rate: {rate: 500, std: 0.005, bias: 0.002, bias_walk: 0.001, seed: 3}}\n"
        "estimator: {type: kalman, model_error: true, rotor_time_constant: 0.001}\n"
        "plant: {actuator: {time_constant: 0.001, gain: 0.995}}\n"
        "disturbances: [{type: white_force, std: [0.01, 0.01], seed: 5}]\n",
        source="s.yaml", defaults=default_vehicle()).with_overrides({"log": str(tmp_path / "s.mcap")})
    assert law_for(s).native
    run_loaded(s)
    log = read_log(s.log)
    assert log.summary["law"] == "native"
    assert np.isfinite(log.signal("nees")).all() and log.signal("estimate_thrust_scale")[-1] != 1.0
    assert verify(s.log, open_log(s.log)).startswith(f"{s.log}: verified")


@pytest.mark.parametrize("seed", [1, 10, 12])
def test_the_native_loop_split_over_threads_gives_the_same_bits(seed):
    """Each sample's work is its own: split over 3 threads (a thread's share down to 1 sample),
    the loop gives the Python loop's records, signals and metrics."""
    rng = np.random.default_rng(seed)
    s, text = _random_scenario(rng)
    law = law_for(s)
    S = 7
    plants = [plant_for(s, law, artefacts=False) for _ in range(S)]
    x0 = initial_state(s) + rng.normal(0, 0.02, (S, 6))
    sensors = _sample_sensors(rng, s.sensors, S)
    runs = {}
    for native in (True, False):
        loop = SampledLoop(plants, law, x0, max_position_error=1.0, disturbances=[s.disturbances] * S,
                           native=native, sensors=sensors, nthread=3)
        if native:
            loop.native.set_threads(3, per_thread=1)
        blocks = []
        loop.run(s.n_steps, lambda b: blocks.append([b.x.copy(), b.cmd.copy(), b.signals.copy()]), block_steps=250)
        runs[native] = loop, blocks
    for a, b in zip(runs[True][1], runs[False][1]):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(_bits(x), _bits(y), err_msg=text)
    for name in ("sum_sq", "max_abs", "peak", "steps"):
        np.testing.assert_array_equal(_bits(getattr(runs[True][0].stats, name)),
                                      _bits(getattr(runs[False][0].stats, name)))


def test_the_native_loop_with_aerodynamics_and_motors_is_the_python_one():
    """scenarios/air_and_motors.yaml (wind, turbulence, a gust, aerodynamics, motors with a speed)
    flown by a 100 Hz computer, 10 ms late, from sensors through the EKF: the aerodynamics and the
    motors take the command the computer applies, in either loop, bit for bit."""
    s = load_scenario("scenarios/air_and_motors.yaml").with_overrides({
        "duration": 0.5, "controller.rate": 100, "controller.delay": 0.01,
        "sensors": {"position": {"rate": 100, "std": [0.002, 0.002], "seed": 1},
                    "rate": {"rate": 500, "std": 0.005, "bias": 0.002, "seed": 3}},
        "estimator": {"type": "kalman"}})
    law = law_for(s)
    plants = [plant_for(s, law, artefacts=False)]
    runs = {}
    for native in (True, False):
        loop = SampledLoop(plants, law, initial_state(s), max_position_error=10.0, disturbances=[s.disturbances],
                           native=native)
        blocks = []
        loop.run(s.n_steps, lambda b: blocks.append([b.x.copy(), b.cmd.copy(), b.thrust.copy(), b.signals.copy(),
                                                     b.aero.copy(), b.motor.copy()]), block_steps=200)
        assert (loop.native is not None) == native
        runs[native] = blocks
    for a, b in zip(runs[True], runs[False]):
        for name, x, y in zip(("x", "cmd", "thrust", "signals", "aero", "motor"), a, b):
            np.testing.assert_array_equal(_bits(x), _bits(y), err_msg=name)
