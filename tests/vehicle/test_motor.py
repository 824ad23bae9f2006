"""Motors with a speed (planquad.vehicle.motor): the numpy reference against its C twin bit for bit,
the engines' rotor speed against the closed-form step response and scipy's solve_ivp, the sampled
engine's held step against the exact discretisation, and the small-signal lag about hover."""

import math

import numpy as np
import pytest

import planquad
from planquad.errors import NativeUnavailable
from planquad.vehicle.motor import Battery, Motor, MotorParams, motor_step

CRAZYFLIE = Motor(time_constant=0.072, thrust_coefficient=4.6e-8, torque_coefficient=1.56e-9,
                  speed_min=0.0, speed_max=2500.0)


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def test_motor_step_twin_is_bit_for_bit():
    native = pytest.importorskip("planquad.sim.native")
    try:
        native.load()
    except NativeUnavailable as error:
        pytest.skip(str(error))
    rng = np.random.default_rng(24)
    for trial in range(400):
        battery = None if trial % 2 else Battery(voltage=rng.uniform(3, 17), voltage_empty=rng.uniform(0, 2.9),
                                                 capacity=rng.uniform(1, 2000), efficiency=rng.uniform(0.3, 1))
        top = rng.uniform(100, 5000)
        motor = Motor(time_constant=rng.uniform(1e-3, 0.2), thrust_coefficient=10 ** rng.uniform(-9, -5),
                      torque_coefficient=10 ** rng.uniform(-11, -7), speed_min=rng.uniform(0, 0.3) * top,
                      speed_max=None if trial % 5 == 0 else top,
                      acceleration_max=None if trial % 3 == 0 else rng.uniform(10, 1e5), battery=battery)
        params = MotorParams.of(motor, held_over=None if trial % 4 else rng.uniform(1e-4, 1e-2))
        cmd = rng.normal(0.0, 2.0, 2) * motor.thrust_coefficient * top**2
        omega = rng.uniform(-10, 1.2 * top, 2)
        charge = rng.uniform(0, 1.3 * battery.capacity) if battery else 0.0
        if trial % 7 == 0:
            cmd[rng.integers(2)] = np.nan            # a non-finite command: fmax gives speed_min, both
        if trial % 11 == 0:
            cmd[:] = [0.0, -1.0]                     # none, and a negative one
        omega_cmd, omega_dot, thrust, _, row = motor_step(params, cmd[:, None], omega[:, None],
                                                         np.array([charge]) if battery else None)
        c = native.motor_once(params, cmd, omega, charge)
        for mine, theirs in zip((omega_cmd[:, 0], omega_dot[:, 0], thrust[:, 0], row[:, 0]), c):
            assert np.array_equal(bits(mine), bits(theirs)), (trial, mine, theirs)


def test_speed_command_and_limits():
    p = MotorParams.of(Motor(time_constant=0.05, thrust_coefficient=1e-6, speed_min=100.0, speed_max=1000.0,
                             acceleration_max=2000.0))
    cmd = np.array([[0.25, 4.0, -1.0, 1e-3]])          # ω_c 500, 2000 → 1000, 0 → 100, 31.6 → 100
    omega_cmd, omega_dot, thrust, _, _ = motor_step(p, cmd.reshape(2, 2), np.full((2, 2), 500.0))
    assert omega_cmd.ravel().tolist() == [500.0, 1000.0, 100.0, 100.0]
    assert omega_dot.ravel().tolist() == [0.0, 2000.0, -2000.0, -2000.0]      # (ω_c − ω)/τ, rate-limited
    assert np.allclose(thrust, 0.25)


