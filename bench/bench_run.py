"""Wall time of `planquad run` beside bare MuJoCo stepping of the same model, one run.

Prints raw timings (median of --repeat runs) and their ratios; asserts nothing.
Two comparisons:
  * end to end: `planquad run SCENARIO` against `python -c "import mujoco; <step the
    same compiled model n_steps times>"`, both as fresh processes;
  * in process: the closed loop (callback at every stage) against bare mj_step of
    the same model, plus the gain-schedule and logging costs on their own.

    python bench/bench_run.py [--scenario scenarios/case_b.yaml] [--repeat 5]
"""

from __future__ import annotations

import argparse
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

from planquad.plant import build_plant, default_vehicle
from planquad.recording import RunLogWriter
from planquad.run import initial_state, law_for
from planquad.scenario import load_scenario
from planquad.sim import simulate

BARE_SCRIPT = """
import sys, mujoco
m = mujoco.MjModel.from_binary_path(sys.argv[1]); d = mujoco.MjData(m)
d.ctrl[:] = float(sys.argv[3])
for _ in range(int(sys.argv[2])):
    mujoco.mj_step(m, d)
"""


def _median_time(fn, repeat):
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

    scenario = load_scenario(args.scenario, defaults=default_vehicle())
    plant = build_plant(scenario.plant, scenario.actuator, timestep=scenario.timestep,
                        integrator=scenario.integrator)
    n = scenario.n_steps
    hover = scenario.model.mass * scenario.model.gravity / 2
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="planquad-bench-"))
    (tmp / "model.mjb").write_bytes(plant.mjb)

    def bare_process():
        subprocess.run([sys.executable, "-c", BARE_SCRIPT, str(tmp / "model.mjb"), str(n), str(hover)],
                       check=True)

    def planquad_process():
        subprocess.run([sys.executable, "-m", "planquad.cli", "run", args.scenario, "--log",
                        str(tmp / "run.mcap"), "--force"], check=True, stdout=subprocess.DEVNULL)

    def python_start():
        subprocess.run([sys.executable, "-c", "pass"], check=True)

    data = mujoco.MjData(plant.model)

    def bare_loop():
        mujoco.mj_resetData(plant.model, data)
        data.ctrl[:] = hover
        for _ in range(n):
            mujoco.mj_step(plant.model, data)

    law = law_for(scenario)
    x0 = initial_state(scenario)

    def closed_loop():
        simulate(plant, law, n_steps=n, x0=x0, max_position_error=1e9, sink=lambda block: None)

    blocks = []
    simulate(plant, law, n_steps=n, x0=x0, max_position_error=1e9, sink=blocks.append)

    def schedule():
        h = scenario.timestep
        for start in range(0, n, 1000):
            law.tabulate(start * h, h / 2, 2 * min(1000, n - start) + 1)

    def logging():
        with RunLogWriter(tmp / "log.mcap", scenario_name="bench", scenario_text=scenario.text,
                          model_xml=plant.xml, model_mjb=plant.mjb, reference_path=np.zeros((2, 2)),
                          arm=1.0, metadata={}) as log:
            for block in blocks:
                log.write_block(block)

    r = args.repeat
    t = {"python start (process)": _median_time(python_start, r),
         "bare mujoco (process)": _median_time(bare_process, r),
         "planquad run (process)": _median_time(planquad_process, r),
         "bare mj_step loop": _median_time(bare_loop, r),
         "closed loop (callback)": _median_time(closed_loop, r),
         "law tables + gains": _median_time(schedule, r),
         "MCAP logging": _median_time(logging, r)}
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, mujoco {mujoco.__version__}")
    print(f"scenario: {args.scenario} ({n} steps, {scenario.integrator}, h = {scenario.timestep} s); "
          f"median of {r}")
    for name, seconds in t.items():
        print(f"  {name:26} {seconds * 1e3:9.1f} ms   {seconds / n * 1e6:7.2f} us/step")
    print("ratios:")
    print(f"  planquad run / bare mujoco process     {t['planquad run (process)'] / t['bare mujoco (process)']:.2f}")
    print(f"  closed loop / bare mj_step loop        {t['closed loop (callback)'] / t['bare mj_step loop']:.2f}")
    print(f"  law tables + gains / closed loop       {t['law tables + gains'] / t['closed loop (callback)']:.3f}")
    print(f"  MCAP logging / closed loop             {t['MCAP logging'] / t['closed loop (callback)']:.3f}")


if __name__ == "__main__":
    main()
