"""A researcher's own trajectory and controller as plain Python objects: no __eq__, no
registration, no module file (issue 23, item 1). They fly through fly, compare, sweep
(local and Dask), the gym env and replay, and a log of them says honestly that the file
alone cannot re-simulate it."""

import os
import pickle
import subprocess
import sys
import threading

import numpy as np
import pytest

import planquad
from conftest import REPO

CASE_B = REPO / "scenarios" / "case_b.yaml"
HERE = __name__          # the module these classes live in, as pytest imported it


class RoundedSquare:
    """X = r(cos ωt + c cos 3ωt), Z = r(sin ωt − c sin 3ωt): a square with rounded corners.
    No __eq__, no factory, not registered."""

    smoothness = float("inf")

    def __init__(self, radius=1.0, period=12.0, c=1 / 6):
        self.r, self.w, self.c = radius, 2 * np.pi / period, c

    def flat(self, t, order=4):
        t = np.asarray(t, dtype=float)
        out = np.empty(t.shape + (2, order + 1))
        for k in range(order + 1):     # d^k/dt^k cos(wt) = w^k cos(wt + k pi/2)
            a, b, shift = self.w ** k, (3 * self.w) ** k, k * np.pi / 2
            wt, w3t = self.w * t + shift, 3 * self.w * t + shift
            out[..., 0, k] = self.r * (a * np.cos(wt) + self.c * b * np.cos(w3t))
            out[..., 1, k] = self.r * (a * np.sin(wt) - self.c * b * np.sin(w3t))
        return out


class CascadedPID:
    """Position PID (its integrals are its own states, integrated by MuJoCo) → thrust vector →
    attitude PD. No __eq__, not marked as a factory."""

    states = ("int_x", "int_z")
    signals = ("theta_desired",)

    def __init__(self, scenario, kp=4.0, ki=0.5, kd=3.0, k_theta=60.0, k_omega=14.0):
        self.params = dict(kp=kp, ki=ki, kd=kd, k_theta=k_theta, k_omega=k_omega)
        m = scenario.model
        self.mass, self.g, self.J, self.arm = m.mass, m.gravity, m.inertia, m.arm

    def __call__(self, t, x, z, reference):
        p, flat = self.params, reference.flat
        e_pos = flat[:, 0] - x[:, [0, 2]]
        e_vel = flat[:, 1] - x[:, [1, 3]]
        force = self.mass * (flat[:, 2] + p["kp"] * e_pos + p["kd"] * e_vel + p["ki"] * z + [0.0, self.g])
        theta_d = np.arctan2(force[:, 0], force[:, 1])
        theta, omega = x[:, 4], x[:, 5]
        thrust = force[:, 0] * np.sin(theta) + force[:, 1] * np.cos(theta)
        torque = self.J * (p["k_theta"] * (theta_d - theta) + p["k_omega"] * (reference.x_ref[5] - omega))
        rotors = np.stack([thrust / 2 + torque / (2 * self.arm), thrust / 2 - torque / (2 * self.arm)], 1)
        return planquad.Command(rotors, state_rates=e_pos, signals=theta_d[:, None])


@planquad.factory
class MarkedPID(CascadedPID):
    """The same law with a factory mark: its params rebuild it, so its logs re-simulate."""


@pytest.fixture(scope="module")
def short_b():
    return planquad.load_scenario(CASE_B).replace(duration=1.0)


