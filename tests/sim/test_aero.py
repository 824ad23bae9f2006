"""The aerodynamics (planquad.sim.aero): closed forms, RotorPy, its C twin bit for bit, both engines.

- closed forms for simple states (each term alone), and an independent 3D cross-product
  computation for random ones;
- RotorPy 3.0.0's own `Multirotor.compute_body_wrench` on the planar state embedded in its
  x-z plane (the two planar rotors as a RotorPy vehicle), to 1e-9 relative;
- planquad_aero (native/aero.c) against aero.wrench over thousands of random states, winds
  and parameters, as int64 bit patterns;
- a run with aerodynamics and wind gives the same steps and aerodynamics records in the
  Python and native paths of each engine, and replays bit for bit.
"""

import dataclasses
import math

import numpy as np
import pytest
from twins import continuous_runs

from planquad.errors import ScenarioError
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.aero import PRESETS, AeroParams, MeanWind, rotor_speeds, wrench
from planquad.sim.plant import default_vehicle
from planquad.sim.records import STEP_FIELDS, StepBlock
from planquad.sim.sampled import SampledLoop

RELATIVE = 1e-9      # the agreement with RotorPy where the models coincide


def _bits(a):
    """int64 bit patterns, every NaN as one (a NaN's sign is no arithmetic: the compiler may negate a
    product as a product with a negated factor; replay, too, holds NaN equal to NaN)."""
    a = np.where(np.isnan(a), np.nan, np.asarray(a, dtype=np.float64))
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _one(params, x, thrust, air=(0.0, 0.0, 0.0), wind=MeanWind()):
    w, record = wrench(params, np.asarray(x, float)[:, None], np.asarray(thrust, float)[:, None],
                       np.asarray(air, float)[:, None], wind)
    return w[:, 0], record[:, 0]


def _random_params(rng, ground=None):
    return AeroParams(arm=rng.uniform(0.03, 1.2), thrust_coefficient=rng.uniform(1e-8, 1e-4),
                      parasitic_drag=tuple(rng.uniform(0, 0.05, 2)), rotor_drag=rng.uniform(0, 1e-3),
                      induced_drag=rng.uniform(0, 1e-3), translational_lift=rng.uniform(0, 1e-2),
                      flapping=rng.uniform(0, 1e-3), rotor_radius=rng.uniform(0.02, 0.3),
                      ground_effect=bool(rng.integers(2)) if ground is None else ground,
                      ground_height=rng.uniform(-1, 1), ground_effect_min_ratio=rng.uniform(0.3, 1.0))


# --- Closed forms.

K = dict(arm=0.2, thrust_coefficient=1e-5)


