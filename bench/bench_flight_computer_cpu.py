"""The flight computer's single run by CPU time: sensors and sensors + EKF over bare mj_step.

    python bench/bench_flight_computer_cpu.py      (run from a checkout's root: its planquad)

Case B 3 s at 100 Hz, 10 ms late, the three sensors, simulate_sampled with the C loop (no log);
each figure its thread's CPU time (time.thread_time, less moved by a loaded machine's
descheduling than wall time) over bare mj_step's, median of 7 interleaved. For A/B runs of two
checkouts, run it from each in turn. Asserts nothing.
"""
from __future__ import annotations

import statistics
import sys
import time

sys.path[:0] = [".", "bench"]

from bench_speed import bare_stepping

import planquad
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.sim.sampled import simulate_sampled

SENSORS = {"position": {"rate": 100, "std": [0.002, 0.002]}, "attitude": {"rate": 500, "std": 0.002},
           "rate": {"rate": 500, "std": 0.005}}
case_b = planquad.load_scenario("scenarios/case_b.yaml").replace(duration=3.0)
n = case_b.n_steps
bare = bare_stepping(plant_for(case_b).model, n)
fns = {"bare": bare}
for name, ov in {"sensors": {}, "sensors + EKF": {"estimator": {"type": "kalman"}}}.items():
    s = case_b.with_overrides({"controller.rate": 100, "controller.delay": 0.01, "sensors": SENSORS, **ov})
    law = law_for(s); plant = plant_for(s, law)
    fns[name] = lambda s=s, law=law, plant=plant: simulate_sampled(plant, law, n_steps=n, x0=initial_state(s),
        max_position_error=10.0, sink=lambda b: None, disturbances=s.disturbances, native=True, loop=True)
for f in fns.values(): f()
t = {k: [] for k in fns}
for _ in range(7):
    for k, f in fns.items():
        c = time.thread_time(); f(); t[k].append(time.thread_time() - c)
m = {k: statistics.median(v) for k, v in t.items()}
print(planquad.__file__, "CPU time over bare mj_step:", {k: round(v / m["bare"], 3) for k, v in m.items() if k != "bare"}, f"bare {m['bare'] / n * 1e6:.2f} us/step CPU")
