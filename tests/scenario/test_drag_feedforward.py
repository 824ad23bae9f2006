"""`controller: {feedforward: drag_aware}` with `aerodynamics: {rotor_drag, thrust_coefficient}`:
what it reads, what it refuses (one line, exit 2), and that the engines fly its tables."""

import numpy as np
import pytest

from conftest import REPO, logged_run, planquad
from planquad.errors import ScenarioError
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.reference.inversion_drag import DragAwareInversion
from planquad.scenario.loader import parse_scenario
from planquad.sim.continuous import simulate
from planquad.sim.records import STEP_FIELDS, StepBlock
from planquad.vehicle.drag import RotorDrag, jacobians_with_drag
from planquad.vehicle.params import Vehicle

MJCF = Vehicle(mass=0.7, gravity=9.81, inertia=0.03, arm=0.2)
BASE = """duration: 1.0
trajectory: {type: figure_eight, width: 20.0, height: 5.0, period: 9.5, center: [0.0, 5.0]}
model: {mass: 0.03, gravity: 9.81, inertia: 1.4e-5, arm: 0.046}
"""
AERO = "aerodynamics: {rotor_drag: 2.05e-6, induced_drag: 1.5106e-6, thrust_coefficient: 4.6e-8}\n"


def parse(text):
    return parse_scenario(text, source="x.yaml", defaults=MJCF)


def error(text):
    with pytest.raises(ScenarioError) as caught:
        parse(text)
    assert "\n" not in str(caught.value) and caught.value.exit_code == 2
    return str(caught.value)


def test_it_reads_the_rotor_drag_of_the_aerodynamics_block():
    s = parse(BASE + AERO + "controller: {feedforward: drag_aware, Q: [1, 1, 1, 1, 1, 1], R: [1, 1]}\n")
    assert parse(BASE + "aerodynamics: {preset: crazyflie}\ncontroller: {feedforward: drag_aware}\n"
                 ).controller.drag == RotorDrag(2.05012e-6, 1.5106e-6, 4.6e-8)
    assert s.controller.feedforward == "drag_aware"
    assert s.controller.drag == RotorDrag(2.05e-6, 1.5106e-6, 4.6e-8)
    assert parse(BASE + AERO).controller.drag is None        # the paper's feedforward: drag not read


@pytest.mark.parametrize("text, message", [
    (BASE + "controller: {feedforward: drag_aware}\n",
     "x.yaml:4: controller.feedforward: drag_aware inverts the rotor drag: give an aerodynamics: "
     "block (preset: crazyflie, or rotor_drag, induced_drag, thrust_coefficient)"),
    (BASE + "aerodynamics: {induced_drag: 1e-6}\ncontroller: {feedforward: drag_aware}\n",
     "x.yaml:4: aerodynamics.rotor_drag: controller.feedforward: drag_aware needs it: give it, or a preset"),
    (BASE + "aerodynamics: {rotor_drag: -1e-6, thrust_coefficient: 4.6e-8}\n",
     "x.yaml:4: aerodynamics.rotor_drag: expected a number >= 0, got -1.0e-06"),
    (BASE + "aerodynamics: {rotor_drag: 1e-6, thrust_coefficient: 0}\n",
     "x.yaml:4: aerodynamics.thrust_coefficient: expected a number > 0, got 0"),
    (BASE + AERO + "controller: {feedforward: drag_aware, gain: finite_horizon}\n",
     "x.yaml:5: controller.gain: expected frozen or hover with feedforward: drag_aware (the gains "
     "linearised with rotor drag), got finite_horizon"),
    (BASE + AERO + "controller: {feedforward: drag}\n",
     "x.yaml:5: controller.feedforward: expected one of: inversion, hover, drag_aware, got 'drag'"),
])
def test_what_it_refuses_in_one_line(text, message):
    assert error(text) == message


