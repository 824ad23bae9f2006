"""The speed targets, each as a ratio to a baseline measured in the same run.

    python bench/bench_speed.py [--scenario scenarios/case_b.yaml] [--repeat 5]

Prints raw timings (median of --repeat) with the machine's description, then:
  1. closed loop (native callback at every RK4 stage) / bare mj_step of the same model
  2. gain schedule for the run / the simulation's own time
  3. simulation + MCAP logging / simulation alone (the protobuf step record; 3b: the JSON one of
     logs before 0.7.0, `--log-encoding json`, in the same run)
  4. `planquad run` (fresh process) / a fresh process importing mujoco and stepping bare
  5. (render: bench/bench_render.py)
and the per-step cost of 1, 10 and 100 s runs (it must stay flat: linear growth).
Asserts nothing: these machines are shared and noisy; compare ratios, not seconds.
"""

from __future__ import annotations

import argparse
import inspect
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import mujoco
import numpy as np

try:
    from planquad.experiments.assemble import initial_state, law_for
    from planquad.experiments.run import simulate_logged
    from planquad.logs.writer import RunLogWriter
    from planquad.scenario.loader import load_scenario
    from planquad.sim.continuous import simulate
    from planquad.sim.metrics import TrackingStats
    from planquad.sim.plant import build_plant, default_vehicle
except ImportError:   # planquad before the layered redesign: bench_before_after.py runs this file on it
    from planquad.metrics import TrackingStats
    from planquad.plant import build_plant, default_vehicle
    from planquad.recording import RunLogWriter
    from planquad.run import initial_state, law_for, simulate_logged
    from planquad.scenario import load_scenario
    from planquad.sim import simulate

_simulate_defaults = simulate

BLOCK = _simulate_defaults.__kwdefaults__["block_steps"]   # the blocks a run tabulates

BARE_PROCESS = """
import sys, mujoco
m = mujoco.MjModel.from_binary_path(sys.argv[1]); d = mujoco.MjData(m)
d.ctrl[:] = float(sys.argv[3])
mujoco.mj_step(m, d, nstep=int(sys.argv[2]))
"""


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bare_stepping(model, n_steps: int):
    """A function that runs n_steps of bare mj_step of the model from rest, controls constant:
    the baseline every ratio here is taken against."""
    import mujoco

    data = mujoco.MjData(model)

    def bare():
        mujoco.mj_resetData(model, data)
        data.ctrl[:] = 0.25
        mujoco.mj_step(model, data, nstep=n_steps)
    return bare


def bare_batch_seconds(models: list, n_steps: int) -> float:
    """Wall time of n_steps of bare Batch.step over these models (2 threads, constant ctrl)."""
    from mujoco.batch import Batch

    batch = Batch(models[0], nsim=len(models), nthread=2)
    batch.set_models(models)
    batch.bind("ctrl")[:] = 0.25
    start = time.perf_counter()
    for _ in range(n_steps):
        batch.step()
    return time.perf_counter() - start