def _fly_commands(thrust_of_t, motor: Motor, *, duration: float, timestep: float, sampling: str = "continuous",
                  first=None):
    """The rotor speeds a motor plant's engine gives for rotor thrust commands thrust_of_t(t) -> (2,)
    (first: the command at the first call, which sets the motors' initial steady speed)."""
    calls = []

    class Commands:
        def __init__(self, scenario):
            pass

        def __call__(self, t, x, z, reference):
            calls.append(t)
            value = first if first is not None and len(calls) == 1 else thrust_of_t(t)
            return np.asarray(value, dtype=float).reshape(1, 2)

    actuator = {"model": "motor", "time_constant": motor.time_constant,
                "thrust_coefficient": motor.thrust_coefficient, "torque_coefficient": motor.torque_coefficient,
                "speed_min": motor.speed_min}
    for name in ("speed_max", "acceleration_max"):
        if getattr(motor, name) is not None:
            actuator[name] = getattr(motor, name)
    scenario = planquad.load_scenario("scenarios/motors_crazyflie.yaml").replace(
        duration=duration, timestep=timestep, trajectory={"type": "hover", "position": [0.0, 1.0]},
        plant={"actuator": actuator}, controller={"sampling": sampling}, abort={"position_error": 1e6})
    result = planquad.fly(scenario, Commands(scenario))
    assert result.summary.outcome == "completed"
    return result


def test_step_response_is_the_closed_form():
    """From the steady speed of 0.10 N, the command steps to 0.20 N: ω(t) = ω_c + (ω_0 − ω_c) e^(−t/τ),
    and the thrust applied is k_T ω(t)² (the stage callback applies each stage's own ω)."""
    m = CRAZYFLIE
    result = _fly_commands(lambda t: [0.20, 0.20], m, duration=0.5, timestep=0.001, first=[0.10, 0.10])
    t = result.steps.t
    w0, wc = math.sqrt(0.10 / m.thrust_coefficient), math.sqrt(0.20 / m.thrust_coefficient)
    closed = wc + (w0 - wc) * np.exp(-t / m.time_constant)
    omega = result.steps.motor[:, :2]
    assert np.max(np.abs(omega - closed[:, None]) / closed[:, None]) < 1e-10
    assert np.max(np.abs(result.steps.thrust - m.thrust_coefficient * closed[:, None] ** 2)
                  / (m.thrust_coefficient * closed[:, None] ** 2)) < 1e-10
    assert np.array_equal(result.steps.motor[:, 2:4], np.full((len(t), 2), wc))      # ω_c = sqrt(T_c/k_T)
    assert np.allclose(result.steps.motor[:, 4], m.torque_coefficient * omega[:, 0] ** 2, rtol=1e-15)


def _solve_ivp(command, m: Motor, t, low=0.0, high=np.inf, alpha=np.inf):
    from scipy.integrate import solve_ivp

    def field(time, w):
        wc = np.clip(np.sqrt(np.maximum(command(time), 0.0) / m.thrust_coefficient), low, high)
        return np.clip((wc - w) / m.time_constant, -alpha, alpha)

    w0 = np.clip(np.sqrt(np.array(command(0.0)) / m.thrust_coefficient), low, high)
    return solve_ivp(field, (0.0, t[-1]), w0, method="DOP853", t_eval=t, rtol=1e-12, atol=1e-9,
                     max_step=2e-4).y.T


def test_motor_against_solve_ivp():
    """A smooth command within the limits: the continuous engine's ω (RK4 at 1 ms, the thrust of each
    stage's own ω) against scipy's solve_ivp of ω̇ = (ω_c − ω)/τ: 2.0e-9 relative at h = 1 ms, and
    fourth order (1.3e-10 at h = 0.5 ms)."""
    m = Motor(time_constant=0.03, thrust_coefficient=4.6e-8)

    def command(t):
        return [0.15 + 0.1 * math.sin(2 * math.pi * 3 * t), 0.15 - 0.05 * math.sin(2 * math.pi * 5 * t)]

    errors = []
    for h in (0.001, 0.0005):
        result = _fly_commands(command, m, duration=1.0, timestep=h)
        reference = _solve_ivp(command, m, result.steps.t)
        errors.append(np.max(np.abs(result.steps.motor[:, :2] - reference) / reference))
    assert errors[1] < 1e-9 and 12 < errors[0] / errors[1] < 20


