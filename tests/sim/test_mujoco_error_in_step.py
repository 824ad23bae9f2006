"""MuJoCo raising an error inside mj_step (mju_error: a user's model_file whose stack overflows,
here a <size memory="3K"> with contacts) is one line and exit 2 in every engine: the C loop over
physics steps (planquad/sim/native/loop.c) called mj_step from C, where MuJoCo's global handler
printed "ERROR: ..." on several lines, wrote MUJOCO_LOG.TXT into the working folder and exited
the process (rc 1: a sweep's or a gym user's whole process with it); the per-step path and the
continuous engine gave tracebacks (mujoco.batch.SimulationError, mujoco.FatalError). Each runs
in a subprocess, as the unfixed loop ends the process that runs it."""

import os
import pathlib
import subprocess
import sys
import textwrap

import pytest

MODEL = """<mujoco model="planar_quad">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -1"/>
  <size memory="3K"/>
  <worldbody>
    <geom name="floor" type="plane" size="20 20 0.1" pos="0 0 -0.5"/>
    <body name="vehicle">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="theta" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <geom name="beam" type="box" size="1 0.04 0.6"/>
      <geom name="rotor1" type="cylinder" size="0.25 0.02" pos="-1 0 0.08"/>
      <geom name="rotor2" type="cylinder" size="0.25 0.02" pos="1 0 0.08"/>
      <site name="rotor1" pos="-1 0 0"/>
      <site name="rotor2" pos="1 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <general name="rotor1" site="rotor1" gear="0 0 1 0 0 0"/>
    <general name="rotor2" site="rotor2" gear="0 0 1 0 0 0"/>
  </actuator>
</mujoco>
"""


def _scenario(folder: pathlib.Path, sampling: str) -> pathlib.Path:
    (folder / "small_stack.xml").write_text(MODEL)
    path = folder / "s.yaml"
    path.write_text(f"name: s\nduration: 0.2\nmodel_file: small_stack.xml\n"
                    f"controller: {{feedback: lqr, sampling: {sampling}}}\nlog: s.mcap\n")
    return path


def _one_line(result):
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    lines = [line for line in result.stderr.splitlines() if line.startswith("planquad")]
    assert len(lines) == 1 and "MuJoCo raised an error in the physics step from t = 0.0000 s" in lines[0], \
        result.stderr[-2000:]
    assert "stack overflow" in lines[0] and "ERROR:" not in result.stderr
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])


@pytest.mark.parametrize("sampling, step_loop", [("step", None), ("step", "python"), ("continuous", None)])
def test_a_mujoco_error_in_mj_step_is_one_line_in_every_engine(tmp_path, sampling, step_loop):
    path = _scenario(tmp_path, sampling)
    env = {k: v for k, v in os.environ.items() if k != "PLANQUAD_STEP_LOOP"}
    if step_loop:
        env["PLANQUAD_STEP_LOOP"] = step_loop
    result = subprocess.run([sys.executable, "-c", "import sys; from planquad.cli import main; sys.exit(main())", "run", str(path)], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=300)
    _one_line(result)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()      # nothing written outside what was named


@pytest.mark.parametrize("S, nthread", [(1, 1), (2, 2), (37, 4)])
def test_the_c_loop_names_the_first_sample_that_raised_on_any_thread_count(tmp_path, S, nthread):
    (tmp_path / "small_stack.xml").write_text(MODEL)
    code = textwrap.dedent(f"""
        import pathlib
        from planquad.errors import PhysicsError
        from planquad.experiments.assemble import initial_state, law_for, plant_for
        from planquad.scenario.loader import load_resolved
        from planquad.sim.sampled import SampledLoop
        scenario = load_resolved(pathlib.Path({str(_scenario(tmp_path, 'step'))!r}))
        law = law_for(scenario)
        plants = [plant_for(scenario, law) for _ in range({S})]
        loop = SampledLoop(plants, law, initial_state(scenario), max_position_error=10.0, native=True, disturbances=[scenario.disturbances] * {S},
                           nthread={nthread}, loop=True)
        loop.loop.set_threads({nthread}, per_thread=1)
        try:
            loop.run(200, lambda block: None)
        except PhysicsError as error:
            print("raised:", error)
        loop.loop.set_threads({nthread}, per_thread=1)
        try:                                    # the loop goes on raising it, the process intact
            loop.run(200, lambda block: None)
        except PhysicsError as error:
            print("again:", error)
    """)
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0 and "ERROR:" not in result.stderr, result.stderr[-2000:]
    which = " of sample 0" if S > 1 else ""
    assert f"raised: MuJoCo raised an error in the physics step from t = 0.0000 s{which}: " in result.stdout
    assert "again: MuJoCo raised an error" in result.stdout, result.stdout


@pytest.mark.parametrize("native", [True, False])
def test_the_gym_vector_env_raises_one_error_and_the_process_lives_on(tmp_path, native):
    """planquad_gym_env_step (every env's flight computer in C) ended the user's Python process."""
    (tmp_path / "small_stack.xml").write_text(MODEL)
    (tmp_path / "g.yaml").write_text("name: g\nduration: 0.2\nmodel_file: small_stack.xml\n"
                                     "controller: {feedback: lqr, rate: 100}\n")
    code = textwrap.dedent(f"""
        import numpy as np
        from planquad.errors import PhysicsError
        from planquad.gym import TrackVectorEnv
        env = TrackVectorEnv("g.yaml", num_envs=3, native={native})
        env.reset(seed=0)
        try:
            env.step(np.zeros((3, 2)))
        except PhysicsError as error:
            print("raised:", error)
        print("alive")
    """)
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0 and "ERROR:" not in result.stderr, result.stderr[-2000:]
    assert "raised: MuJoCo raised an error in the physics step from t = 0.0000 s of sample 0: " in result.stdout
    assert "alive" in result.stdout