def interleaved_medians(functions: dict, repeat: int) -> dict:
    """Median wall time of each function, the repeats taken in turn (a b c a b c ...),
    so that the machine's slow spells fall on every measurement alike."""
    times = {name: [] for name in functions}
    for _ in range(repeat):
        for name, fn in functions.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/case_b.yaml")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    r = args.repeat

    scenario = load_scenario(args.scenario, defaults=default_vehicle())
    plant = build_plant(scenario.plant, scenario.actuator, timestep=scenario.timestep,
                        integrator=scenario.integrator)
    n, h = scenario.n_steps, scenario.timestep
    hover = scenario.model.mass * scenario.model.gravity / 2
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="planquad-bench-"))
    (tmp / "model.mjb").write_bytes(plant.mjb)
    law, x0 = law_for(scenario), initial_state(scenario)
    data = mujoco.MjData(plant.model)

    def bare_steps(steps=n):
        mujoco.mj_resetData(plant.model, data)
        data.ctrl[:] = hover
        mujoco.mj_step(plant.model, data, nstep=steps)

    def closed_loop(steps=n, sink=lambda block: None, native=None):
        return simulate(plant, law, n_steps=steps, x0=x0, max_position_error=1e9, sink=sink,
                        native=native)

    def gain_schedule():
        for start in range(0, n, BLOCK):
            law.gains((2 * start + np.arange(2 * min(BLOCK, n - start) + 1)) * (h / 2))

    def logged(steps=n, encoding=None):
        # planquad before 0.7.0 (bench_before_after.py) has no encoding: its one, JSON
        chosen = {} if encoding is None else {"encoding": encoding}
        parameters = inspect.signature(RunLogWriter).parameters
        # The per-step named topics this loop writes (a user's controller's signals, the motors'), as
        # planquad.experiments.run.log_writer names them, where this planquad has them. (This loop flies
        # no aerodynamics and no flight computer: bench_log_size.py --overhead times those runs.)
        if "signal_names" in parameters:
            chosen["signal_names"] = law.signal_names
        if "motor_names" in parameters:
            chosen["motor_names"] = () if plant.motor is None else plant.motor.log_names()
        with RunLogWriter(tmp / "log.mcap", scenario_name="bench", scenario_text=scenario.text,
                          model_xml=plant.xml, model_mjb=plant.mjb,
                          reference_path=np.zeros((2, 2)), arm=1.0, metadata={}, **chosen) as log:
            simulate_logged(plant, law, log, TrackingStats(), n_steps=steps, x0=x0,
                            max_position_error=1e9)

    encodings = "encoding" in inspect.signature(RunLogWriter).parameters

    def process(argv):
        return lambda: subprocess.run([sys.executable, *argv], check=True, stdout=subprocess.DEVNULL)

    outcome = closed_loop()
    # The pure-Python law, a fallback, is timed apart: its seconds of numpy between the other
    # measurements would perturb them (measured: +10 % on the native loop's ratio).
    python_law = interleaved_medians({"bare": bare_steps, "python": lambda: closed_loop(native=False)},
                                     max(1, r // 2))
    measured = {
        "bare mj_step": bare_steps,
        f"closed loop ({outcome.law} law)": closed_loop,
        "gain schedule": gain_schedule if law.gains else (lambda: None),
        "closed loop + MCAP log": logged,
        **({"closed loop + JSON MCAP log": lambda: logged(encoding="json")} if encodings else {}),
        "python -c pass": process(["-c", "pass"]),
        "process: import mujoco + bare": process(["-c", BARE_PROCESS, str(tmp / "model.mjb"), str(n),
                                                  str(hover)]),
        "process: planquad run": process(["-m", "planquad.cli", "run", args.scenario, "--log",
                                          str(tmp / "run.mcap"), "--force"]),
        "process: planquad --help": process(["-m", "planquad.cli", "--help"]),
    }
    t = interleaved_medians(measured, r)
    t["closed loop (python law)"] = python_law["python"] / python_law["bare"] * t["bare mj_step"]
    loop = t[f"closed loop ({outcome.law} law)"]
    print(f"machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} cores; "
          f"Python {platform.python_version()}, mujoco {mujoco.__version__}, numpy {np.__version__}")
    print(f"scenario: {args.scenario}: {n} steps of {h} s, {scenario.integrator}; median of {r}")
    for name, seconds in t.items():
        print(f"  {name:32} {seconds * 1e3:9.1f} ms {seconds / n * 1e6:8.2f} us/step")
    print("targets (ratio, target):")
    rows = [("1 closed loop / bare stepping", loop / t["bare mj_step"], 1.5),
            ("  python law / bare stepping", t["closed loop (python law)"] / t["bare mj_step"], None),
            ("2 gain schedule / simulation", t["gain schedule"] / loop, 0.10),
            ("3 (sim + log) / sim - 1", t["closed loop + MCAP log"] / loop - 1, 0.15),
            *([("  3b (sim + JSON log) / sim - 1", t["closed loop + JSON MCAP log"] / loop - 1, None)]
              if encodings else []),
            ("4 planquad run / bare process", t["process: planquad run"]
             / t["process: import mujoco + bare"], 1.5)]
    for name, ratio, target in rows:
        verdict = "" if target is None else ("  met" if ratio <= target else "  MISSED")
        print(f"  {name:34} {ratio:7.3f}   {'' if target is None else f'<= {target}'}{verdict}")
    print("scaling (closed loop + MCAP log, us/step):")
    for seconds in (1, 10, 100):
        steps = int(round(seconds / h))
        cost = median_time(lambda: logged(steps), max(1, r // 2 if seconds < 100 else 1))
        print(f"  {seconds:4d} s  {steps:7d} steps  {cost * 1e3:9.1f} ms  {cost / steps * 1e6:6.2f} us/step")


if __name__ == "__main__":
    main()