def _planquad(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_replace_takes_a_trajectory_object_without_eq_and_flies_exactly_it(short_b):
    square = RoundedSquare()
    s = short_b.replace(trajectory=square)         # was: yaml RepresenterError
    assert s.objects["trajectory"] is square and s == s and s != short_b
    assert s != short_b.replace(trajectory=RoundedSquare())     # another object: another scenario
    result = planquad.fly(s)                        # was: "changed with dataclasses.replace"
    t = result.steps.t
    np.testing.assert_array_equal(result.steps.flat_X, square.flat(t)[:, 0])   # the object's own values
    assert result.summary.outcome == "completed" and result.summary.error.max_position_error < 0.2
    text = s.to_yaml()
    assert "type: object" in text and f"class: {HERE}:RoundedSquare" in text


def test_a_factory_trajectory_without_eq_flies_checks_runs_and_replays_bit_for_bit(tmp_path):
    (tmp_path / "my_square.py").write_text(
        "import planquad\n"
        "from test_objects import RoundedSquare\n"
        "@planquad.factory\n"
        "def make(**params):\n"
        "    return RoundedSquare(**params)\n")
    (tmp_path / "sq.yaml").write_text("duration: 1.0\ntrajectory: {type: python, factory: 'my_square:make', "
                                      "params: {period: 12.0}}\n")
    env = {**os.environ, "PYTHONPATH": str(REPO / "tests")}     # where RoundedSquare is
    for args in (("check", "sq.yaml"), ("run", "sq.yaml", "--log", "sq.mcap"),
                 ("replay", "sq.mcap", "--verify")):
        done = subprocess.run([sys.executable, "-m", "planquad.cli", *args, "--trust", "my_square"],
                              cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
        assert done.returncode == 0, (args, done.stderr)
    assert "reproduced bit for bit" in done.stdout


def test_fly_takes_objects_and_its_log_says_it_cannot_be_resimulated(short_b, tmp_path):
    result = planquad.fly(short_b, CascadedPID(short_b), trajectory=RoundedSquare(), log=tmp_path / "o.mcap")
    summary = result.summary
    assert summary.law == "python" and summary["resimulable"] is False
    assert f"trajectory is a Python object (class {HERE}:RoundedSquare" in summary["not_resimulable"]
    assert f"controller is a Python object (class {HERE}:CascadedPID" in summary["not_resimulable"]
    assert summary.controller["type"] == "object" and summary.controller["factory"] is None
    assert len(summary.controller["class_sha256"]) == 64 and summary.controller["params"]["ki"] == 0.5
    assert result.signal("theta_desired").shape == (1000,)
    log = planquad.read_log(tmp_path / "o.mcap")
    assert log.summary["resimulable"] is False
    plain = planquad.replay(tmp_path / "o.mcap", verify=False)
    assert plain.verified is None and "not re-simulable from the file" in plain.message
    with pytest.raises(planquad.NotResimulable, match="not provable from the file: the scenario's trajectory "
                                                      "is a Python object") as error:
        planquad.replay(tmp_path / "o.mcap", trust_code=True)
    assert error.value.exit_code == 3
    done = _planquad("replay", tmp_path / "o.mcap", "--verify", "--trust-code")
    assert done.returncode == 3 and "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "not provable from the file" in line and "re-fly it with planquad.fly(" in line
    assert "object: the scenario's controller is a Python object" in done.stdout


def test_a_run_that_resimulates_records_no_resimulable_field(short_b):
    assert "resimulable" not in planquad.fly(short_b).summary.raw


def test_an_object_flies_the_same_as_its_factory_and_the_factory_one_verifies(short_b, tmp_path):
    """The unmarked object and the marked class give the same steps; only the marked one's log,
    which names its factory and params, re-simulates (with consent)."""
    loose = planquad.fly(short_b, CascadedPID(short_b, ki=1.0))
    marked = planquad.fly(short_b, MarkedPID(short_b, ki=1.0), log=tmp_path / "m.mcap")
    np.testing.assert_array_equal(loose.steps.x, marked.steps.x)
    assert marked.summary.controller["factory"] == f"{HERE}:MarkedPID"
    assert "resimulable" not in marked.summary.raw
    assert planquad.replay(tmp_path / "m.mcap", trust=HERE).verified is True


def test_the_controller_keeps_the_flight_computer_and_a_scenario_replace_flies_it(short_b):
    board = short_b.with_overrides({"controller.rate": 250.0})
    s = board.replace(controller=CascadedPID(board))
    assert s.controller.type == "object" and s.controller.rate == 250.0 and s.controller.sampling == "step"
    assert s.flight_computer.divisor == 4
    held = planquad.fly(s).steps.thrust_cmd
    assert (held[1:4] == held[0]).all() and (held[4] != held[0]).any()    # held over 4 physics steps
    kept = s.with_overrides({"controller.sampling": "step", "plant.mass": 0.6})
    assert kept.objects["controller"] is s.objects["controller"]
    with pytest.raises(planquad.ScenarioError, match=r"controller.params.kp: the scenario's controller is a "
                                                     r"Python object .*scenario.replace\(controller=obj\)"):
        s.with_overrides({"controller.params.kp": 2.0})


def test_a_file_cannot_hold_an_object_one_line_exit_2(short_b, tmp_path):
    text = short_b.replace(trajectory=RoundedSquare()).to_yaml()
    with pytest.raises(planquad.ScenarioError, match=rf"<scenario>:\d+: trajectory: a Python object \(class "
                                                     rf"{HERE}:RoundedSquare, class source sha256 "
                                                     rf"[0-9a-f]{{12}}…\) "
                                                     rf"that a file cannot hold"):
        planquad.parse_scenario(text, base_dir=REPO / "scenarios")
    (tmp_path / "o.yaml").write_text(text)
    done = _planquad("run", tmp_path / "o.yaml", "--log", tmp_path / "o.mcap")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.mcap").exists()


def test_fly_takes_factory_strings_and_presets_as_compare_does(short_b):
    by_name = planquad.fly(short_b, "examples.cascaded:make")       # yours: needs no other consent
    assert by_name.summary.controller["factory"] == "examples.cascaded:make"
    assert planquad.fly(short_b, "integral").summary.controller["integral"] is not None
    with pytest.raises(planquad.ScenarioError, match="controller: unknown controller 'nope'"):
        planquad.fly(short_b, "nope")
    with pytest.raises(planquad.ScenarioError, match="controller: expected a preset name.*got int"):
        planquad.fly(short_b, 3)


def test_compare_and_a_local_sweep_fly_objects(short_b, tmp_path):
    s = short_b.replace(trajectory=RoundedSquare())
    comparison = planquad.compare(s, {"paper": "paper", "pid": CascadedPID(s)}, out_dir=tmp_path)
    assert list(comparison.results) == ["paper", "pid"]
    pid = comparison.results["pid"]
    assert pid.summary.controller["class"] == f"{HERE}:CascadedPID"
    np.testing.assert_array_equal(pid.steps.x, planquad.fly(s, CascadedPID(s)).steps.x)
    spec = {"samples": 3, "seed": 2, "vary": {"plant.mass": {"uniform": [0.4, 0.7]}}}
    table = planquad.sweep(s, spec, controller=CascadedPID(s)).columns
    assert (table["status"] == "ok").all()
    alone = s.with_overrides({"plant.mass": float(table["plant.mass"][1]), "controller.sampling": "step"})
    single = planquad.fly(alone, CascadedPID(alone))
    assert single.summary.error.rms_position_error == pytest.approx(table["rms_position_error"][1], rel=1e-12)


def test_a_scenario_with_objects_pickles_and_an_unpicklable_one_is_refused_before_a_cluster(short_b):
    s = short_b.replace(trajectory=RoundedSquare(), controller=CascadedPID(short_b))
    again = pickle.loads(pickle.dumps(s))
    assert type(again.objects["controller"]) is CascadedPID
    np.testing.assert_array_equal(planquad.fly(again).steps.x[-1], planquad.fly(s).steps.x[-1])
    from planquad.experiments.cluster import require_shippable

    class Holding(RoundedSquare):
        def __init__(self):
            super().__init__()
            self.lock = threading.Lock()     # no pickle carries a lock

    held = short_b.replace(trajectory=Holding())
    with pytest.raises(planquad.ScenarioError, match="trajectory .*Holding, a Python object. cannot be sent "
                                                     "to the workers: pickling it failed"):
        require_shippable(held)


def test_a_dask_sweep_flies_objects_like_the_local_one(short_b):
    pytest.importorskip("distributed")
    from planquad.experiments.cluster import open_client

    s = short_b.replace(duration=0.5, trajectory=RoundedSquare())
    spec = {"samples": 2, "seed": 4, "vary": {"plant.mass": {"uniform": [0.4, 0.7]}}}
    local = planquad.sweep(s, spec, controller=CascadedPID(s))
    with open_client(workers=1) as client:
        remote = planquad.sweep(s, spec, controller=CascadedPID(s), client=client)
    assert remote.lost == []
    np.testing.assert_array_equal(remote.columns["rms_position_error"], local.columns["rms_position_error"])


def test_the_gym_env_flies_a_scenario_with_objects(short_b):
    pytest.importorskip("gymnasium")
    from planquad.gym import TrackEnv

    s = short_b.replace(duration=0.2, trajectory=RoundedSquare(), controller=CascadedPID(short_b))
    env = TrackEnv(s)
    obs, _ = env.reset(seed=0)
    obs, reward, *_ = env.step(np.zeros(2, dtype=env.action_space.dtype))
    assert np.isfinite(obs).all() and np.isfinite(reward)


class _Flat:
    """Returns (2,) for one vehicle: refused by every engine, for every S."""

    def __call__(self, t, x, z, reference):
        return np.array([0.5, 0.5]) * reference.u_ff[0]


def test_one_shape_rule_for_controller_returns_in_every_engine(short_b):
    rule = r"returned thrust of shape \(2,\), expected \(1, 2\) \(one row per vehicle"
    with pytest.raises(planquad.ControllerError, match=rule):
        planquad.fly(short_b, _Flat())
    with pytest.raises(planquad.ControllerError, match=rule):
        planquad.fly(short_b.with_overrides({"controller.sampling": "step"}), _Flat())
    with pytest.raises(planquad.ControllerError, match=r"returned thrust of shape \(2,\), expected"):
        planquad.sweep(short_b, {"samples": 2, "vary": {"plant.mass": {"uniform": [0.4, 0.7]}}},
                       controller=_Flat())
    from planquad.controllers.python_law import checked_output

    with pytest.raises(planquad.ControllerError, match=r"shape \(2,\), expected \(3, 2\)"):
        checked_output(np.zeros(2), (3, 2), "thrust", "here")
    assert checked_output([[1, 2]], (1, 2), "thrust", "here").dtype == float


def test_an_unknown_controller_param_is_bad_input_with_file_and_line(tmp_path):
    for factory, said in (("examples.cascaded:Cascaded", "its parameters: kp, kd, k_theta, k_omega"),
                          ("examples.cascaded:make", "unexpected keyword argument 'kq'")):
        (tmp_path / "c.yaml").write_text(f"duration: 1.0\ncontroller:\n  type: python\n  factory: {factory}\n"
                                         f"  params:\n    kp: 4.0\n    kq: 2.0\n")
        done = _planquad("run", tmp_path / "c.yaml", "--log", tmp_path / "c.mcap", "--trust", "examples")
        assert done.returncode == 2, done.stderr
        (line,) = done.stderr.strip().splitlines()
        assert f"{tmp_path / 'c.yaml'}:7: controller.params.kq: not a parameter of {factory}" in line
        assert said in line and not (tmp_path / "c.mcap").exists()
    (tmp_path / "my_refs.py").write_text("import planquad\nfrom test_objects import RoundedSquare\n"
                                         "@planquad.factory\ndef make(**params):\n"
                                         "    return RoundedSquare(**params)\n")
    (tmp_path / "t.yaml").write_text("duration: 1.0\ntrajectory:\n  type: python\n  factory: my_refs:make\n"
                                     "  params:\n    period: 12.0\n    radiuss: 1.0\n")
    done = subprocess.run([sys.executable, "-m", "planquad.cli", "check", "t.yaml", "--trust", "my_refs"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(REPO / "tests")})
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        "planquad: error: t.yaml:7: trajectory.params.radiuss: not a parameter of my_refs:make "
        "(RoundedSquare.__init__() got an unexpected keyword argument 'radiuss'); fix the name or remove it"]


def test_negative_thrust_on_unlimited_rotors_is_a_warning_and_limited_rotors_clamp_it(short_b):
    s = short_b.replace(duration=2.0, trajectory=RoundedSquare())
    warned = planquad.fly(s)
    negative = (warned.steps.thrust_cmd < 0).sum(axis=0)
    assert negative.sum() > 0          # this reference asks for it (the rotors' lag and the errors)
    (line,) = [w for w in warned.summary["warnings"] if w.startswith("negative rotor thrust commanded")]
    assert f"rotor 1 on {negative[0]} of 2000 steps" in line and "give plant.actuator.thrust_max" in line
    lowest = warned.steps.thrust_cmd[:, 0].min()
    assert f"down to {lowest:.4g} N" in line
    limited = s.with_overrides({"plant.actuator.thrust_max": 5.0})
    clamped = planquad.fly(limited)
    assert not any(w.startswith("negative rotor thrust") for w in clamped.summary["warnings"])
    assert clamped.steps.thrust.min() >= 0.0
    calm = planquad.fly(short_b)
    assert (calm.steps.thrust_cmd >= 0).all() and not calm.summary["warnings"]


@planquad.factory
class MarkedSquare(RoundedSquare):
    """The rounded square rebuilt from its params: its runs' logs re-simulate."""

    def __init__(self, **params):
        super().__init__(**params)
        self.params = params


def test_a_negative_thrust_warning_is_proved_with_its_log_and_absent_from_earlier_releases(short_b, tmp_path):
    from planquad.experiments.advice import NEGATIVE_THRUST
    from planquad.experiments.replay import summary_as_written_by

    s = short_b.replace(duration=2.0, trajectory=MarkedSquare(period=12.0))
    assert s.to_yaml().count(f"factory: {HERE}:MarkedSquare") == 1
    run = planquad.fly(s, log=tmp_path / "n.mcap")
    assert any(w.startswith(NEGATIVE_THRUST) for w in run.summary["warnings"])
    assert planquad.replay(tmp_path / "n.mcap", trust=HERE).verified is True      # re-derived, bit for bit
    derived = run.summary.as_dict()
    for release in ("0.3.0", "0.4.0"):
        shaped = summary_as_written_by(derived, release)
        assert not any(w.startswith(NEGATIVE_THRUST) for w in shaped["warnings"])
    assert summary_as_written_by(derived, planquad.__version__) == derived
