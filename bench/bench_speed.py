"""Issue 3's speed targets, each as a ratio to a baseline measured in the same run.

    python bench/bench_speed.py [--scenario scenarios/case_b.yaml] [--repeat 5]

Prints raw timings (median of --repeat) with the machine's description, then:
  1. closed loop (native callback at every RK4 stage) / bare mj_step of the same model
  2. gain schedule for the run / the simulation's own time
  3. simulation + MCAP logging / simulation alone
  4. `planquad run` (fresh process) / a fresh process importing mujoco and stepping bare
  5. (render: bench/bench_render.py)
and the per-step cost of 1, 10 and 100 s runs (it must stay flat: linear growth).
Asserts nothing: these machines are shared and noisy; compare ratios, not seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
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

from planquad.pipeline import BackgroundSink
from planquad.plant import build_plant, default_vehicle
from planquad.recording import RunLogWriter
from planquad.run import initial_state, law_for
from planquad.scenario import load_scenario
from planquad.sim import simulate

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
        for start in range(0, n, 1000):
            law.gains((2 * start + np.arange(2 * min(1000, n - start) + 1)) * (h / 2))

    def logged(steps=n):
        with RunLogWriter(tmp / "log.mcap", scenario_name="bench", scenario_text=scenario.text,
                          model_xml=plant.xml, model_mjb=plant.mjb,
                          reference_path=np.zeros((2, 2)), arm=1.0, metadata={}) as log:
            with BackgroundSink(log.write_block) as sink:
                closed_loop(steps, sink)

    def process(argv):
        return lambda: subprocess.run([sys.executable, *argv], check=True, stdout=subprocess.DEVNULL)

    outcome = closed_loop()
    t = {
        "bare mj_step": median_time(bare_steps, r),
        f"closed loop ({outcome.law} law)": median_time(closed_loop, r),
        "closed loop (python law)": median_time(lambda: closed_loop(native=False), max(1, r // 2)),
        "gain schedule": median_time(gain_schedule, r) if law.gains else 0.0,
        "closed loop + MCAP log": median_time(logged, r),
        "python -c pass": median_time(process(["-c", "pass"]), r),
        "process: import mujoco + bare": median_time(
            process(["-c", BARE_PROCESS, str(tmp / "model.mjb"), str(n), str(hover)]), r),
        "process: planquad run": median_time(
            process(["-m", "planquad.cli", "run", args.scenario, "--log", str(tmp / "run.mcap"),
                     "--force"]), r),
        "process: planquad --help": median_time(process(["-m", "planquad.cli", "--help"]), r),
    }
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
            ("3 (sim + log) / sim - 1", t["closed loop + MCAP log"] / loop - 1, 0.25),
            ("4 planquad run / bare process", t["process: planquad run"]
             / t["process: import mujoco + bare"], 2.0)]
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