def test_parasitic_drag_is_quadratic_in_airspeed_against_the_wind():
    p = AeroParams(**K, parasitic_drag=(0.01, 0.03))
    # Hovering level in a 4 m/s wind from -X: airspeed (4, 0), drag pushes +X... i.e. with the wind.
    w, record = _one(p, [0, 0, 1, 0, 0, 0], [1, 1], air=(4.0, 0.0, 0.0))
    np.testing.assert_allclose(w, [0.01 * 16, 0.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(record[3:5], [-4.0, 0.0])
    # Climbing at 3 m/s tilted by theta: |v_air| 3, body components (−3 sin θ, 3 cos θ).
    th = 0.3
    w, _ = _one(p, [0, 0, 1, 3.0, th, 0], [0, 0])
    a1, a3 = -3 * math.sin(th), 3 * math.cos(th)
    f1, f3 = -3 * 0.01 * a1, -3 * 0.03 * a3
    np.testing.assert_allclose(w, [math.cos(th) * f1 + math.sin(th) * f3,
                                   -math.sin(th) * f1 + math.cos(th) * f3, 0.0], rtol=1e-13, atol=1e-16)


def test_rotor_drag_translational_lift_and_flapping_in_forward_flight():
    p = AeroParams(**K, rotor_drag=2e-4, induced_drag=3e-4, translational_lift=5e-3, flapping=1e-4)
    T = np.array([2.0, 3.0])
    omega = np.sqrt(T / 1e-5)
    w, record = _one(p, [0, 6.0, 1, 0, 0, 0], T)
    np.testing.assert_allclose(record[8:10], omega, rtol=1e-15)
    np.testing.assert_allclose(w[0], -omega.sum() * 2e-4 * 6.0, rtol=1e-14)        # H-force, −ω k_d a1
    np.testing.assert_allclose(w[1], 2 * 5e-3 * 36.0, rtol=1e-14)                  # k_h a1² per rotor
    np.testing.assert_allclose(w[2], 1e-4 * omega.sum() * 6.0, rtol=1e-14)         # k_flap ω a1


def test_pitch_rate_through_the_induced_drag_is_a_rotational_damping():
    """a3_i = −r_i q at each rotor: M = −k_z ℓ² (ω1 + ω2) (θ̇ − q_g)."""
    p = AeroParams(**K, induced_drag=4e-4)
    T = np.array([2.5, 2.5])
    omega = math.sqrt(2.5 / 1e-5)
    w, _ = _one(p, [0, 0, 1, 0, 0, 1.5], T, air=(0, 0, 0.5))
    np.testing.assert_allclose(w, [0, 0, -4e-4 * 0.2**2 * 2 * omega * (1.5 - 0.5)], rtol=1e-13, atol=1e-18)


def test_ground_effect_is_cheeseman_bennett_per_rotor_and_held_where_the_formula_ends():
    R = 0.1
    p = AeroParams(**K, rotor_radius=R, ground_effect=True, ground_height=0.5, ground_effect_min_ratio=0.5)
    T = np.array([2.0, 3.0])
    for z in (0.15, 0.3, 2.0):
        w, _ = _one(p, [0, 0, 0.5 + z, 0, 0, 0], T)
        gain = 1 / (1 - (R / (4 * z)) ** 2) - 1
        np.testing.assert_allclose(w, [0, T.sum() * gain, 0.2 * gain * (T[0] - T[1])], rtol=1e-13)
    low, _ = _one(p, [0, 0, 0.5 + 0.01, 0, 0, 0], T)      # below z = R/2: held at R/2, ratio 4/3
    np.testing.assert_allclose(low[1], T.sum() / 3, rtol=1e-13)
    # Tilted: each hub at its own height Z − r_i sin θ.
    th = 0.2
    w, _ = _one(p, [0, 0, 0.8, 0, th, 0], T)
    z = 0.3 - np.array([-0.2, 0.2]) * math.sin(th)
    extra = T * (1 / (1 - (R / (4 * z)) ** 2) - 1)
    np.testing.assert_allclose(w[:2], extra.sum() * np.array([math.sin(th), math.cos(th)]), rtol=1e-13)


def test_mean_wind_power_law_profile():
    p = AeroParams(**K, parasitic_drag=(0.01, 0.0))
    wind = MeanWind(mean=(1.0, 0.0), profile=True, speed=4.0, height=10.0, exponent=1 / 7, min_height=0.5,
                    ground_height=0.0)
    for Z, h in ((2.0, 2.0), (0.1, 0.5)):
        _, record = _one(p, [0, 0, Z, 0, 0, 0], [1, 1], wind=wind)
        np.testing.assert_allclose(record[0], 1.0 + 4.0 * (h / 10.0) ** (1 / 7), rtol=1e-15)


def test_rotor_speed_is_read_in_one_place():
    np.testing.assert_array_equal(rotor_speeds(np.array([[4e-4], [-1.0]]), 1e-4), [[2.0], [0.0]])
    np.testing.assert_array_equal(rotor_speeds(np.array([[1.0]]), 1e-4, motor=np.array([[7.0]])), [[7.0]])


def _wrench_3d(p: AeroParams, x, T, air):
    """An independent computation in 3D vectors: rotation matrix about +y, ω × r, r × F."""
    th = x[4]
    Rm = np.array([[math.cos(th), 0, math.sin(th)], [0, 1, 0], [-math.sin(th), 0, math.cos(th)]])
    v_air = Rm.T @ (np.array([x[1], 0, x[3]]) - np.array([air[0], 0, air[1]]))
    rate = np.array([0, x[5] - air[2], 0])
    F, M = -np.linalg.norm(v_air) * np.array([p.parasitic_drag[0], 0, p.parasitic_drag[1]]) * v_air, np.zeros(3)
    for Ti, r in zip(T, (-p.arm, p.arm)):
        pos = np.array([r, 0, 0])
        local = v_air + np.cross(rate, pos)
        omega = math.sqrt(max(Ti, 0) / p.thrust_coefficient)
        f = -omega * np.array([p.rotor_drag, p.rotor_drag, p.induced_drag]) * local
        f[2] += p.translational_lift * (local[0] ** 2 + local[1] ** 2)
        F, M = F + f, M + np.cross(pos, f) - p.flapping * omega * np.cross(local, [0, 0, 1])
    world = Rm @ F
    return np.array([world[0], world[2], M[1]]), world[1], M[[0, 2]]


def test_random_states_against_an_independent_3d_computation():
    rng = np.random.default_rng(3)
    for _ in range(200):
        p = _random_params(rng, ground=False)
        x, T, air = rng.normal(0, 3, 6), rng.uniform(0, 5, 2), rng.normal(0, 2, 3)
        expected, off_plane, other_moments = _wrench_3d(p, x, T, air)
        assert abs(off_plane) < 1e-15 and np.all(np.abs(other_moments) < 1e-15)
        np.testing.assert_allclose(_one(p, x, T, air)[0], expected, rtol=1e-11, atol=1e-13)


# --- RotorPy.

def _rotorpy_vehicle(p: AeroParams):
    """RotorPy's Multirotor with the planar vehicle's two rotors at body x = ∓ℓ (its x-z plane)."""
    multirotor = pytest.importorskip("rotorpy.vehicles.multirotor")
    from rotorpy.vehicles.hummingbird_params import quad_params

    params = {**quad_params, "k_eta": p.thrust_coefficient, "k_d": p.rotor_drag, "k_z": p.induced_drag,
              "k_h": p.translational_lift, "k_flap": p.flapping, "c_Dx": p.parasitic_drag[0],
              "c_Dy": 0.0, "c_Dz": p.parasitic_drag[1]}
    vehicle = multirotor.Multirotor(params)       # built as the 4-rotor vehicle, then made planar:
    vehicle.rotor_pos = {"r1": np.array([-p.arm, 0, 0]), "r2": np.array([p.arm, 0, 0])}
    vehicle.num_rotors, vehicle.rotor_dir = 2, np.array([1, -1])
    vehicle.extract_geometry()
    return multirotor.Multirotor, vehicle


def test_rotorpy_compute_body_wrench_agrees_for_planar_states_embedded_in_3d():
    """Where the models coincide (no ground effect, no rotational gust: RotorPy has neither),
    RotorPy's wrench less its rotor thrusts k_eta ω² (MuJoCo's actuators apply those) is ours."""
    rng = np.random.default_rng(11)
    from scipy.spatial.transform import Rotation

    checked = 0
    for _ in range(300):
        p = _random_params(rng, ground=False)
        Multirotor, vehicle = _rotorpy_vehicle(p)
        x, T, air = rng.normal(0, 4, 6), rng.uniform(0.01, 6, 2), np.append(rng.normal(0, 3, 2), 0.0)
        omega = np.sqrt(T / p.thrust_coefficient)
        R = Rotation.from_rotvec([0, x[4], 0]).as_matrix()
        body_airspeed = R.T @ (np.array([x[1], 0, x[3]]) - np.array([air[0], 0, air[1]]))
        F_body, M_body = vehicle.compute_body_wrench(np.array([0, x[5], 0]), omega, body_airspeed)
        F_body = F_body - np.array([0, 0, p.thrust_coefficient]) * (omega ** 2).sum()
        M_body = M_body - np.cross(vehicle.rotor_geometry, np.array([0, 0, 1.0]) * (p.thrust_coefficient * omega[:, None] ** 2)).sum(axis=0)
        F_world = R @ F_body
        expected = np.array([F_world[0], F_world[2], M_body[1]])
        got = _one(p, x, T, air)[0]
        scale = np.abs(expected).max()
        assert np.all(np.abs(got - expected) <= RELATIVE * scale), (got, expected)
        checked += 1
    assert checked == 300


def test_rotorpy_hummingbird_is_the_half_kg_preset_per_rotor_pair():
    pytest.importorskip("rotorpy")
    from rotorpy.vehicles.hummingbird_params import quad_params as hb
    from rotorpy.vehicles.crazyflie_params import quad_params as cf

    for preset, q in (("half_kg", hb), ("crazyflie", cf)):
        got = PRESETS[preset]
        assert got["thrust_coefficient"] == pytest.approx(2 * q["k_eta"], rel=1e-12)
        assert got["rotor_drag"] == pytest.approx(2 * q["k_d"], rel=1e-12)
        assert got["induced_drag"] == pytest.approx(2 * q["k_z"], rel=1e-12)
        assert got["translational_lift"] == pytest.approx(2 * q["k_h"], rel=1e-12)
        assert got["flapping"] == pytest.approx(2 * q["k_flap"], rel=1e-12)
        assert got["parasitic_drag"] == pytest.approx((q["c_Dx"], q["c_Dz"]), rel=1e-12)
    assert PRESETS["half_kg"]["rotor_radius"] == hb["rotor_radius"]


# --- The C twin, bit for bit.

def test_native_aero_is_bit_identical_to_the_numpy_reference():
    native = pytest.importorskip("planquad.sim.native")
    try:
        native.load()
    except Exception as error:       # no compiler here
        pytest.skip(f"native law unavailable: {error}")
    rng = np.random.default_rng(2026)
    edge = [np.nan, np.inf, -0.0, 0.0, 1e-300, -1.0]
    for trial in range(4000):
        p = _random_params(rng)
        wind = MeanWind(mean=tuple(rng.normal(0, 5, 2)), profile=bool(rng.integers(2)), speed=rng.normal(0, 8),
                        height=rng.uniform(1, 20), exponent=rng.uniform(0, 0.5), min_height=rng.uniform(0.01, 1),
                        ground_height=rng.uniform(-1, 1))
        x, T, air = rng.normal(0, 3, 6), rng.normal(2, 3, 2), rng.normal(0, 2, 3)
        if trial % 10 == 0:          # edges: non-finite, signed zeros, tiny, negative thrust, at the clamps
            T[rng.integers(2)] = edge[rng.integers(len(edge))]
            x[rng.integers(6)] = edge[rng.integers(len(edge))]
        if trial % 7 == 0:
            x[2] = p.ground_height + p.ground_effect_min_ratio * p.rotor_radius
        with np.errstate(invalid="ignore", over="ignore"):
            expected, expected_record = _one(p, x, T, air, wind)
        got, record = native.aero_once(p, wind, x, T, air)
        np.testing.assert_array_equal(_bits(got), _bits(expected), err_msg=f"trial {trial}")
        np.testing.assert_array_equal(_bits(record), _bits(expected_record), err_msg=f"trial {trial}")


# --- In the engines.

WINDY = """
duration: 1.5
trajectory: {type: circle, radius: 0.5, period: 6.0, center: [0.0, 0.4]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.00368, arm: 0.17}
plant: {mass: 0.52, actuator: {time_constant: 0.02, thrust_max: 4.0}}
controller: {feedback: lqr, Q: [10, 1, 10, 1, 1, 0.1], R: [1, 1], integral: true}
aerodynamics: {preset: half_kg, flapping: 1.0e-5, ground_effect: true}
wind:
  mean: [4.0, -0.5]
  profile: {speed: 1.5, height: 10.0}
  turbulence: {severity: moderate, altitude: 1.0, seed: 3}
disturbances:
  - {type: wind, force: [0.05, -0.03]}
  - {type: rotor_loss, rotor: 2, fraction: 0.1, at: 1.0}
"""


def _scenario(text=WINDY):
    return parse_scenario(text, source="windy.yaml", defaults=default_vehicle())


def _assert_same(a: StepBlock, b: StepBlock):
    assert len(a) == len(b)
    for name in STEP_FIELDS:
        np.testing.assert_array_equal(_bits(getattr(a, name)), _bits(getattr(b, name)), err_msg=name)
    np.testing.assert_array_equal(_bits(a.aero), _bits(b.aero), err_msg="aero")


def test_continuous_python_and_native_callbacks_agree_with_aerodynamics_and_wind():
    s = _scenario()
    law = law_for(s)
    plant = plant_for(s, law)
    runs = continuous_runs(s, law, plant, block_steps=400)
    (native, a), (python, b) = runs[True], runs[False]
    assert (native.law, python.law) == ("native", "python")
    assert native.status == python.status == "completed"
    assert np.abs(a.aero[:, 5:8]).max() > 0.1            # the wrench acted
    assert np.ptp(a.aero[:, 0]) > 0.5                    # the turbulence and profile moved the wind
    _assert_same(a, b)


def test_sampled_python_and_native_steps_agree_with_aerodynamics_and_wind():
    s = _scenario()
    law = law_for(s)
    variants = [s, dataclasses.replace(s, plant=dataclasses.replace(s.plant, mass=0.48))]
    plants = [plant_for(v, law, artefacts=False) for v in variants]
    results = {}
    for native in (True, False):
        loop = SampledLoop(plants, law, initial_state(s), max_position_error=5.0,
                           disturbances=[v.disturbances for v in variants], native=native)
        blocks = []
        loop.run(s.n_steps, blocks.append, block_steps=500)
        assert (loop.native is not None) == native
        results[native] = blocks, loop.stats
    for bn, bp in zip(results[True][0], results[False][0]):
        for name in ("x", "u", "cmd", "thrust", "aero"):
            np.testing.assert_array_equal(_bits(getattr(bn, name)), _bits(getattr(bp, name)), err_msg=name)
    assert np.abs(results[True][0][0].aero[..., 5]).max() > 0.1


def test_aerodynamics_change_the_flight_and_none_leaves_the_model_as_it_was():
    s = _scenario()
    still = _scenario(WINDY.split("aerodynamics:")[0])
    assert still.disturbances.air is None
    assert "ground" not in plant_for(still).xml and 'name="ground"' in plant_for(s).xml


@pytest.mark.parametrize("text, field", [
    ("wind: {mean: [5, 0]}", "wind"),
    ("aerodynamics: {rotor_drag: 1.0e-4}", "aerodynamics.thrust_coefficient"),
    ("aerodynamics: {ground_effect: true}", "aerodynamics.rotor_radius"),
    ("aerodynamics: {preset: big}", "aerodynamics.preset"),
    ("aerodynamics: {preset: half_kg}\nwind: {gusts: [{type: sine}]}", "wind.gusts[0].type"),
    ("aerodynamics: {preset: half_kg}\nwind: {series: {file: nowhere.csv}}", "wind.series.file: "),
])
def test_bad_aerodynamics_or_wind_is_one_line_naming_the_field(text, field):
    with pytest.raises(ScenarioError) as error:
        _scenario(text)
    message = str(error.value)
    assert field in message and "\n" not in message


def test_wind_series_file_is_read_and_interpolated(tmp_path):
    (tmp_path / "gusty.csv").write_text("t,w_X,w_Z\n0,0,0\n1,2,-1\n")
    (tmp_path / "s.yaml").write_text("duration: 1.0\naerodynamics: {preset: half_kg}\n"
                                     "wind: {series: {file: gusty.csv}}\n")
    from planquad.scenario.loader import load_scenario

    s = load_scenario(tmp_path / "s.yaml", defaults=default_vehicle())
    np.testing.assert_allclose(s.disturbances.air.table(np.array([0.5, 2.0])), [[1, -0.5, 0], [2, -1, 0]])


def test_a_run_with_a_wind_series_verifies_from_its_log_alone(tmp_path):
    """The series CSV travels in the log (files/<name>) and verify replays from it, the file gone."""
    import planquad

    (tmp_path / "gusty.csv").write_text("t,w_X,w_Z\n0,0,0\n0.2,2,-1\n")
    (tmp_path / "s.yaml").write_text("duration: 0.2\naerodynamics: {preset: half_kg}\n"
                                     "wind: {series: {file: gusty.csv}}\n")
    planquad.fly(planquad.load_scenario(tmp_path / "s.yaml"), log=tmp_path / "s.mcap")
    (tmp_path / "gusty.csv").unlink()
    report = planquad.replay(tmp_path / "s.mcap", verify=True)
    assert report.verified, report


def test_the_gym_env_flies_the_aerodynamics_as_the_sampled_engine_does():
    """A zero residual action is the paper's law: the episode is the sampled engine's run, bit for bit."""
    pytest.importorskip("gymnasium")
    from planquad.gym.single import TrackEnv
    from planquad.sim.sampled import simulate_sampled

    s = _scenario(WINDY.replace("duration: 1.5", "duration: 0.3").split("disturbances:")[0])
    env = TrackEnv(scenario=s, residual=True, action_repeat=1)
    env.reset(seed=0)
    states = []
    for _ in range(150):
        env.step(np.zeros(2))
        states.append(env.core.state()[0].copy())
    law = law_for(s)
    blocks = []
    simulate_sampled(plant_for(s, law), law, n_steps=151, x0=initial_state(s), max_position_error=10.0,
                     sink=blocks.append, disturbances=s.disturbances)
    np.testing.assert_array_equal(_bits(np.array(states)), _bits(StepBlock.concat(blocks).x[1:151]))
