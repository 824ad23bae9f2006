"""`planquad run`'s table says when a flight computer flew the Python loop (gain: discrete runs
in Python, ~25x slower than the native loop): the user sees why the real-time factor dropped."""

import pathlib
import types

from planquad.cli.text import format_summary


def summary(law, gain, rate=100.0):
    error = {"max_abs": 0.0, "rms": 0.0, "final": 0.0, "unit": "m"}
    return {"scenario": "s", "outcome": "completed", "simulated_time": 1.0, "steps": 1000, "integrator": "RK4",
            "timestep": 0.001, "feedback": "lqr", "law": law, "real_time_factor": 0.1, "wall_time": 10.0,
            "controller": {"type": "tracking", "gain": gain, "rate": rate, "delay": 0.02},
            "error": {"X": error, "Z": error, "theta": error, "max_position_error": 0.0, "saturated_steps": 0},
            "warnings": []}


def table(s):
    return format_summary(types.SimpleNamespace(summary=s, log_path=pathlib.Path("logs/s.mcap")))


def test_a_discrete_flight_computer_says_it_flew_the_python_loop():
    text = table(summary("python", "discrete"))
    line = next(line for line in text.splitlines() if "flight computer" in line)
    assert "Python loop" in line and "gain: discrete" in line


def test_the_native_loop_and_a_run_without_a_computer_say_nothing():
    assert "flight computer" not in table(summary("native", "frozen"))
    assert "flight computer" not in table(summary("python", "frozen", rate=None) | {
        "controller": {"type": "tracking", "gain": "frozen", "rate": None, "delay": 0.0}})


def test_an_mpc_run_says_its_solves_run_in_python():
    """An MPC run's real-time factor fell 7x below the LQR's (3.8x against 26.7x, the same 0.5 kg
    figure-eight) with no word of why; its MPC line now says the QPs run in Python."""
    s = summary("python", "frozen") | {"feedback": "mpc", "mpc": {"solves": 1598, "horizon": 20, "fallbacks": 0,
                                                                   "mean_iterations": 49.78, "max_iterations": 225}}
    line = next(line for line in table(s).splitlines() if line.startswith("  MPC:"))
    assert line.startswith("  MPC: 1598 solves (horizon 20), 0 fallbacks to the LQR, OSQP iterations mean 49.78, max 225")
    assert "the MPC runs in Python, a QP every control period (the steps between in the flight computer's C loop)" in line