def test_rate_limited_motor_against_solve_ivp():
    """A command sinusoid large enough that the speed limits and the acceleration limit both bind:
    the continuous engine's ω against scipy's solve_ivp of ω̇ = clamp((ω_c − ω)/τ, ±α). The clamps
    kink the field, where RK4 is second order: 1.6e-5 at 1 ms, so 1e-4 here."""

    m = Motor(time_constant=0.03, thrust_coefficient=4.6e-8, speed_min=600.0, speed_max=2500.0,
              acceleration_max=1.0e4)

    def command(t):
        return [0.15 + 0.15 * math.sin(2 * math.pi * 3 * t), 0.15 - 0.1 * math.sin(2 * math.pi * 5 * t)]

    result = _fly_commands(command, m, duration=1.0, timestep=0.001)
    assert (np.abs(np.diff(result.steps.motor[:, :2], axis=0) / 1e-3) > 0.999 * 1.0e4).any()   # it binds
    assert (result.steps.motor[:, 2:4] == 2500.0).any() and (result.steps.motor[:, 2:4] == 600.0).any()

    reference = _solve_ivp(command, m, result.steps.t, 600.0, 2500.0, 1.0e4)
    assert np.max(np.abs(result.steps.motor[:, :2] - reference) / reference) < 1e-4


def test_sampled_engine_holds_the_exact_step():
    """Sampled (controller.sampling: step): ω̇ is held over the step at (1 − e^(−h/τ))(ω_c − ω)/h, so
    ω lands on the exact solution for the held command at every step's end."""
    m = CRAZYFLIE
    h = 0.002
    result = _fly_commands(lambda t: [0.2 if t < 0.05 else 0.05, 0.12], m, duration=0.2, timestep=h,
                           sampling="step", first=[0.10, 0.12])
    omega = result.steps.motor[:, :2]
    wc = result.steps.motor[:, 2:4]
    decay = math.exp(-h / m.time_constant)
    exact = wc[:-1] + (omega[:-1] - wc[:-1]) * decay
    assert np.max(np.abs(omega[1:] - exact) / exact) < 1e-12
    assert np.array_equal(result.steps.thrust, m.thrust_coefficient * (omega * omega))   # held at the step start


@pytest.mark.parametrize("sampling", ["continuous"])
def test_small_signal_motor_is_the_first_order_lag(sampling):
    """About hover a motor is the paper's lag with T1 = τ_m, T2 = 1: δṪ = (δT_c − δT)/τ. The thrust of a
    motor and of that lag under hover + ε sin: they differ by O(ε²) (the square law), not O(ε)."""
    m = CRAZYFLIE
    hover = 0.147

    def thrust(plant_actuator, eps):
        def command(t):
            return [hover + eps * math.sin(2 * math.pi * 2 * t), hover - eps * math.sin(2 * math.pi * 3 * t)]
        scenario = planquad.load_scenario("scenarios/motors_crazyflie.yaml").replace(
            duration=1.0, trajectory={"type": "hover", "position": [0.0, 1.0]}, plant={"actuator": plant_actuator},
            controller={"sampling": sampling}, abort={"position_error": 1e6})

        class Commands:
            def __call__(self, t, x, z, reference):
                return np.asarray(command(t)).reshape(1, 2)
        return planquad.fly(scenario, Commands()).steps.thrust

    motor = {"model": "motor", "time_constant": m.time_constant, "thrust_coefficient": m.thrust_coefficient}
    lag = {"time_constant": m.time_constant}
    gaps = []
    for eps in (1e-2, 1e-3):
        first, second = thrust(motor, eps), thrust(lag, eps)
        swing = np.max(np.abs(second - second[0]))
        gaps.append(np.max(np.abs(first - second)))
        assert gaps[-1] < 0.05 * swing              # the same first-order response
    assert 80 < gaps[0] / gaps[1] < 120             # the difference is quadratic in the amplitude
