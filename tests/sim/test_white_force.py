"""A white_force is held over each physics step in every engine: all four RK4 stages of step k
see draw k (regression: in the continuous engine the last stage, at t + h, read draw k + 1,
which the next step starts on: the step's force was (5/6) f_k + (1/6) f_{k+1}, lag-1
autocorrelation 5/26 = 0.19 and variance 26/36 = 0.72 σ²).

The continuous engine's callbacks (Python and native) are wrapped to record the force every
stage applies; the sampled engine is checked through the physics: at hover with no feedback
θ stays 0, so Ẍ = f_X/m, and a force held over step k changes Ẋ by exactly f_k h/m.
"""

import numpy as np
import pytest

import planquad.sim.continuous as continuous
from planquad.errors import ScenarioError
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.disturbances import WhiteForce
from planquad.sim.plant import default_vehicle
from planquad.sim.records import StepBlock
from planquad.sim.sampled import SampledLoop

SIGMA = 0.2                 # N
STEPS = 6000
TEXT = f"""
duration: {STEPS / 1000}
trajectory: {{type: hover}}
controller: {{feedback: none}}
disturbances:
  - {{type: wind, force: [0.01, 0.0]}}
  - {{type: white_force, std: [{SIGMA}, {SIGMA}], seed: 3}}
"""
# Over STEPS steps, the sample variance of unit-variance draws is within 4σ = 4·sqrt(2/n) of 1,
# their lag-1 autocorrelation within 4/sqrt(n) of 0.
VARIANCE_BAND = 4 * np.sqrt(2 / STEPS)
CORRELATION_BAND = 4 / np.sqrt(STEPS)


def _scenario(text=TEXT, **kw):
    return parse_scenario(text, source="white.yaml", defaults=default_vehicle(), **kw)


_MAKE_CALLBACK = continuous.make_callback


class _Recording:
    """A continuous-engine callback that records (time, F_X, F_Z) after every stage."""

    def __init__(self, inner, body: int):
        self.inner, self.stages = inner, []
        function = inner.function

        def recorded(model, data):
            if inner.kind == "native":
                function(model._address, data._address)
            else:
                function(model, data)
            self.stages.append((data.time, *data.xfrc_applied[body, [0, 2]]))

        self.function = recorded

    def __getattr__(self, name):
        return getattr(self.inner, name)


def _stage_forces(scenario, native: bool, monkeypatch) -> tuple[np.ndarray, StepBlock]:
    """Every stage's (t, F_X, F_Z), shape (4·steps, 3), and the steps, of a continuous run."""
    law = law_for(scenario)
    plant = plant_for(scenario, law)
    made = []

    def wrapped(plant, law, capacity, *, native=None, **kw):
        made.append(_Recording(_MAKE_CALLBACK(plant, law, capacity, native=native, **kw), plant.model.body("vehicle").id))
        return made[-1]

    monkeypatch.setattr(continuous, "make_callback", wrapped)
    blocks = []
    outcome = continuous.simulate(plant, law, n_steps=scenario.n_steps, x0=initial_state(scenario),
                                  max_position_error=100.0, sink=blocks.append, native=native,
                                  disturbances=scenario.disturbances, block_steps=700)
    assert outcome.status == "completed" and outcome.law == ("native" if native else "python")
    return np.array(made[0].stages), StepBlock.concat(blocks)


def _white(scenario) -> WhiteForce:
    return next(d for d in scenario.disturbances.items if isinstance(d, WhiteForce))


def _effective(stages: np.ndarray) -> np.ndarray:
    """The force each step integrates, RK4's weights on its four stages: (steps, 2)."""
    f = stages[:, 1:].reshape(-1, 4, 2)
    return (f[:, 0] + 2 * f[:, 1] + 2 * f[:, 2] + f[:, 3]) / 6


