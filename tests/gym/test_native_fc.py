"""The gym's flight computers in C (planquad.gym.native) against the same envs in Python, bit for
bit: random control rates, delays, sensors, EKF on and off, random residual or thrust actions,
and envs reset at different steps (their own episodes' ends, and resets forced mid-episode)."""

import numpy as np
import pytest

import planquad.gym
from conftest import REPO
from planquad.scenario.loader import load_resolved

CHANNELS = {"position": {"std": [0.002, 0.002], "bias": [0.001, -0.002], "bias_walk": [0.003, 0.001]},
            "attitude": {"std": 0.002, "bias_walk": 0.002},
            "rate": {"std": 0.005, "bias": 0.002}}
ESTIMATORS = [None,
              {"type": "kalman", "process_noise_density": [2.0e-6, 1.0e-5, 0.0], "gyro_bias_std": 0.002},
              {"type": "kalman", "process_noise_density": [2.0e-6, 1.0e-5, 0.0], "rotor_time_constant": 0.001,
               "model_error": True, "model_error_density": [1.0e-7, 1.0e-5, 5.0e-6, 1.0e-8]}]


def _random_scenario(rng, tmp_path):
    rate = int(rng.choice([1000, 500, 200, 100]))
    delay = float(rng.choice([0.0, 0.001, 0.004, 0.012]))
    names = [n for n in CHANNELS if rng.random() < 0.6] or ["position"]
    estimator = ESTIMATORS[int(rng.integers(len(ESTIMATORS)))]
    if estimator is not None:
        names = sorted(set(names) | {"position", "attitude"}, key=list(CHANNELS).index)
    sensors = {n: {**CHANNELS[n], "rate": int(rng.choice([1000, 500, rate])), "seed": int(rng.integers(1 << 30))}
               for n in names}
    s = load_resolved(REPO / "scenarios" / "case_b.yaml").replace(duration=float(rng.choice([0.05, 0.08])))
    overrides = {"log": str(tmp_path / "run.mcap"), "controller.sampling": "step", "controller.rate": rate,
                 "controller.delay": delay, "sensors": sensors, "plant.actuator.time_constant": 0.001,
                 "abort.position_error": float(rng.choice([0.05, 10.0]))}
    if estimator is not None:
        overrides["estimator"] = estimator
    return s.with_overrides(overrides), (rate, delay, names, estimator is not None)


@pytest.mark.parametrize("seed", range(6))
def test_the_native_loop_is_the_python_loop_bit_for_bit(tmp_path, seed):
    rng = np.random.default_rng(seed)
    s, what = _random_scenario(rng, tmp_path)
    residual = bool(rng.random() < 0.7)
    S = int(rng.integers(2, 6))
    envs = [planquad.gym.TrackVectorEnv(s, num_envs=S, residual=residual, native=native, nthread=1)
            for native in (None, False)]
    assert envs[0].core.native is not None, envs[0].core.not_native_because
    assert envs[1].core.native is None and envs[1].core.not_native_because == "native=False"
    for env in envs:
        env.reset(seed=seed)
    scale = 0.3 if residual else 0.1
    for step in range(int(rng.integers(30, 60))):
        actions = rng.uniform(-scale, scale, (S, 2))
        out = [env.step(actions)[:4] for env in envs]
        for a, b in zip(out[0], out[1]):
            np.testing.assert_array_equal(np.asarray(a).view(np.int64) if np.asarray(a).dtype == np.float64
                                          else np.asarray(a), np.asarray(b).view(np.int64)
                                          if np.asarray(b).dtype == np.float64 else np.asarray(b),
                                          err_msg=f"{what}, step {step}")
        np.testing.assert_array_equal(out[0][0].view(np.int32), out[1][0].view(np.int32))   # obs, float32
        for env in envs:
            assert env.core.k.tolist() == envs[0].core.k.tolist()
        np.testing.assert_array_equal(envs[0].core.batch.state.view(np.int64), envs[1].core.batch.state.view(np.int64),
                                      err_msg=f"{what}, step {step}")
        if rng.random() < 0.15:                  # a reset mid-episode of some envs, in both
            rows = np.flatnonzero(rng.random(S) < 0.5)
            for env in envs:
                env.begin(rows)
    # The C loop's state, handed back to Python, is the Python loop's (the fallback path).
    for i in range(S):
        envs[0].core.native.store(i)
        a, b = envs[0].core.running[i].state(), envs[1].core.running[i].state()
        for key in b:
            if key in ("signals",):
                continue
            np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)


def test_logged_native_episodes_match_the_python_ones(tmp_path):
    """With logs (info for every physics step: signals, commands), both paths write the same rows."""
    s, _ = _random_scenario(np.random.default_rng(11), tmp_path)
    s = s.with_overrides({"estimator": ESTIMATORS[1], "sensors": {n: {**CHANNELS[n], "rate": 500, "seed": 5}
                                                                  for n in ("position", "attitude", "rate")}})
    got = []
    for native in (None, False):
        folder = tmp_path / f"logs-{native}"
        folder.mkdir()
        envs = planquad.gym.TrackVectorEnv(s, num_envs=2, residual=True, log_dir=folder, native=native)
        assert (envs.core.native is not None) == (native is None)
        envs.reset(seed=3)
        rng = np.random.default_rng(0)
        for _ in range(12):
            envs.step(rng.uniform(-0.2, 0.2, (2, 2)))
        envs.close()
        from planquad.logs.reader import read_log
        log = read_log(folder / "episode-0000.mcap")
        got.append((log.steps.x, log.steps.thrust_cmd, log.signal("nees"), log.signal("command_time")))
    for a, b in zip(*got):
        np.testing.assert_array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64))