def test_the_command_line_refuses_it_with_exit_2(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(BASE + "controller: {feedforward: drag_aware}\n")
    done = planquad("check", str(path))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "controller.feedforward: drag_aware inverts the rotor drag" in done.stderr


def test_the_law_and_its_gains_are_the_drag_aware_design():
    s = parse(BASE + AERO + "controller: {feedforward: drag_aware, Q: [1, 1, 1, 1, 1, 1], R: [1, 1]}\n")
    assert parse(BASE + "aerodynamics: {preset: crazyflie}\ncontroller: {feedforward: drag_aware}\n"
                 ).controller.drag == RotorDrag(2.05012e-6, 1.5106e-6, 4.6e-8)
    law = law_for(s)
    inversion = DragAwareInversion(s.model, s.controller.drag)
    t = np.array([0.0, 0.3, 0.7])
    table = law.table_at(t)
    x, u = inversion.reference(s.trajectory.flat(t, 6))
    assert np.array_equal(table.x_ref, x) and np.array_equal(table.u_ff, u)
    np.testing.assert_array_equal(initial_state(s), x[0])
    from planquad.controllers.riccati import lqr_gains

    from planquad.vehicle.dynamics import jacobians

    A, B = jacobians_with_drag(x, u, s.model, s.controller.drag)
    exact = law.gains.exact(t)
    np.testing.assert_allclose(exact, lqr_gains(A, B, s.weights.Q_matrix, s.weights.R_matrix), rtol=1e-9, atol=1e-12)
    dragless = lqr_gains(*jacobians(x, u, s.model), s.weights.Q_matrix, s.weights.R_matrix)
    assert np.max(np.abs(exact - dragless)) > 1e-3 * np.max(np.abs(exact))   # the drag changes the design


def test_native_and_python_callbacks_fly_its_tables_alike():
    """The drag-aware feedforward changes the law's tables only: the per-step law (and its C twin)
    is the one of every scenario, so the two paths agree to the bit."""
    s = parse(BASE + AERO + "plant: {actuator: {thrust_max: 0.3}}\ncontroller: {feedforward: drag_aware}\n")
    law = law_for(s)
    plant = plant_for(s, law)
    runs = []
    for native in (True, False):
        blocks = []
        simulate(plant, law, n_steps=s.n_steps, x0=initial_state(s), max_position_error=10.0,
                 sink=blocks.append, native=native, disturbances=s.disturbances, block_steps=400)
        runs.append(StepBlock.concat(blocks))
    for name in STEP_FIELDS:
        a, b = (np.ascontiguousarray(getattr(r, name), dtype=np.float64).view(np.int64) for r in runs)
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_the_shipped_scenario_is_flyable_and_checks(tmp_path):
    done = planquad("check", str(REPO / "scenarios" / "figure_eight_drag.yaml"))
    assert done.returncode == 0, done.stdout + done.stderr


def test_lag_compensation_and_adaptation_run_through_it():
    """Lag compensation: u_ff + T1·u̇_ff (u̇_ff by the complex step through the jets, flat order 7);
    adaptation: ∂x_ref/∂g, ∂u_ff/∂g of the drag-aware reference."""
    s = parse(BASE + AERO + "plant: {actuator: {time_constant: 0.02}}\n"
              "controller: {feedforward: drag_aware, lag_compensation: true, adaptation: true}\n")
    law = law_for(s)
    inversion = DragAwareInversion(s.model, s.controller.drag)
    t = np.array([0.0, 0.4])
    table = law.table_at(t)
    flat = s.trajectory.flat(t, 7)
    np.testing.assert_array_equal(table.u_ff, inversion.reference(flat)[1] + 0.02 * inversion.input_rate(flat))
    np.testing.assert_array_equal(table.du_ff_dg, inversion.gravity_sensitivity(flat)[1])


def test_a_sweep_path_reaches_the_rotor_drag():
    s = parse(BASE + AERO + "controller: {feedforward: drag_aware}\n")
    assert s.with_overrides({"aerodynamics.rotor_drag": 3e-6}).controller.drag.k_d == 3e-6


def test_its_log_replays_bit_for_bit(tmp_path):
    log = logged_run(tmp_path, "drag", BASE.replace("duration: 1.0", "duration: 0.5") + AERO
                     + "controller: {feedforward: drag_aware}\n")
    done = planquad("replay", log, "--verify")
    assert done.returncode == 0, done.stdout + done.stderr