def _variance_and_lag1(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = f - f.mean(axis=0)
    return f.var(axis=0), (f[1:] * f[:-1]).mean(axis=0) / f.var(axis=0)


@pytest.mark.parametrize("native", [False, True])
def test_every_rk4_stage_of_a_step_sees_that_steps_draw(native, monkeypatch):
    scenario = _scenario()
    stages, _ = _stage_forces(scenario, native, monkeypatch)
    h = scenario.timestep
    assert len(stages) == 4 * STEPS
    times = stages[:, 0].reshape(-1, 4)
    np.testing.assert_allclose(times - h * np.arange(STEPS)[:, None], np.broadcast_to(h * np.array([0, 0.5, 0.5, 1.0]), times.shape), atol=1e-9)
    draws = _white(scenario).at(h * np.arange(STEPS)) + np.array([0.01, 0.0])      # wind + draw k
    f = stages[:, 1:].reshape(-1, 4, 2)
    for stage in range(4):
        np.testing.assert_array_equal(f[:, stage], draws, err_msg=f"stage {stage + 1}")
    variance, lag1 = _variance_and_lag1(_effective(stages))
    np.testing.assert_allclose(variance / SIGMA**2, 1.0, atol=VARIANCE_BAND)
    np.testing.assert_allclose(lag1, 0.0, atol=CORRELATION_BAND)


def test_python_and_native_stage_forces_and_steps_agree_bit_for_bit(monkeypatch):
    scenario = _scenario(TEXT.replace(f"duration: {STEPS / 1000}", "duration: 1.5")
                         .replace("controller: {feedback: none}", "plant: {mass: 0.5, inertia: 1.7}"))
    python, steps_p = _stage_forces(scenario, False, monkeypatch)
    native, steps_n = _stage_forces(scenario, True, monkeypatch)
    assert python.view(np.int64).tobytes() == native.view(np.int64).tobytes()
    for name in ("x", "u", "thrust_cmd"):
        assert getattr(steps_p, name).view(np.int64).tobytes() == getattr(steps_n, name).view(np.int64).tobytes()


def test_logs_of_0_5_0_keep_the_old_last_stage(monkeypatch):
    """Parsed as a 0.5.0 log's scenario, the last stage reads the next draw again (what its
    logs hold, tests/data/releases/v050_white_force.mcap): the measured figures of the bug."""
    scenario = _scenario(writer="0.5.0")
    assert not _white(scenario).held_in_step
    stages, _ = _stage_forces(scenario, True, monkeypatch)
    variance, lag1 = _variance_and_lag1(_effective(stages))
    np.testing.assert_allclose(variance / SIGMA**2, 26 / 36, atol=VARIANCE_BAND)
    np.testing.assert_allclose(lag1, 5 / 26, atol=CORRELATION_BAND)


@pytest.mark.parametrize("native", [False, True])
def test_the_sampled_engine_holds_the_draw_over_the_step(native):
    """θ ≈ 0 at hover without feedback: (Ẋ_{k+1} − Ẋ_k)·m/h is the force step k integrated."""
    scenario = _scenario(TEXT.replace("controller: {feedback: none}",
                                      "controller: {feedback: none, sampling: step}"))
    law = law_for(scenario)
    plant = plant_for(scenario, law, artefacts=False)
    loop = SampledLoop([plant], law, initial_state(scenario), max_position_error=100.0,
                       disturbances=[scenario.disturbances], native=native)
    xs = []
    assert loop.run(scenario.n_steps, lambda block: xs.append(block.x[:, 0].copy())) == "completed"
    x = np.concatenate(xs)
    assert np.abs(x[:, 4]).max() < 1e-12      # θ stays 0 but for the mixer's rounding
    applied = np.diff(x[:, 1]) * scenario.plant.mass / scenario.timestep
    h = scenario.timestep
    expected = _white(scenario).at(h * np.arange(STEPS - 1))[:, 0] + 0.01
    np.testing.assert_allclose(applied, expected, rtol=0, atol=1e-9)


AERO = """
duration: 1.0
trajectory: {type: hover, position: [0.0, 2.0]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.00368, arm: 0.17}
plant:
  actuator: {time_constant: 0.02, thrust_max: 6.0}
aerodynamics: {preset: half_kg}
wind: {mean: [3.0, 0.0]}
disturbances:
  - {type: white_force, std: [0.3, 0.3], seed: 8}
"""


def test_with_aerodynamics_the_held_draw_is_added_to_the_wrench_alike_in_python_and_c(monkeypatch):
    """The aerodynamic callbacks write force + wrench at every stage: the stage's force is the
    held one there too (the wrench itself differs from stage to stage)."""
    scenario = _scenario(AERO)
    python, steps_p = _stage_forces(scenario, False, monkeypatch)
    native, steps_n = _stage_forces(scenario, True, monkeypatch)
    assert python.view(np.int64).tobytes() == native.view(np.int64).tobytes()
    assert steps_p.x.view(np.int64).tobytes() == steps_n.x.view(np.int64).tobytes()
    # 0.5.0 had no aerodynamics: a log naming it cannot hold them (so no old rule to keep here).
    with pytest.raises(ScenarioError, match="came with 0.6.0"):
        _scenario(AERO, writer="0.5.0")