def test_a_design_outside_the_c_loop_says_why(tmp_path):
    s = load_resolved(REPO / "scenarios" / "case_b.yaml").replace(duration=0.05)
    plain = planquad.gym.TrackVectorEnv(s, num_envs=2)
    assert plain.core.native is None and plain.core.not_native_because == "no flight computer"
    fc = s.with_overrides({"controller.sampling": "step", "controller.rate": 100, "controller.gain": "discrete"})
    envs = planquad.gym.TrackVectorEnv(fc, num_envs=2)
    assert envs.core.native is None and "discrete" in envs.core.not_native_because
    from planquad.errors import NativeUnavailable
    with pytest.raises(NativeUnavailable, match="discrete"):
        planquad.gym.TrackVectorEnv(fc, num_envs=2, native=True)


@pytest.mark.parametrize("field, expect_native", [("model.mass", True), ("model.arm", False)])
def test_sampled_designs_in_c_or_handed_back_to_python(tmp_path, field, expect_native):
    """A sweep of the nominal model gives each episode its own design: of the mass, its own tables
    in the same C loop; of the arm, another mixer, which one C loop cannot fly: the first such
    episode hands every env's state back to Python. Either way, bit for bit the Python path's."""
    s, _ = _random_scenario(np.random.default_rng(5), tmp_path)
    s = s.with_overrides({"sweep": {"samples": 8, "vary": {field: {"uniform": [0.95, 1.05]}}}})
    envs = [planquad.gym.TrackVectorEnv(s, num_envs=3, residual=True, sample_plants=True, native=native)
            for native in (None, False)]
    for env in envs:
        env.reset(seed=4)
    assert len({id(law) for law in envs[0].core.laws}) == 3
    assert (envs[0].core.native is not None) == expect_native, envs[0].core.not_native_because
    rng = np.random.default_rng(1)
    for step in range(40):
        actions = rng.uniform(-0.2, 0.2, (3, 2))
        out = [env.step(actions)[:4] for env in envs]
        np.testing.assert_array_equal(out[0][0].view(np.int32), out[1][0].view(np.int32), err_msg=f"step {step}")
        np.testing.assert_array_equal(out[0][1].view(np.int64), out[1][1].view(np.int64))
        np.testing.assert_array_equal(envs[0].core.batch.state.view(np.int64), envs[1].core.batch.state.view(np.int64))


def test_wind_and_aerodynamics_beside_the_c_loop(tmp_path):
    """Aerodynamics and turbulence (added per env in Python between the C step and Batch.step) from
    the C loop's commands: the same as with every computer in Python."""
    s = load_resolved(REPO / "scenarios" / "wind_hover.yaml").replace(duration=0.06)
    s = s.with_overrides({"log": str(tmp_path / "run.mcap"), "controller.sampling": "step", "controller.rate": 200,
                          "controller.delay": 0.005, "sensors": {"position": {**CHANNELS["position"], "rate": 200}}})
    envs = [planquad.gym.TrackVectorEnv(s, num_envs=2, residual=True, native=native) for native in (None, False)]
    assert envs[0].core.native is not None and envs[0].core.aired.all()     # the turbulence rides with the air
    for env in envs:
        env.reset(seed=2)
    rng = np.random.default_rng(3)
    for _ in range(15):
        actions = rng.uniform(-0.3, 0.3, (2, 2))
        out = [env.step(actions)[:2] for env in envs]
        np.testing.assert_array_equal(out[0][1].view(np.int64), out[1][1].view(np.int64))
        np.testing.assert_array_equal(envs[0].core.batch.state.view(np.int64), envs[1].core.batch.state.view(np.int64))


def test_episodes_longer_than_a_table_block_stay_bit_for_bit(tmp_path):
    """Past the first BLOCK (1,000) physics steps the C loop drops the tables no env is in any
    more (a NameError there once: the random test's episodes were all shorter than a block)."""
    s = load_resolved(REPO / "scenarios" / "case_b.yaml").replace(duration=2.5).with_overrides(
        {"log": str(tmp_path / "run.mcap"), "controller.sampling": "step", "controller.rate": 100,
         "sensors": {"position": {**CHANNELS["position"], "rate": 100, "seed": 7}},
         "plant.actuator.time_constant": 0.001})
    envs = [planquad.gym.TrackVectorEnv(s, num_envs=2, residual=True, native=native, nthread=1)
            for native in (None, False)]
    assert envs[0].core.native is not None, envs[0].core.not_native_because
    for env in envs:
        env.reset(seed=3)
    rng = np.random.default_rng(3)
    for step in range(150):                 # 1,500 physics steps: the second block's tables
        actions = rng.uniform(-0.1, 0.1, (2, 2))
        a, b = (env.step(actions)[0] for env in envs)
        np.testing.assert_array_equal(a.view(np.int32), b.view(np.int32), err_msg=f"step {step}")
    assert envs[0].core.k.min() >= 1000
